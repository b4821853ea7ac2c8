"""odin.integrate: the explicit Dormand-Prince 8(5,3) in C (odin/csrc/dop853.c), its choice
by loop, and the C evaluation of the diagnostics at the samples.

Expected values come from elsewhere: the order conditions of the tableau (Hairer, Norsett,
Wanner, Solving ODEs I, Sec. II.2), SciPy's DOP853 (a different implementation of the same
method: same steps), a problem with a known solution (order 8), CVODES at tight tolerances
(the reference of the closed loop) and the diagnostics mapped by CasADi (the previous path).
"""
import json
import math
import pathlib

import casadi as ca
import numpy as np
import pytest
from c_functions import check_nan_rhs, check_time_origin, compiled, dae

from odin import core, integrate, loader, montecarlo, output, params

# accepted step sizes against SciPy's: the same algorithm, but the error estimate is a
# difference of nearly equal sums, so a different order of summation moves err by ~1e-5
# relative and h by ~1e-6; a different safety factor, exponent or norm moves h by > 1e-2
RTOL_STEPS = 1e-3
RTOL_CVODES = 1e-7       # dop853 at 1e-10 against CVODES at 1e-12, every sample
ORDER = 8


@pytest.fixture(scope="module")
def lib():
    return loader.library("tanh", "compiled")


def test_tableau_order_conditions():
    """sum_j a_ij = c_i for every stage; b^T c^(k-1) = 1/k for k = 1..8 (order 8 needs these
    among others); the embedded weights E5, E3 sum to zero (differences of two formulas)."""
    c, A, e3, e5, D = integrate.tableau()
    np.testing.assert_allclose(A.sum(axis=1), c, rtol=0, atol=1e-15)
    b = A[12, :12]
    for k in range(1, ORDER + 1):
        assert math.isclose(float(b @ c[:12] ** (k - 1)), 1.0 / k, rel_tol=1e-14), k
    # b^T A c = 1/6, b^T A c^2 = 1/12 (trees of order 3 and 4)
    assert math.isclose(float(b @ A[:12, :12] @ c[:12]), 1 / 6, rel_tol=1e-14)
    assert math.isclose(float(b @ A[:12, :12] @ c[:12] ** 2), 1 / 12, rel_tol=1e-14)
    assert abs(e5.sum()) < 1e-15 and abs(e3.sum()) < 1e-15


def test_tableau_is_hairers():
    """The transcription: the C table equals SciPy's copy of Hairer's coefficients."""
    dc = pytest.importorskip("scipy.integrate._ivp.dop853_coefficients")
    c, A, e3, e5, D = integrate.tableau()
    np.testing.assert_array_equal(c, dc.C)
    np.testing.assert_array_equal(A, dc.A)
    np.testing.assert_array_equal(e3, dc.E3)
    np.testing.assert_array_equal(e5, dc.E5)
    np.testing.assert_array_equal(D, dc.D)


def _toy_function():
    t, x, p = ca.SX.sym("t"), ca.SX.sym("x", 4), ca.SX.sym("p", 2)
    return dae("toy", t, x, p, ca.vertcat(-x[1], x[0], -x[2] ** 2, p[0] * ca.cos(p[1] * t)))


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    """dx/dt = (-x2, x1, -x3^2, p0 cos(p1 t)) in CasADi's DAE layout, generated and compiled
    like the project's code: x = (cos t, sin t, 1/(5 + t), p0 sin(p1 t)/p1) from
    x(0) = (1, 0, 0.2, 0)."""
    F = _toy_function()
    path = compiled(F, tmp_path_factory.mktemp("toy"))

    def exact(tt, pp):
        return np.array([np.cos(tt), np.sin(tt), 1 / (5 + tt), pp[0] * np.sin(pp[1] * tt) / pp[1]])
    return integrate.Dop853(path, F), exact


