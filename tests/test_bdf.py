"""odin.integrate's bdf: SciPy's variable-order BDF (NDF) method in C (odin/csrc/bdf.c) on the
generated exact Jacobian.

Expected values come from elsewhere: SciPy's own scipy.integrate.BDF, the reference
implementation of the same algorithm, run through Python on the same right-hand side and
Jacobian (the same accepted steps, evaluations, Jacobians and LU factorizations, the step
sizes equal up to the rounding the error estimate amplifies: it is a difference of nearly
equal numbers, computed by another LU and other BLAS sums); the published reference value
of the stiff Van der Pol problem (Hairer-Wanner's VDPOL, y(2) of the Test Set for IVP
Solvers); exact solutions; and CVODES at a tight tolerance on the project's state-feedback
loop (the reference of the closed loop).
"""
import inspect
import sys

import casadi as ca
import numpy as np
import pytest
from c_functions import check_ctrl_c, check_nan_rhs, check_time_origin, compiled, dae
from scipy.integrate import BDF

from odin import core, integrate, loader, params


@pytest.fixture(scope="module")
def lib():
    return loader.library("tanh", "compiled")


def _vdpol():
    """Van der Pol in Hairer-Wanner's stiff scaling, eps = p."""
    t, x, p = ca.SX.sym("t"), ca.SX.sym("x", 2), ca.SX.sym("p", 1)
    return dae("vdpol_bdf", t, x, p, ca.vertcat(x[1], ((1 - x[0] ** 2) * x[1] - x[0]) / p[0]))


def _robertson():
    """Robertson's chemical kinetics (Hairer-Wanner's ROBER), rate constants p."""
    t, x, k = ca.SX.sym("t"), ca.SX.sym("x", 3), ca.SX.sym("p", 3)
    return dae("rober_bdf", t, x, k, ca.vertcat(
        -k[0] * x[0] + k[2] * x[1] * x[2],
        k[0] * x[0] - k[2] * x[1] * x[2] - k[1] * x[1] ** 2,
        k[1] * x[1] ** 2))


def _rejection_lines():
    """The lines of SciPy's BDF._step_impl that shrink a step it rejects (a Newton iteration
    that failed on a current Jacobian, an error test that failed): ``h_abs *= factor``."""
    lines, first = inspect.getsourcelines(BDF._step_impl)
    found = {first + i for i, text in enumerate(lines) if text.strip() == "h_abs *= factor"}
    assert len(found) == 2, found      # SciPy's two rejections; else this reading is stale
    return found


def _scipy_steps(F, J, jx, t0, t1, x0, p, rtol, atol):
    """SciPy's BDF on F and its Jacobian J (output jx) through Python: (accepted step
    sizes, final state, solver); ``solver.rejected`` counts the steps SciPy rejected (SciPy
    keeps no count: the lines that shrink a rejected step are counted as they run)."""
    def fun(t, y):
        return np.array(F(t, y, [], p, [])[0]).ravel()

    def jac(t, y):
        return np.array(J(t, y, [], p, [], *[0] * (J.n_in() - 5))[jx])
    sol = BDF(fun, t0, np.array(x0, float), t1, rtol=rtol, atol=atol, jac=jac)
    code, lines, rejected = BDF._step_impl.__code__, _rejection_lines(), [0]

    def trace(frame, event, arg):
        if frame.f_code is not code:
            return None
        if event == "line" and frame.f_lineno in lines:
            rejected[0] += 1
        return trace
    ts = [sol.t]
    sys.settrace(trace)
    try:
        while sol.status == "running":
            sol.step()
            ts.append(sol.t)
    finally:
        sys.settrace(None)
    assert sol.status == "finished"
    sol.rejected = rejected[0]
    return np.diff(ts), sol.y, sol


@pytest.fixture(scope="module")
def problems(tmp_path_factory):
    out = {}
    for make in (_vdpol, _robertson):
        F = make()
        out[F.name()] = (integrate.Bdf(compiled(F, tmp_path_factory.mktemp(F.name()),
                                                jacobian=True), F), F)
    return out


@pytest.mark.parametrize("name, x0, p, t1, tol", [
    ("vdpol_bdf", [2.0, 0.0], [1e-3], 2.0, (1e-6, 1e-6)),
    ("vdpol_bdf", [2.0, 0.0], [1e-6], 2.0, (1e-6, 1e-6)),
    ("vdpol_bdf", [2.0, 0.0], [1e-3], 2.0, (1e-5, 1e-8)),
    ("rober_bdf", [1.0, 0.0, 0.0], [0.04, 3e7, 1e4], 1e5, (1e-8, 1e-8)),
    ("rober_bdf", [1.0, 0.0, 0.0], [0.04, 3e7, 1e4], 1e5, (1e-6, 1e-10))])
