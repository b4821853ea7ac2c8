"""The asymmetric scenario (scenarios/asymmetric.toml) in both feedback modes: the initial state
against the reference, convergence, the bounds (8), and the tau_ud prefilter against its
analytic step response."""
import math
import pathlib

import numpy as np
import pytest

from conftest import RTOL_REFERENCE, TRACKING_TOL
from odin import core, params, scenario
from reference import functions, lyapunov, model, mpf, observers, workdps

SCENARIO = pathlib.Path(__file__).resolve().parent.parent / "scenarios" / "asymmetric.toml"
# Measured (45 s, rtol = atol = 1e-10): every tracking error below 1e-3 from 33.7 s (of) and
# 33.6 s (sf); at 45 s the largest tracking error is 4.8e-5, the largest load-estimate error
# 8.4e-7 (of) and 2.0e-7 (sf), the state-observer error 2.2e-9 (of).
SETTLED_FROM = 40.0        # s: all tracking errors below TRACKING_TOL from here on
FINAL_TRACKING = 1e-4      # largest tracking error at t_final
FINAL_LOAD_ERROR = 1e-5    # N, N m: largest |tau_tilde| at t_final
FINAL_STATE_ERROR = 1e-7   # m/s, rad/s: largest |X2_tilde|, |r_tilde| at t_final
# tau_ud, its first and second derivative against the closed form, relative to the step size
# |cmd - tau_ud0| times omega_ud^k for the k-th derivative (CVODES at rtol = atol = 1e-10;
# measured 4.2e-10 at worst)
RTOL_PREFILTER = 1e-8
INIT_RTOL = 1e-12          # the initial state against the reference, per element
# conditioning of an element along the run: spread of the reference over N_CONDITIONING draws
# of relative input noise INPUT_ROUNDING (about 5 ulp), times COND_FACTOR
INPUT_ROUNDING = 1e-15
N_CONDITIONING = 3
COND_FACTOR = 100


@pytest.fixture(scope="module")
def asym():
    return scenario.load(SCENARIO)


@pytest.fixture(scope="module", params=["output", "state"])
def run(request, asym):
    s = asym.replace(solver={"feedback": request.param})
    return core.simulate(s)


def test_scenario_is_asymmetric(asym):
    g, w, ref, i = asym.gains, asym.weights, asym.reference, asym.initial
    assert g.k11 != g.k12 and g.k21 != g.k22 and g.kEl1 != g.kEl2
    assert g.k1El1 != g.k1El2 and g.k2El1 != g.k2El2 and g.k1El1 != g.k2El1
    assert g.k1Er != g.k2Er and g.beta_u1 != g.beta_r1
    assert len({w.rho1, w.rho2, w.rho3}) == 3
    assert ref.omega_ud != 1 and ref.tau_ud_steps and i.Xhat2_0[0] != i.Xhat2_0[1] != 0


def test_initial_state_matches_reference(run):
    """x(0): plant and reference as given, tau_ud at rest, X_hat2(0) and r_hat(0) in their
    places, and xi(0) at the centre computed by the reference."""
    s = run.scenario
    i, ref = s.initial, s.reference
    v = s.named_values()
    x0 = dict(zip(run.state_names, run.x[0]))
    want = dict(zip(lyapunov.PLANT, (*i.eta0, *i.nu0)))
    want.update(zip(lyapunov.REF, (*ref.eta_d0, *ref.nu_d0)))
    want.update(tau_ud=ref.tau_ud0, dtau_ud=0.0, ddtau_ud=0.0)
    with workdps():
        P = {k: mpf(float(val)) for k, val in v.items() if not isinstance(val, str)}
        if s.solver.feedback == "state":
            xi = observers.centre_sf(P, [mpf(want[n]) for n in lyapunov.PLANT])
        else:
            xi = observers.centre_of(P, [mpf(want[n]) for n in lyapunov.PLANT[:3]],
                                     [0, 0, mpf(i.Xhat2_0[0]), mpf(i.Xhat2_0[1]), 0,
                                      mpf(i.r_hat0)])
    want.update(zip(lyapunov.OBS[params.SUFFIX[s.solver.feedback]], (float(z) for z in xi)))
    assert set(want) == set(x0)
    bad = {n: (x0[n], want[n]) for n in want
           if abs(x0[n] - want[n]) > INIT_RTOL * abs(want[n])}
    assert not bad, bad