def test_order_8_with_fixed_steps(toy):
    """Global error at T = 4 s falls by 2^8 when the fixed step halves (ratios within
    [2^7.5, 2^8.5]); a method of order 7 or 9 fails this."""
    d, exact = toy
    p = np.array([0.7, 1.3])
    errs = []
    for N in (4, 8, 16):
        h, x = 4.0 / N, np.array([1.0, 0.0, 0.2, 0.0])
        for k in range(N):
            x, _ = d.step(k * h, x, p, h)
        errs.append(np.max(np.abs(x - exact(4.0, p))))
    ratios = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((ratios > 7.5) & (ratios < 8.5)), (errs, ratios)


def test_dense_output_local_order(toy):
    """The dense output at mid-step has a local error O(h^8) (interpolant of order 7): the
    error falls by about 2^8 when h halves."""
    d, exact = toy
    p = np.array([0.7, 1.3])
    errs = []
    for h in (0.8, 0.4, 0.2):
        _, y = d.step(0.0, np.array([1.0, 0.0, 0.2, 0.0]), p, h, theta=0.5)
        errs.append(np.max(np.abs(y - exact(h / 2, p))))
    ratios = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((ratios > 7.3) & (ratios < 8.7)), (errs, ratios)


def test_one_step_equals_scipys(toy):
    """One step of size h and its dense output, in both forms, equal SciPy's DOP853 step (the
    same tableau; the C writes every stage sum out term by term): a missing, repeated or wrong
    term moves the stage arguments by at least |a| h |K| ~ 1e-5 and the result by far more
    than the 1e-13 allowed here."""
    ivp = pytest.importorskip("scipy.integrate")
    d, _ = toy
    p, x0, h = np.array([0.7, 1.3]), np.array([1.0, 0.0, 0.2, 0.0]), 0.5

    def fun(t, y):
        return np.array([-y[1], y[0], -y[2] ** 2, p[0] * np.cos(p[1] * t)])
    ref = ivp.DOP853(fun, 0.0, x0, 10.0, first_step=h, rtol=1e3, atol=1e3)
    ref.step()
    assert ref.t == h
    for theta in (0.25, 0.5, 0.9):
        for direct in (False, True):    # both forms of the dense output (see Dop853.step)
            x1, y = d.step(0.0, x0, p, h, theta, direct)
            np.testing.assert_allclose(x1, ref.y, rtol=1e-13, atol=1e-15)
            np.testing.assert_allclose(y, ref.dense_output()(theta * h), rtol=1e-13,
                                       atol=1e-15)


def test_dense_forms_agree_within_a_run(toy):
    """A run's samples come from the stages directly when a step holds few of them and from
    the coefficients F when it holds many (DIRECT_MAX in dop853.c): with samples every 0.01 s
    (many per step) and every 0.25 s (one or two) the steps are the same, so at the common
    times the two forms of the one interpolant agree to rounding, and both follow the exact
    solution."""
    d, exact = toy
    p, x0, T = np.array([0.7, 1.3]), np.array([1.0, 0.0, 0.2, 0.0]), 6.0
    fine, coarse = np.arange(1, 601) * 0.01, np.arange(1, 25) * 0.25
    xf, _, sf, _ = d.run(x0, [0.0, T], [p], fine, 1e-10, 1e-10)
    xc, _, sc, _ = d.run(x0, [0.0, T], [p], coarse, 1e-10, 1e-10)
    assert sf["steps"] == sc["steps"] and fine.size / sf["steps"] > 10 > coarse.size / sc["steps"]
    common = np.searchsorted(fine, coarse - 1e-9)
    np.testing.assert_allclose(xf[common], xc, rtol=1e-13, atol=1e-14)
    worst = max(np.max(np.abs(xf[k] - exact(t, p))) for k, t in enumerate(fine))
    assert worst < 1e-8, worst