def test_same_steps_as_scipy(problems, name, x0, p, t1, tol):
    """The whole run takes SciPy's decisions: as many accepted and rejected steps,
    right-hand sides, Jacobians and LU factorizations, every step size within 5e-4 (relative:
    rounding, amplified most on Van der Pol at eps = 1e-6, 1.3e-4 there; odin integrates
    with the step a double can take from t, SciPy with the requested one), the final state
    within 1e-9. An error in the NDF coefficients, the order selection, the rescaling of the
    differences or the Newton test changes the counts."""
    b, F = problems[name]
    J = F.jacobian()
    jx = [J.name_out(i) for i in range(J.n_out())].index("jac_ode_x")
    rtol, atol = tol
    hs, y, sol = _scipy_steps(F, J, jx, 0.0, t1, x0, p, rtol, atol)
    _, xf, st, code = b.run(x0, [0.0, t1], [p], [t1], rtol, atol, 10 ** 6, log_steps=10 ** 6)
    assert code == 0
    assert (st["steps"], st["rejected_steps"], st["rhs_evals"], st["jac_evals"],
            st["decompositions"]) == (len(hs), sol.rejected, sol.nfev, sol.njev, sol.nlu)
    assert sol.rejected > 0 or name == "rober_bdf"   # Van der Pol rejects 28 to 57 steps
    rel = np.abs(st["h"] - hs) / hs
    assert rel.max() < 5e-4, rel.max()
    assert np.max(np.abs(xf - y) / np.maximum(np.abs(y), 1e-3)) < 1e-9


def test_the_time_origin_does_not_matter(tmp_path):
    """The same run from t0 = 0 to 1e7 (c_functions.check_time_origin). Near t = 1e5 a
    double's spacing is 1.5e-11 s, in which x moves by 1.5e-8, 150 times atol: a difference
    table kept at the requested step instead of the one taken fails the error test at every
    step size there (SciPy's BDF stops at t0 with "Required step size is less than spacing
    between numbers"; so did this code)."""
    check_time_origin(integrate.Bdf, tmp_path, jacobian=True)


def test_same_steps_as_scipy_on_the_state_feedback_loop(lib):
    """The Section 6 state-feedback loop (18 states, two segments) at 1e-10: the first 50
    accepted steps equal SciPy's within 1e-6 (relative; at this tolerance the error estimate
    magnifies rounding about 1e6-fold, so later decisions can part), the counts within 2 %,
    the final states within 1e-7."""
    s = params.paper(feedback="state")
    fname = "ode_sf"
    segs = core.segments(s)
    tseg = [segs[0][0]] + [b for _, b, _, _ in segs]
    P = np.array([core.parameter_vector(lib, fname, s, cmd, tau) for _, _, cmd, tau in segs])
    x0 = core.initial_state(lib, s)
    b = integrate.bdf(lib, fname)
    F = lib.function(fname)
    hs, y, nfev = [], x0, 0
    for k in range(len(tseg) - 1):
        h, y, sol = _scipy_steps(F, b._J, b.jx_out, tseg[k], tseg[k + 1], y, P[k], 1e-10,
                                 1e-10)
        hs += list(h)
        nfev += sol.nfev
    hs = np.array(hs)
    _, xf, st, code = b.run(x0, tseg, P, [tseg[-1]], 1e-10, 1e-10, 10 ** 6, log_steps=10 ** 6)
    assert code == 0
    np.testing.assert_allclose(st["h"][:50], hs[:50], rtol=1e-6)
    assert abs(st["steps"] / len(hs) - 1) < 0.02 and abs(st["rhs_evals"] / nfev - 1) < 0.02
    assert np.max(np.abs(xf - y) / np.maximum(np.abs(y), 1.0)) < 1e-7


# Hairer-Wanner's VDPOL, eps = 1e-6, y(0) = (2, 0): y(2) of the Test Set for IVP Solvers
VDPOL_Y2 = np.array([1.706167732170483, -0.8928097010247975])


def test_stiff_van_der_pol_published_result(problems):
    """y(2) within 1e-6 of the published value at rtol = atol = 1e-9, the error shrinking
    with the tolerance, in a few thousand steps (an explicit method needs millions there:
    |lambda| ~ 1e6)."""
    b, _ = problems["vdpol_bdf"]
    errs = []
    for tol in (1e-6, 1e-9):
        _, x, st, code = b.run([2.0, 0.0], [0.0, 2.0], [[1e-6]], [2.0], tol, tol, 10 ** 6)
        assert code == 0
        errs.append(np.max(np.abs(x - VDPOL_Y2) / np.abs(VDPOL_Y2)))
    assert errs[1] < 1e-6 and errs[1] < errs[0] / 10, errs
    assert st["steps"] < 20000, st


