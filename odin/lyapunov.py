"""odin lyapunov (odin lyapunov): where does V4' < 0 hold? (Theorem 4.1 rests on it.)

Samples the tracking-error space of the state-feedback loop (X1e, X2e, psi_e, r_e, and the
estimate errors tau~, zero or not), maps each point to a closed-loop state on the straight-line
and on the circle segment of the Section 6 reference, and evaluates the exact V4' of the
generated loop (cost_sf). Also reports V4' along a simulated run. Claims nothing beyond the
counts it prints; docs/lyapunov.md records a run.
"""
from __future__ import annotations

import math
import sys
import textwrap

import numpy as np

from . import core, errors, loader, params

# inverse of each generated saturation function, to place an estimate where asked
SIGMA_INVERSE = {"tanh": np.arctanh, "algebraic": lambda y: y / np.sqrt(1.0 - y * y)}


def reference_state(scenario, segment):
    """(x_d, y_d, psi_d, u_d, v_d, r_d) and tau_rd at the steady state of a segment of (9)."""
    v, ref = scenario.vehicle, scenario.reference
    tau_ud = ref.tau_ud0
    if segment == "line":
        return np.array([0.0, 0.0, 0.0, tau_ud / v.d_l, 0.0, 0.0]), 0.0
    tau_rd = ref.tau_rd_steps[-1][1]
    rd = tau_rd / v.d_r
    ud = tau_ud * v.d_l / (v.d_l**2 + (v.m * rd) ** 2)
    return np.array([0.0, 0.0, 1.0, ud, -v.m * ud * rd / v.d_l, rd]), tau_rd


def error_states(lib, scenario, errors, tau_hat, segment, mode="state"):
    """Closed-loop states (ode_<mode> order) with the given tracking errors (N x 6: X1e, X2e,
    psi_e, r_e) and estimates tau_hat (N x 3) about the reference of ``segment``; for output
    feedback the state estimates are exact (X2~ = 0, r~ = 0).
    Returns (states N x n, parameter vectors N x m)."""
    names = lib.names(f"ode_{params.SUFFIX[mode]}", "inputs", "x")
    obs_names = lib.names(f"controller_{params.SUFFIX[mode]}", "inputs", "xi")
    meas_names = lib.names(f"observer_centre_{params.SUFFIX[mode]}", "inputs", "meas")
    ref, tau_rd = reference_state(scenario, segment)
    k1 = np.array([scenario.gains.k11, scenario.gains.k12])
    b = scenario.bounds
    lo, hi = (np.array(v) for v in b.lo_hi())
    inv = SIGMA_INVERSE[scenario.solver.saturation]
    target_args = inv((tau_hat - (hi + lo) / 2) / ((hi - lo) / 2))
    fname = f"ode_{params.SUFFIX[mode]}"
    p = core.parameter_vector(lib, fname, scenario, scenario.reference.tau_ud0, tau_rd)
    diag = lib.function(f"diagnostics_{params.SUFFIX[mode]}")
    centre = lib.function(f"observer_centre_{params.SUFFIX[mode]}")
    values = scenario.named_values()
    p_centre = [values[n]
                for n in lib.names(f"observer_centre_{params.SUFFIX[mode]}", "inputs", "p")]
    xi_args = [n for n in obs_names if n.startswith("xi_")]   # the estimators' xi
    X = np.zeros((len(errors), len(names)))
    idx = {n: i for i, n in enumerate(names)}
    for k, (e, args) in enumerate(zip(errors, target_args)):
        x = np.zeros(len(names))
        x[[idx[n] for n in ("x_d", "y_d", "psi_d", "u_d", "v_d", "r_d")]] = ref
        x[idx["tau_ud"]] = scenario.reference.tau_ud0
        psi_d = ref[2]
        X2d = np.array([math.cos(psi_d) * ref[3] - math.sin(psi_d) * ref[4],
                        math.sin(psi_d) * ref[3] + math.cos(psi_d) * ref[4]])
        X1e, X2e, psi_e, r_e = e[0:2], e[2:4], e[4], e[5]
        x[idx["x"]], x[idx["y"]] = X1e
        X2 = X2e + (-k1 * X1e + X2d)
        for step in range(3):   # alpha_psi does not depend on psi, alpha_r not on r
            psi = x[idx["psi"]]
            c, s = math.cos(psi), math.sin(psi)
            x[idx["u"]], x[idx["v"]] = c * X2[0] + s * X2[1], -s * X2[0] + c * X2[1]
            if mode == "output":
                x[idx["Xhat21"]], x[idx["Xhat22"]], x[idx["r_hat"]] = X2[0], X2[1], x[idx["r"]]
            meas = x[[idx[n] for n in meas_names]]
            xi_now = x[[idx[n] for n in obs_names]]
            xi0 = np.array(centre(meas, xi_now, p_centre)).ravel()
            x[[idx[n] for n in obs_names]] = xi0
            x[[idx[n] for n in xi_args]] += args
            alphas = np.array(diag(x, p)[1]).ravel()
            if step == 0:
                x[idx["psi"]] = psi_e + alphas[2]
            elif step == 1:
                x[idx["r"]] = r_e + alphas[3]
        X[k] = x
    return X, np.tile(p, (len(errors), 1))