def test_converges_and_estimates_stay_in_bounds(run):
    s = run.scenario
    assert run.complete and run.t[-1] == s.solver.t_final
    lo, hi = s.bounds.lo_hi()
    th = run.diag["tau_hat"]
    for k, name in enumerate(("tau_hat_Eu", "tau_hat_Ev", "tau_hat_Er")):
        assert np.all((th[:, k] >= lo[k]) & (th[:, k] <= hi[k])), \
            (name, th[:, k].min(), th[:, k].max(), lo[k], hi[k])
    e = np.abs(run.diag["errors"])
    late = run.t >= SETTLED_FROM
    assert np.all(e[late] < TRACKING_TOL), e[late].max(axis=0)
    assert e[-1].max() < FINAL_TRACKING, e[-1]
    assert np.abs(run.diag["tau_tilde"][-1]).max() < FINAL_LOAD_ERROR, run.diag["tau_tilde"][-1]
    assert np.abs(run.diag["state_tilde"][-1]).max() < FINAL_STATE_ERROR


def test_tau_ud_follows_the_analytic_step_response(run):
    """tau_ud(t) = cmd + (tau0 - cmd) exp(-w (t - ts)) (1 + w (t - ts) + (w (t - ts))^2 / 2)
    after the step at ts (derived in tests/reference/model.py), and its two derivatives."""
    ref = run.scenario.reference
    (ts, cmd), = ref.tau_ud_steps
    w, tau0 = ref.omega_ud, ref.tau_ud0
    step = abs(cmd - tau0)
    sim = np.column_stack([run.state(n) for n in ("tau_ud", "dtau_ud", "ddtau_ud")])
    with workdps():
        exact = np.array([[float(z) for z in model.prefilter_step(mpf(t - ts), mpf(tau0),
                                                                   mpf(cmd), mpf(w))]
                          for t in run.t])
    for k, name in enumerate(("tau_ud", "dtau_ud", "ddtau_ud")):
        err = np.abs(sim[:, k] - exact[:, k])
        assert err.max() <= RTOL_PREFILTER * step * w**k, (name, err.max(), run.t[err.argmax()])
    # the transient is really there: tau_ud' reaches its analytic peak 2 e^-2 w |step| at 2/w
    peak = 2 * math.exp(-2) * w * step
    assert abs(np.abs(sim[:, 1]).max() - peak) < 1e-3 * peak


def _reference_rows(mode, sigma, values):
    want = functions.evaluate(f"diagnostics_{mode}", sigma, values)
    want["cost"] = functions.evaluate(f"cost_{mode}", sigma, values)["cost"]
    return {k: np.array([float(z) for z in v]) for k, v in want.items()}


def test_sampled_diagnostics_match_the_reference(run, rng):
    """The diagnostics and cost the runtime evaluates along the run (mapped over the samples,
    each with its segment's parameters) equal the reference at the simulated states, element by
    element: at the start, at both switches (5 s: tau_ud command, 12 s: tau_rd) and between.

    Along a run some elements are differences of nearly equal numbers (the sigma arguments at
    the centre start, the tracking and observer errors once they are small), so their value is
    ill-conditioned in the state itself. Each element's tolerance is therefore
    RTOL_REFERENCE |reference| plus COND_FACTOR times its own conditioning: the spread of the
    reference when every input moves by INPUT_ROUNDING relative (a property of the element,
    measured on the reference, not on the implementation)."""
    s = run.scenario
    mode = params.SUFFIX[s.solver.feedback]
    base = {**s.named_values(), "omega_ud": s.reference.omega_ud}
    segs = core.segments(s)
    for t in (0.0, 5.0, 7.3, 12.0, 12.05, 30.0, s.solver.t_final):
        k = int(np.flatnonzero(np.isclose(run.t, t, rtol=0, atol=1e-9))[0])
        # the segment a sample belongs to: the first whose end is at or after it
        _, _, cmd, tau_rd = next(g for g in segs if g[1] >= run.t[k] - 1e-12)
        values = {**base, **dict(zip(run.state_names, run.x[k])), "tau_ud_cmd": cmd,
                  "tau_rd": tau_rd}
        want = _reference_rows(mode, s.solver.saturation, values)
        spread = {out: np.zeros_like(w) for out, w in want.items()}
        for _ in range(N_CONDITIONING):
            noisy = {n: v * (1 + INPUT_ROUNDING * rng.standard_normal())
                     for n, v in values.items()}
            for out, w in _reference_rows(mode, s.solver.saturation, noisy).items():
                spread[out] = np.maximum(spread[out], np.abs(w - want[out]))
        for out, w in want.items():
            got = run.diag[out][k]
            tol = RTOL_REFERENCE * np.abs(w) + COND_FACTOR * spread[out]
            bad = [(name, g, ww, tt) for name, g, ww, tt in
                   zip(run.diag_names[out], got, w, tol) if not abs(g - ww) <= tt]
            assert not bad, (t, out, bad)