def test_agrees_with_cvodes_on_the_state_feedback_loop(lib):
    """The Section 6 state-feedback run at rtol = atol = 1e-10 through core.simulate with
    --integrator bdf (recorded in the statistics): against CVODES at 1e-13, its largest error
    over the samples is within 10 times CVODES' own at 1e-10 (both are BDF codes of orders
    1 to 5 on the same tolerance), and below 1e-5."""
    s = params.paper(feedback="state")
    ref = core.simulate(s.replace(solver={"rtol": 1e-13, "atol": 1e-13,
                                          "integrator": "cvodes"}), lib)
    cv = core.simulate(s.replace(solver={"integrator": "cvodes"}), lib)
    r = core.simulate(s.replace(solver={"integrator": "bdf"}), lib)
    assert r.stats["integrator"] == "bdf" and 0 < r.stats["jac_evals"] < r.stats["steps"]
    np.testing.assert_array_equal(r.t, ref.t)

    def err(a):
        return np.max(np.abs(a.x - ref.x) / np.maximum(np.abs(ref.x), 1.0))
    assert err(r) < 10 * err(cv) and err(r) < 1e-5, (err(r), err(cv))


def test_two_segments_equal_two_runs_chained(problems):
    """A run over two segments (inputs changing at the cut) equals the second run started
    from the first's final state, bit for bit: every segment restarts at order 1."""
    b, _ = problems["vdpol_bdf"]
    tout = [0.5, 1.0, 1.5, 2.0]
    xs, xf, _, code = b.run([2.0, 0.0], [0.0, 1.0, 2.0], [[1e-3], [2e-3]], tout, 1e-8, 1e-8)
    assert code == 0
    xa, x1, _, _ = b.run([2.0, 0.0], [0.0, 1.0], [[1e-3]], tout[:2], 1e-8, 1e-8)
    xb, x2, _, _ = b.run(x1, [1.0, 2.0], [[2e-3]], tout[2:], 1e-8, 1e-8)
    np.testing.assert_array_equal(xs, np.vstack([xa, xb]))
    np.testing.assert_array_equal(xf, x2)


def test_dense_output_on_an_exact_solution(tmp_path):
    """x' = -50 (x - cos t): stiff, with the exact solution x = (2500 cos t + 50 sin t)/2501
    + C exp(-50 t); the samples between the steps (the dense output of the differences)
    are within 1e-7 of it at rtol = atol = 1e-9."""
    t, x, p = ca.SX.sym("t"), ca.SX.sym("x", 1), ca.SX.sym("p", 1)
    F = dae("prothero_bdf", t, x, p, -p[0] * (x[0] - ca.cos(t)))
    b = integrate.Bdf(compiled(F, tmp_path, jacobian=True), F)
    tout = np.linspace(0.05, 5.0, 100)
    xs, _, st, code = b.run([0.0], [0.0, 5.0], [[50.0]], tout, 1e-9, 1e-9, log_steps=10 ** 4)
    assert code == 0
    ends = np.cumsum(st["h"])
    assert not np.isin(tout[:-1], ends).any()       # every sample but the last inside a step
    c0 = -2500 / 2501
    exact = (2500 * np.cos(tout) + 50 * np.sin(tout)) / 2501 + c0 * np.exp(-50 * tout)
    np.testing.assert_allclose(xs[:, 0], exact, rtol=0, atol=1e-7)


def test_right_hand_side_turning_nan_is_reported_as_such(tmp_path):
    """x' = sqrt(p0 - t): NaN after t = p0. The code says the right-hand side was not finite
    (3), and the outputs before p0 are on the exact solution."""
    check_nan_rhs(integrate.Bdf, tmp_path, "sq_bdf", jacobian=True)


def test_max_steps_between_outputs(problems):
    """More than max_steps accepted steps between two output times: code 1, with the
    outputs before written."""
    b, _ = problems["vdpol_bdf"]
    xs, _, st, code = b.run([2.0, 0.0], [0.0, 2.0], [[1e-6]], [1e-9, 2.0], 1e-9, 1e-9, 50)
    assert code == 1 and st["outputs"] == 1
    assert st["steps"] >= 50


