"""odin.integrate's adams: Shampine and Gordon's variable-step, variable-order Adams PECE
(DE/STEP/INTRP) in C (odin/csrc/adams.c).

Expected values come from elsewhere: a statement-for-statement Python transliteration of the
published STEP and INTRP (tests/shampine_gordon.py), whose accepted steps, orders and samples
the C code must reproduce; the two-body problem of DETEST (class D: Kepler orbits of
eccentricity e, whose solution Kepler's equation gives); the restart at a cut (two runs
chained = one run of two segments); and CVODES at tight tolerances on the project's
output-feedback loop (the reference of the closed loop).
"""
import math

import casadi as ca
import numpy as np
import pytest
from c_functions import check_ctrl_c, check_nan_rhs, compiled
from shampine_gordon import run as sg_run

from odin import core, integrate, loader, params

E = 0.5        # eccentricity of the orbit (DETEST D3)


@pytest.fixture(scope="module")
def lib():
    return loader.library("tanh", "compiled")


def _kepler_function():
    """The two-body problem q'' = -q / |q|^3 (x = (q1, q2, q1', q2')), times p0 (1 here; 0
    freezes the state: a segment input)."""
    t, x, p = ca.SX.sym("t"), ca.SX.sym("x", 4), ca.SX.sym("p", 1)
    z, u = ca.SX.sym("z", 0), ca.SX.sym("u", 0)
    r3 = (x[0] ** 2 + x[1] ** 2) ** 1.5
    ode = p[0] * ca.vertcat(x[2], x[3], -x[0] / r3, -x[1] / r3)
    return ca.Function("kepler_ab", [t, x, z, p, u],
                       [ode, ca.SX(0, 1), ca.SX(0, 1), ca.SX(0, 1)],
                       ["t", "x", "z", "p", "u"], ["ode", "alg", "quad", "zero"])




@pytest.fixture(scope="module")
def kepler(tmp_path_factory):
    F = _kepler_function()
    return integrate.Adams(compiled(F, tmp_path_factory.mktemp("kepler_ab")), F), F


X0 = np.array([1 - E, 0.0, 0.0, math.sqrt((1 + E) / (1 - E))])


def kepler_exact(t):
    """The orbit from X0 (period 2 pi): Kepler's equation E_a - e sin E_a = t by Newton."""
    t = np.atleast_1d(np.asarray(t, float))
    ea = t.copy()
    for _ in range(50):
        ea = ea - (ea - E * np.sin(ea) - t) / (1 - E * np.cos(ea))
    c, s, d = np.cos(ea), np.sin(ea), 1 - E * np.cos(ea)
    b = math.sqrt(1 - E * E)
    return np.column_stack([c - E, b * s, -s / d, b * c / d])


def test_steps_orders_and_samples_are_the_published_algorithms(kepler):
    """Two orbits at rtol = atol = 1e-9: the C code takes the accepted steps of the
    transliterated STEP (same number, sizes equal to 1e-12 relative), rejects as many, and its
    samples (INTRP between the steps) and final state equal the transliteration's to 1e-12;
    the orders used climb to at least 8 (a variable-order method at work, not a fixed one)."""
    a, F = kepler
    tseg, pseg = [0.0, 4 * math.pi], [[1.0]]
    tout = np.linspace(0.1, 4 * math.pi, 97)
    xs, xf, st, code = a.run(X0, tseg, pseg, tout, 1e-9, 1e-9, log_steps=100000)
    assert code == 0
    f = (lambda t, x, p: np.asarray(F(t, x, [], p, [])[0]).ravel())
    ys, yf, hs, rejected, orders = sg_run(f, X0, tseg, pseg, tout, 1e-9, 1e-9)
    assert st["steps"] == len(hs) and st["rejected_steps"] == rejected, (st, len(hs), rejected)
    np.testing.assert_allclose(st["h"], hs, rtol=1e-12)
    np.testing.assert_allclose(xs, ys, rtol=0, atol=1e-12)
    np.testing.assert_allclose(xf, yf, rtol=0, atol=1e-12)
    # one evaluation to start, two per accepted step (PECE), one per rejected one (its
    # predictor's)
    assert orders.max() >= 8 and st["rhs_evals"] == 1 + 2 * st["steps"] + rejected