def test_steps_match_scipy_dop853(lib):
    """The accepted steps of the 60-s Section 6 run (output feedback) equal those of SciPy's
    DOP853 on the same right-hand side (the generated ode_of through CasADi), the same
    tolerances and segments: same number, sizes within RTOL_STEPS."""
    ivp = pytest.importorskip("scipy.integrate")
    s = params.paper().replace(solver={"rtol": 1e-8, "atol": 1e-8})
    F = lib.function("ode_of")
    segs = core.segments(s)
    x = core.initial_state(lib, s)
    tseg = [segs[0][0]] + [b for _, b, _, _ in segs]
    P = np.array([core.parameter_vector(lib, "ode_of", s, c, r) for _, _, c, r in segs])
    ref_h = []
    for (t0, t1, _, _), p in zip(segs, P):
        solver = ivp.DOP853(lambda t, y: np.array(F(t, y, [], p, [])[0]).ravel(), t0, x, t1,
                            rtol=1e-8, atol=1e-8)
        while solver.status == "running":
            solver.step()
            ref_h.append(solver.t - solver.t_old)
        x = solver.y
    d = integrate.dop853(lib, "ode_of")
    _, xf, st, code = d.run(core.initial_state(lib, s), tseg, P, tseg[1:], 1e-8, 1e-8,
                            log_steps=10000)
    assert code == 0
    assert len(st["h"]) == len(ref_h) > 50
    np.testing.assert_allclose(st["h"], ref_h, rtol=RTOL_STEPS)
    np.testing.assert_allclose(xf, x, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("feedback", ["output", "state"])
def test_agrees_with_cvodes(lib, feedback):
    """dop853 at 1e-10 against CVODES at 1e-12, every output sample, both loops (a shorter
    run of state feedback: there dop853 is slow, which is why auto does not choose it)."""
    s = params.paper(feedback=feedback) if feedback == "state" else params.paper()
    s = s.replace(solver={"t_final": 60.0 if feedback == "output" else 15.0})
    a = core.simulate(s.replace(solver={"integrator": "dop853"}), lib)
    b = core.simulate(s.replace(solver={"integrator": "cvodes", "rtol": 1e-12,
                                        "atol": 1e-12}), lib)
    assert a.stats["integrator"] == "dop853" and b.stats["integrator"] == "cvodes"
    np.testing.assert_array_equal(a.t, b.t)
    scale = np.maximum(np.abs(b.x), 1.0)
    assert np.max(np.abs(a.x - b.x) / scale) < RTOL_CVODES


def test_auto_by_loop_and_recorded(lib):
    """auto: dop853 for output feedback, CVODES for state feedback; the metadata says so."""
    r_of = core.simulate(params.paper().replace(solver={"t_final": 2.0}), lib)
    r_sf = core.simulate(params.paper(feedback="state").replace(solver={"t_final": 2.0}), lib)
    assert r_of.stats["integrator"] == "dop853" and r_sf.stats["integrator"] == "cvodes"
    assert output.metadata(r_of, 0.0)["integrator_stats"]["integrator"] == "dop853"
    assert r_of.scenario.solver.integrator == "auto"


def test_stiffness_test_fires_on_state_feedback(lib):
    """Hairer's stiffness test stops dop853 on the stiff state-feedback loop and not on the
    output-feedback loop; auto then runs CVODES and records why."""
    for fb, stiff in (("state", True), ("output", False)):
        s = params.paper(feedback=fb) if fb == "state" else params.paper()
        segs = core.segments(s)
        tseg = [0.0] + [b for _, b, _, _ in segs]
        fname = f"ode_{params.SUFFIX[fb]}"
        P = np.array([core.parameter_vector(lib, fname, s, c, r) for _, _, c, r in segs])
        _, _, st, code = integrate.dop853(lib, fname).run(
            core.initial_state(lib, s), tseg, P, core.output_grid(s)[1:], 1e-10, 1e-10,
            detect_stiff=True)
        assert (code == integrate.STIFF) == stiff, (fb, code, st)


def test_auto_falls_back_to_cvodes(lib, monkeypatch):
    """When dop853 stops under auto (here: the stiffness test on state feedback, with the
    choice forced to dop853), CVODES runs the loop; the fallback is recorded."""
    monkeypatch.setattr(integrate, "choose",
                        lambda fb, req, be: "dop853" if req == "auto" else req)
    s = params.paper(feedback="state").replace(solver={"t_final": 20.0})
    r = core.simulate(s, lib)
    assert r.stats["integrator"] == "cvodes" and "stiff" in r.stats["fallback"]
    ref = core.simulate(s.replace(solver={"integrator": "cvodes"}), lib)
    np.testing.assert_array_equal(r.x, ref.x)


def test_auto_failing_twice_names_both_attempts(lib, monkeypatch):
    """When CVODES, run because dop853 stopped under auto, fails too, the error names both:
    CVODES' failure and why dop853 had stopped (it named only CVODES)."""
    monkeypatch.setattr(integrate, "choose",
                        lambda fb, req, be: "dop853" if req == "auto" else req)
    s = params.paper().replace(solver={"t_final": 20.0, "dt": 10.0, "max_num_steps": 3})
    with pytest.raises(core.SimulationError) as e:
        core.simulate(s, lib)
    msg = str(e.value)
    assert msg.startswith("CVODES (run because dop853 stopped at t = "), msg
    assert f"{integrate.CODES[1]}) failed after t = " in msg, msg


def test_blow_up_stops_with_the_samples_before(toy):
    """x3' = -x3^2 from x3(0) = -1 is -1/(1 - t), infinite at t = 1 s: dop853 stops there
    with 'step size too small' (or a non-finite right-hand side) and keeps every output
    before it, each on the exact solution."""
    d, exact = toy
    p = np.array([0.7, 1.3])
    tout = np.arange(1, 21) * 0.1
    X, _, st, code = d.run([1.0, 0.0, -1.0, 0.0], [0.0, 2.0], [p], tout, 1e-10, 1e-10)
    assert code in (2, 3), code
    k = st["outputs"]
    assert 9 <= k <= 10 and np.all(tout[:k] <= 1.0)
    ref = np.array([[np.cos(t), np.sin(t), -1 / (1 - t), p[0] * np.sin(p[1] * t) / p[1]]
                    for t in tout[:9]])
    np.testing.assert_allclose(X[:9], ref, rtol=1e-7)


def test_right_hand_side_turning_nan_is_reported_as_such(tmp_path):
    """x' = sqrt(p0 - t): finite up to t = p0, NaN after. The steps into t > p0 are rejected
    down to 10 ulp; the code then says the right-hand side was not finite (3), not merely that
    the step became too small (2), and every output before p0 is on the exact solution
    x = (2/3) (p0^(3/2) - (p0 - t)^(3/2))."""
    check_nan_rhs(integrate.Dop853, tmp_path, "sq")


def test_failure_keeps_samples(lib, monkeypatch):
    """core, when dop853 stops (here made to stop after the sample at 12 s): a
    SimulationError naming dop853 and the time, with every sample before it, equal to those
    of the complete run."""
    s = params.paper().replace(solver={"integrator": "dop853"})
    full = core.simulate(s, lib)
    run = integrate.Dop853.run

    def stops_at_12(self, x0, tseg, pseg, tout, *a, **k):
        xout, xf, st, code = run(self, x0, tseg, pseg, tout, *a, **k)
        st["outputs"] = int(np.searchsorted(tout, 12.0, side="right"))
        return xout, xout[st["outputs"] - 1], st, 2
    monkeypatch.setattr(integrate.Dop853, "run", stops_at_12)
    with pytest.raises(core.SimulationError, match="dop853 failed after t = 12 s") as e:
        core.simulate(s, lib)
    part = e.value.result
    assert not part.complete and part.t[-1] == 12.0
    n = len(part.t)
    np.testing.assert_array_equal(part.t, full.t[:n])
    np.testing.assert_array_equal(part.x, full.x[:n])


def test_periods_with_held_inputs(lib):
    """The generic use (a sampled-data loop's periods): the plant (7) with tau held on each
    period of 0.1 s, inputs (x, tau, p, env) without t, against CVODES."""
    plant = lib.function("plant")
    s = params.paper()
    vals = s.named_values()
    p = [vals[n] for n in lib.names("plant", "inputs", "p")]
    env = [vals[n] for n in lib.names("plant", "inputs", "env")]
    Ts, K = 0.1, 20
    taus = np.column_stack([1500 + 100 * np.sin(np.arange(K)), 50 * np.cos(np.arange(K))])
    P = np.array([np.concatenate([tk, p, env]) for tk in taus])
    x0 = np.array([1.0, -2.0, 0.3, 0.5, 0.1, -0.05])
    tseg = np.arange(K + 1) * Ts
    d = integrate.Dop853(lib.path, plant)
    X, xf, _, code = d.run(x0, tseg, P, tseg[1:], 1e-11, 1e-11)
    assert code == 0
    xs, xk = ca.SX.sym("x", 6), ca.SX.sym("P", P.shape[1])
    # CVODES needs derivatives: the serialized (SX) plant, the same expressions
    sx_plant = loader.library("tanh", "serialized").function("plant")
    ode = sx_plant(xs, xk[:2], xk[2:2 + len(p)], xk[2 + len(p):])
    I = ca.integrator("z", "cvodes", {"x": xs, "p": xk, "ode": ode}, 0.0, Ts,
                      {"abstol": 1e-13, "reltol": 1e-13})
    x = x0
    for k in range(K):
        x = np.array(I(x0=x, p=P[k])["xf"]).ravel()
        np.testing.assert_allclose(X[k], x, rtol=1e-8, atol=1e-8)


def test_diagnostics_bit_identical_to_mapped(lib):
    """The diagnostics and cost evaluated from C at every sample are bit for bit those of the
    previous path (CasADi's map over the samples with the parameter matrix), on a CVODES run
    with a tau_rd step (two segments, a sample at the switch)."""
    s = params.paper().replace(solver={"integrator": "cvodes", "t_final": 20.0})
    r = core.simulate(s, lib)
    segs = core.segments(s)
    pv = [core.parameter_vector(lib, "ode_of", s, c, tr) for _, _, c, tr in segs]
    which = np.minimum(np.searchsorted([b for _, b, _, _ in segs], r.t, side="left"),
                       len(segs) - 1)
    P = np.array(pv)[which]
    D = lib.function("diagnostics_of")
    out = D.map(len(r.t), "thread", 2)(r.x.T, P.T)
    for name, o in zip([D.name_out(i) for i in range(D.n_out())], out):
        np.testing.assert_array_equal(r.diag[name], np.array(o).T)
    cost = lib.function("cost_of").map(len(r.t), "thread", 2)(r.x.T, P.T)
    np.testing.assert_array_equal(r.diag["cost"], np.array(cost).T)


def test_montecarlo_dop853_matches_cvodes(lib):
    """Monte Carlo rows by dop853 (auto) and by CVODES on the same 6 draws: the same
    convergence flags and settling times."""
    base = params.fast().replace(solver={"t_final": 60.0, "dt": 0.1, "rtol": 1e-8,
                                         "atol": 1e-8})
    a = montecarlo.run_chunk(montecarlo._as_dict(base), list(range(6)), 0, 50.0, False,
                             "tanh", "compiled")
    b = montecarlo.run_chunk(montecarlo._as_dict(base.replace(solver={"integrator": "cvodes"})),
                             list(range(6)), 0, 50.0, False, "tanh", "compiled")
    assert [r["converged"] for r in a] == [r["converged"] for r in b]
    assert [r["t_settle"] for r in a] == [r["t_settle"] for r in b]
    np.testing.assert_allclose([r["peak_tau_u"] for r in a], [r["peak_tau_u"] for r in b],
                               rtol=1e-5)


def _steps(d):
    """20 steps of 0.2 s of the toy problem with dense outputs (the numbers to compare)."""
    x, out, p = np.array([1.0, 0.0, 0.2, 0.0]), [], np.array([0.7, 1.3])
    for k in range(20):
        x, y = d.step(0.2 * k, x, p, 0.2, theta=0.37)
        out += [x, y]
    return np.array(out)


def test_compiler_refusing_native_options_gets_the_portable_build(tmp_path, monkeypatch, toy):
    """A compiler that rejects -march=native still builds the integrator, with the portable
    options; the default build uses the native ones and the CPU's identity (in the cache key),
    and gives the same numbers as the portable one, bit for bit (contraction off)."""
    real = loader.find_compiler()
    fake = tmp_path / "cc"
    fake.write_text("#!/bin/sh\nfor a in \"$@\"; do\n  if [ \"$a\" = -march=native ]; then\n"
                    "    echo 'error: unrecognized option -march=native' >&2; exit 1\n  fi\n"
                    f"done\nexec {real} \"$@\"\n")
    fake.chmod(0o755)
    monkeypatch.setenv("ODIN_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", str(fake))
    integrate._c_library.cache_clear()
    try:
        path = pathlib.Path(integrate._c_library()._name)
        record = json.loads(path.with_name(path.name + ".json").read_text())
        assert "-march=native" not in record["command"]
        assert record["command"].split()[1:] == list(integrate.CFLAGS)
        c, *_ = integrate.tableau()
        assert c[11] == 1.0
        portable = _steps(integrate.Dop853(toy[0]._gen._name, _toy_function()))
    finally:
        integrate._c_library.cache_clear()
    monkeypatch.setenv("CC", real)
    try:
        path = pathlib.Path(integrate._c_library()._name)
        command = json.loads(path.with_name(path.name + ".json").read_text())["command"]
        assert "-march=native" in command and f"-DODIN_CPU={integrate._cpu_id()}" in command
        native = _steps(integrate.Dop853(toy[0]._gen._name, _toy_function()))
    finally:
        # the library the rest of the session uses: built in the real cache with the real
        # compiler again (other tests swap CC for fakes and rely on it being loaded already)
        monkeypatch.undo()
        integrate._c_library.cache_clear()
        integrate._c_library()
    np.testing.assert_array_equal(native, portable)


_LIBRARIES = ("_c_library", "_py_library", "_rodas_library", "_py_rodas_library",
              "_bdf_library", "_py_bdf_library", "_adams_library", "_py_adams_library")


def _clear_integrator_libraries():
    for name in _LIBRARIES:
        getattr(integrate, name).cache_clear()


def test_every_integrator_gives_the_portable_builds_numbers(tmp_path, monkeypatch):
    """The four C integrators built with -march=native (contraction off) give the samples of
    their portable build bit for bit on the Section 6 loop. -ffp-contract=off alone does not
    promise it: GCC 12's vectorizer emits a fused vfmaddsub in CasADi's plant function in
    spite of it (docs/speed.md), so a change of the C code or of the compiler could fuse a
    product here too."""
    real = loader.find_compiler()
    fake = tmp_path / "cc"
    fake.write_text("#!/bin/sh\nfor a in \"$@\"; do\n  if [ \"$a\" = -march=native ]; then\n"
                    "    echo \"cc: error: unrecognized command-line option '-march=native'\" >&2\n"
                    "    exit 1\n  fi\ndone\n"
                    f"exec {real} \"$@\"\n")
    fake.chmod(0o755)
    lib = loader.library("tanh", "compiled")
    runs = [(m, params.fast(t_final=20.0, integrator=m, feedback=fb))
            for m, fb in (("dop853", "output"), ("adams", "output"), ("bdf", "state"),
                          ("rodas", "state"))]
    native = {m: core.simulate(s, lib) for m, s in runs}
    monkeypatch.setattr(integrate, "_INSTANCES", {})
    monkeypatch.setenv("ODIN_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", str(fake))
    _clear_integrator_libraries()
    try:
        portable = {m: core.simulate(s, lib) for m, s in runs}
        commands = [json.loads(pathlib.Path(p).read_text())["command"]
                    for p in (tmp_path / "cache").glob("*/*.so.json")]
    finally:
        monkeypatch.undo()
        _clear_integrator_libraries()      # the real cache's libraries, for the other tests
        integrate._c_library()
    assert len(commands) == 4 and not any("-march=native" in c for c in commands), commands
    for m, _ in runs:
        assert portable[m].stats["integrator"] == native[m].stats["integrator"] == m
        np.testing.assert_array_equal(portable[m].x, native[m].x, err_msg=m)


def test_the_time_origin_does_not_matter(tmp_path):
    """The same run from t0 = 0 to 1e7 (c_functions.check_time_origin): dop853 takes the
    step t_new - t a double can take, as SciPy's DOP853 does."""
    check_time_origin(integrate.Dop853, tmp_path)