def test_refused_by_the_sampled_data_loop(lib):
    """The sampled-data loop does not run bdf: it refuses it with a ParameterError naming the
    setting, rather than running another integrator silently."""
    from odin import sampled
    s = params.fast(t_final=1.0).replace(solver={"integrator": "bdf"},
                                         controller={"sample_time": 0.01})
    with pytest.raises(params.ParameterError, match="integrator = bdf"):
        sampled.simulate(s, lib)


def test_monte_carlo_runs_it_for_state_feedback(tmp_path):
    """A state-feedback sweep with --integrator bdf runs bdf run by run: every column of its
    summary rows equals what core.simulate and metrics.summary_row give for the same draws
    (another code path: the diagnostics in NumPy), and its convergence flags and final
    errors those of the same sweep by CVODES."""
    import csv
    from odin import metrics, montecarlo
    base = params.fast().replace(solver={"feedback": "state", "t_final": 20.0, "dt": 0.1})
    rows = {}
    for which in ("bdf", "cvodes"):
        out = tmp_path / f"{which}.csv"
        montecarlo.sweep(base.replace(solver={"integrator": which}), 4, seed=5, chunk=2,
                         out_csv=out, progress=False)
        with open(out) as fh:
            rows[which] = list(csv.DictReader(fh))
    draws = montecarlo.Draws(base.replace(solver={"integrator": "bdf"}), 5, 50.0, False)
    for i in range(4):
        a, c = rows["bdf"][i], rows["cvodes"][i]
        assert a["status"] == "ok", a["status"]
        r = core.simulate(draws.scenario(i))
        assert r.stats["integrator"] == "bdf"
        want = metrics.summary_row(r, montecarlo.TOL)
        for key, v in want.items():
            if isinstance(v, float) and key in a:
                assert float(a[key]) == pytest.approx(v, rel=1e-6, abs=1e-12, nan_ok=True), key
        assert a["converged"] == c["converged"]
        assert float(a["final_max_error"]) == pytest.approx(float(c["final_max_error"]),
                                                            rel=1e-3, abs=1e-8)


def test_monte_carlo_reports_runs_bdf_cannot_finish(tmp_path):
    """A run that stops (here: max_num_steps = 5) is reported in its row's status, not
    written as if it had finished."""
    from odin import montecarlo
    base = params.fast().replace(solver={"feedback": "state", "t_final": 5.0,
                                         "integrator": "bdf", "max_num_steps": 5})
    rows = montecarlo.sweep(base, 2, seed=5, chunk=2, progress=False)
    assert all(r["status"].startswith("integrator failure") for r in rows), rows


def test_max_steps_counts_between_outputs_only(problems):
    """max_steps bounds the steps between two output times, not the run: with an output
    every 0.01 s the run takes more steps than max_steps and finishes."""
    b, _ = problems["vdpol_bdf"]
    tout = np.linspace(0.01, 2.0, 200)
    _, _, st, code = b.run([2.0, 0.0], [0.0, 2.0], [[1e-3]], tout, 1e-6, 1e-6, 150)
    assert code == 0 and st["steps"] > 150, st


def test_ctrl_c_stops_a_run(problems):
    """Ctrl-C in the main thread (the C code polls Python's signals every 32 steps) raises
    KeyboardInterrupt from a long run within a second; in a worker thread the flag that
    odin.errors' handler sets stops it (KeyboardInterrupt)."""
    b, _ = problems["vdpol_bdf"]

    def long_run():
        b.run([2.0, 0.0], [0.0, 1e5], [[1.0]], [1e5], 1e-12, 1e-12, max_steps=0)
    check_ctrl_c(long_run, [long_run])


def test_a_long_tight_state_feedback_run_finishes():
    """The Section 6 state-feedback loop over 600 s at rtol = atol = 1e-12: bdf reaches the
    end (it stopped at t = 532 s, "step size below 10 ulp of t", where xi_El2 crosses zero
    at about 2000 per second: a double's spacing in t moves it by 2e-10, 200 times atol) and
    its final state is CVODES' at the same tolerance within 1e-8 (4.9e-10 measured)."""
    s = params.paper(feedback="state").replace(solver={
        "t_final": 600.0, "dt": 10.0, "rtol": 1e-12, "atol": 1e-12, "max_num_steps": 10 ** 6})
    r = core.simulate(s.replace(solver={"integrator": "bdf"}))
    ref = core.simulate(s.replace(solver={"integrator": "cvodes"}))
    assert r.t[-1] == 600.0
    assert np.max(np.abs(r.x[-1] - ref.x[-1]) / np.maximum(np.abs(ref.x[-1]), 1.0)) < 1e-8