def test_compensated_summation_is_the_published_algorithms(kepler):
    """At rtol = atol = 1e-14 the tolerance is within 100x of the rounding level and STEP sums
    the predictor and corrector with compensation (phi_15, phi_16): one orbit, the same steps
    and samples as the transliteration, and within 1e-12 of Kepler's equation."""
    a, F = kepler
    tout = np.linspace(0.1, 2 * math.pi, 20)
    xs, xf, st, code = a.run(X0, [0.0, 2 * math.pi], [[1.0]], tout, 1e-14, 1e-14,
                             log_steps=100000)
    f = (lambda t, x, p: np.asarray(F(t, x, [], p, [])[0]).ravel())
    ys, yf, hs, rejected, _ = sg_run(f, X0, [0.0, 2 * math.pi], [[1.0]], tout, 1e-14, 1e-14)
    assert code == 0 and st["steps"] == len(hs) and st["rejected_steps"] == rejected
    np.testing.assert_allclose(st["h"], hs, rtol=1e-13)
    np.testing.assert_allclose(xs, ys, rtol=0, atol=1e-14)
    assert np.max(np.abs(xs - kepler_exact(tout))) < 1e-12


@pytest.mark.parametrize("tol", [1e-10, 5e-11])
def test_the_output_feedback_run_is_the_published_algorithms(lib, tol):
    """The Section 6 output-feedback run (two segments, 21 states, 1201 samples): the C code
    and the transliterated STEP/INTRP take the same accepted and rejected steps and give the
    same samples and final state (to 1e-13; the arithmetic is the same, operation for
    operation), at the default tolerance and at one where the final-state error is 10x
    dop853's (docs/speed.md): that error is the method's, not the C code's."""
    s = params.paper(feedback="output")
    fname = "ode_of"
    grid, x0 = core.output_grid(s), core.initial_state(lib, s)
    segs = core.segments(s)
    tseg = [segs[0][0]] + [b for _, b, _, _ in segs]
    P = np.array([core.parameter_vector(lib, fname, s, c, r) for _, _, c, r in segs])
    xs, xf, st, code = integrate.adams(lib, fname).run(x0, tseg, P, grid[1:], tol, tol,
                                                       log_steps=100000)
    F = lib.function(fname)
    ys, yf, hs, rejected, _ = sg_run(lambda t, x, p: np.asarray(F(t, x, [], p, [])[0]).ravel(),
                                     x0, tseg, P, grid[1:], tol, tol)
    assert code == 0 and st["steps"] == len(hs) and st["rejected_steps"] == rejected
    np.testing.assert_allclose(st["h"], hs, rtol=1e-13)
    scale = np.maximum(np.abs(ys), 1.0)
    assert np.max(np.abs(xs - ys) / scale) < 1e-13
    assert np.max(np.abs(xf - yf) / np.maximum(np.abs(yf), 1.0)) < 1e-13


def test_kepler_orbit_error_follows_the_tolerance(kepler):
    """DETEST D3 over 5 orbits against Kepler's equation: the tolerance bounds the error of
    each step, and the error at the samples is larger by the orbit's amplification (the phase
    error grows with every revolution), within 2e4 tol at tol = 1e-7 and 1e-10; asking 1000x
    more accuracy gives at least 1000x less error for less than twice the evaluations (the
    order rises with the accuracy asked)."""
    a, _ = kepler
    T = 10 * math.pi
    tout = np.linspace(0.05, T, 400)
    errs, evals = [], []
    for tol in (1e-7, 1e-10):
        xs, xf, st, code = a.run(X0, [0.0, T], [[1.0]], tout, tol, tol)
        assert code == 0
        errs.append(np.max(np.abs(xs - kepler_exact(tout))))
        evals.append(st["rhs_evals"])
        assert errs[-1] < 2e4 * tol, (tol, errs[-1])
    assert errs[1] < errs[0] / 1000, errs
    assert evals[1] < 2 * evals[0], evals


def test_a_cut_restarts_it(kepler):
    """A run of two segments is the two runs chained from the state at the cut, bit for bit
    (the restart at order 1 and a new first step), with the samples at and after the cut;
    with p0 = 0 on the second segment the state stays at the cut's."""
    a, _ = kepler
    cut, T = 2.0, 5.0
    tout = np.array([0.5, 1.0, 2.0, 3.0, 5.0])
    xs, xf, st, _ = a.run(X0, [0.0, cut, T], [[1.0], [1.0]], tout, 1e-10, 1e-10)
    x1, xa, st1, _ = a.run(X0, [0.0, cut], [[1.0]], tout[:3], 1e-10, 1e-10)
    x2, xb, st2, _ = a.run(xa, [cut, T], [[1.0]], tout[3:], 1e-10, 1e-10)
    np.testing.assert_array_equal(xs, np.vstack([x1, x2]))
    np.testing.assert_array_equal(xf, xb)
    assert st["steps"] == st1["steps"] + st2["steps"]
    np.testing.assert_allclose(xs, kepler_exact(tout), atol=1e-8)
    xs0, _, _, _ = a.run(X0, [0.0, cut, T], [[1.0], [0.0]], tout, 1e-10, 1e-10)
    np.testing.assert_array_equal(xs0[3], xs0[2])
    np.testing.assert_array_equal(xs0[4], xs0[2])