def sample_errors(rng, n, radius):
    """X1e uniform in a disc, X2e ~ N(0, 2 m/s), psi_e uniform in (-pi, pi), r_e ~ N(0, 1)."""
    rad = radius * np.sqrt(rng.uniform(size=n))
    ang = rng.uniform(0, 2 * np.pi, n)
    return np.column_stack([rad * np.cos(ang), rad * np.sin(ang), rng.normal(0, 2.0, (n, 2)),
                            rng.uniform(-np.pi, np.pi, n), rng.normal(0, 1.0, n)])


def evaluate(lib, scenario, n, seed, radius, scale=1.0, samples=None, tick=None):
    """Rows: (segment, tau~ case, points, fraction V4' < 0, worst V4', where it fails most).
    ``scale`` multiplies every sampled error (tracking and estimate errors alike).
    ``samples``, a list, receives (scale, segment, case, |X1e|, V4') of each row's points
    (the figure); ``tick()`` is called after each row (the progress)."""
    rng = np.random.default_rng(seed)
    cost = f"cost_{params.SUFFIX['state']}"     # V4 is the state-feedback loop's (61)
    f = lib.function(cost)
    k_dot = lib.names(cost, "outputs", "cost").index("V4_dot")
    b = scenario.bounds
    lo, hi = (np.array(v) for v in b.lo_hi())
    L = scenario.loads
    true = np.array([L.tau_Eu, L.tau_Ev, L.tau_Er])
    rows = []
    for segment in ("line", "circle"):
        for case in ("tau~ = 0", "tau~ != 0"):
            errs = scale * sample_errors(rng, n, radius)
            th = np.tile(true, (n, 1)) if case == "tau~ = 0" else \
                true + scale * (lo + (hi - lo) * rng.uniform(0.02, 0.98, (n, 3)) - true)
            X, P = error_states(lib, scenario, errs, th, segment)
            vd = np.array(f.map(n)(X.T, P.T))[k_dot]
            neg = vd < 0
            r = np.hypot(errs[:, 0], errs[:, 1])
            fails = ~neg
            rows.append({"segment": segment, "case": case, "n": n, "scale": scale,
                         "fraction_negative": float(neg.mean()),
                         "max_V4_dot": float(vd.max()),
                         "median_X1e_norm_where_fails": float(np.median(r[fails]))
                         if fails.any() else None,
                         "median_abs_psi_e_where_fails": float(np.median(np.abs(errs[fails, 4])))
                         if fails.any() else None})
            if samples is not None:
                samples.append((scale, segment, case, r, vd))
            if tick is not None:
                tick()
    return rows


def along_run(lib, scenario):
    r = core.simulate(scenario.replace(solver={"feedback": "state"}), lib)
    vd = r.series("cost", "V4_dot")
    pos = vd > 0
    return {"samples": len(vd), "fraction_negative": float((vd < 0).mean()),
            "last_time_positive": float(r.t[pos][-1]) if pos.any() else None,
            "max_V4_dot": float(vd.max())}