def test_max_steps_and_bad_output_times(kepler):
    """More than max_steps accepted steps between two output times: code 1 with the samples
    before written; an output time outside the segments: refused."""
    a, _ = kepler
    tout = np.array([0.01, 0.02, 6.0])
    xs, _, st, code = a.run(X0, [0.0, 6.0], [[1.0]], tout, 1e-12, 1e-12, max_steps=20)
    assert code == 1 and st["outputs"] == 2, (code, st)
    np.testing.assert_allclose(xs[:2], kepler_exact(tout[:2]), atol=1e-10)
    with pytest.raises(ValueError, match="output times"):
        a.run(X0, [0.0, 1.0], [[1.0]], [2.0], 1e-8, 1e-8)


def test_right_hand_side_turning_nan_is_reported_as_such(tmp_path):
    """x' = sqrt(p0 - t): NaN after t = p0. The code says the right-hand side was not finite
    (3), and the outputs before p0 are on the exact solution x = (2/3) (p0^(3/2) -
    (p0 - t)^(3/2))."""
    check_nan_rhs(integrate.Adams, tmp_path, "sq_ab")


def test_ctrl_c_stops_a_run(kepler):
    """Ctrl-C in the main thread (the C code polls Python's signals every 32 steps) raises
    KeyboardInterrupt from a long run within a second; in a worker thread the flag that
    odin.errors' handler sets stops run and batch (code 7, KeyboardInterrupt)."""
    a, _ = kepler
    T = 2e5 * math.pi          # seconds of steps at this tolerance
    check_ctrl_c(lambda: a.run(X0, [0.0, T], [[1.0]], [T], 1e-12, 1e-12, max_steps=0),
                 [lambda: a.run(X0, [0.0, T], [[1.0]], [T], 1e-12, 1e-12, max_steps=0),
                  lambda: a.batch(np.array([X0, X0]), [0.0, T], [[[1.0]], [[1.0]]], [T],
                                  1e-12, 1e-12, max_steps=0)])


def test_batch_is_runs_one_by_one(kepler):
    """batch (the Monte Carlo's call) gives each run's samples as run does, bit for bit."""
    a, _ = kepler
    x0s = np.array([X0, X0 * 1.01])
    tout = np.linspace(0.5, 6.0, 12)
    xb, stb, codes = a.batch(x0s, [0.0, 6.0], [[[1.0]], [[1.0]]], tout, 1e-9, 1e-9)
    assert list(codes) == [0, 0]
    for i in range(2):
        xs, _, st, _ = a.run(x0s[i], [0.0, 6.0], [[1.0]], tout, 1e-9, 1e-9)
        np.testing.assert_array_equal(xb[i], xs)
        assert stb[i][integrate.STATS.index("rhs_evals")] == st["rhs_evals"]


def test_agrees_with_cvodes_on_the_output_feedback_loop(lib):
    """The Section 6 output-feedback run at rtol = atol = 1e-10 through core.simulate with
    --integrator adams against CVODES at 1e-13: within 2e-7 at every sample (largest relative
    element; the largest difference, at t = 36.4 s, is a sample inside a step where the
    solution bends sharply, INTRP's error; dop853's is 7e-9 there) and within 1e-9 at the final
    state (CVODES at 1e-13 is itself about 2e-10 from dop853 at 1e-14 there), with fewer
    than a third of dop853's evaluations."""
    s = params.paper(feedback="output")
    ref = core.simulate(s.replace(solver={"rtol": 1e-13, "atol": 1e-13,
                                          "integrator": "cvodes"}), lib)
    r = core.simulate(s.replace(solver={"integrator": "adams"}), lib)
    d = core.simulate(s.replace(solver={"integrator": "dop853"}), lib)
    assert r.stats["integrator"] == "adams" and r.stats["segments"] == 2
    err = np.abs(r.x - ref.x) / np.maximum(np.abs(ref.x), 1.0)
    assert err.max() < 2e-7, err.max()
    assert err[-1].max() < 1e-9, err[-1].max()
    np.testing.assert_array_equal(r.t, ref.t)
    assert 3 * r.stats["rhs_evals"] < d.stats["rhs_evals"], (r.stats, d.stats)


def test_refused_where_it_does_not_run(lib):
    """The sampled-data loop does not run adams: it refuses it with a ParameterError naming
    the setting; the Monte Carlo runs it (its rows as the continuous runs give them)."""
    from odin import montecarlo, sampled
    s = params.fast(t_final=1.0).replace(solver={"integrator": "adams"})
    with pytest.raises(params.ParameterError, match="integrator = adams"):
        sampled.simulate(s.replace(controller={"sample_time": 0.01}), lib)
    rows = montecarlo.sweep(s.replace(solver={"t_final": 5.0}), 2, 0, progress=False)
    rows = rows[0] if isinstance(rows, tuple) else rows
    assert len(rows) == 2 and all(r["status"] == "ok" for r in rows)
