"""odin lyapunov: where does V4' < 0 hold? (Theorem 4.1 rests on it.)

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

# Why a true load on or beyond its bounds (8) leaves the local analysis undefined. Every
# estimate is theta_hat = delta + Delta sigma(arg) with |sigma| < 1 (derive/observers.py), so it
# lies strictly inside (lo, hi). The observers of Lemma 3.1 (state feedback, (24)) have
# arg = xi + k x2 and hence arg' = xi' + k x2' = k (theta - theta_hat); those of Lemma 3.2
# (output feedback, (69)) have arg' = k1 (x2 - x2_hat) and x2~' = -a x2~ + (theta - theta_hat).
# Either way a constant state (or a state periodic on the circle) needs theta_hat = theta, the
# true load: impossible for a load on or beyond a bound, where theta - theta_hat keeps one sign
# at every state and arg drifts without end. So the closed loop has no equilibrium (no periodic
# orbit on the circle) to linearize about, and the state that error_states would build needs
# sigma^-1 of a value of magnitude >= 1 (arctanh: inf or NaN).
NO_EQUILIBRIUM = ("each estimate stays strictly inside its bounds (8), so the loop has no "
                  "equilibrium on the reference to linearize about")


# The work and memory of a run, estimated before it starts (check_work). A run samples -n
# points in each of 4 rows (2 segments x 2 cases) per --scales factor. Measured on 2 shared
# cores (load about 2), from -n 2e5 to 5e5 at the default three scales: 20-26 us a point
# (placing the states, V4'), hence SECONDS_PER_POINT; memory above the ~90 MB of the loaded
# library: 140 B per point of -n for the row being computed (its errors, estimates, V4',
# |X1e| and their medians), hence BYTES_PER_N, and with the figure 1.13 kB per point of -n,
# 94 B for every point of every row (kept, then drawn), hence BYTES_PER_FIGURE_POINT.
# MAX_POINTS = 1.2e7 (-n 10^6 at the three default scales): about 5 minutes and 1.3 GB.
MAX_POINTS = 12_000_000
SECONDS_PER_POINT = 25e-6
BYTES_PER_N = 150
BYTES_PER_FIGURE_POINT = 95


def check_work(n, scales, figure=True):
    """Refuse (ParameterError, exit 2) a run of more than MAX_POINTS sampled points, with its
    estimated time and memory; call before any work."""
    points = 4 * n * len(scales)
    if points <= MAX_POINTS:
        return
    many = params.format_count(points, grouped=True)    # any integer: -n of 400 digits too
    points = params.as_float(points)
    memory = BYTES_PER_N * params.as_float(n) + (BYTES_PER_FIGURE_POINT * points if figure
                                                 else 0)
    raise params.ParameterError(
        f"-n x 4 rows x {len(scales)} --scales = {params.format_count(n, grouped=True)} x 4 x "
        f"{len(scales)} = {many} sampled points, more than the cap of {MAX_POINTS:,}: they would take about "
        f"{params.format_duration(points * SECONDS_PER_POINT)} at "
        f"{SECONDS_PER_POINT * 1e6:g} us a point and about {params.format_bytes(memory)} of "
        f"memory{' (with the figure; --no-plot keeps less)' if figure else ''}; lower -n "
        f"(at most {MAX_POINTS // (4 * len(scales)):,} with {len(scales)} scale"
        f"{'s' if len(scales) > 1 else ''}) or give fewer --scales")


def loads_outside_bounds(scenario):
    """The true loads (Scenario.true_loads) not strictly inside the bounds (8), one text each
    naming the load, its value and its bounds; [] when every load is inside."""
    full = scenario.solver.plant == "full"
    out = []
    for comp, val, lo, hi in params.loads_not_inside(scenario):
        name = (f"tau_{comp} of [environment] (the load (7) the full model amounts to)"
                if full else f"loads.tau_{comp}")
        where = ("lies outside" if not lo <= val <= hi else
                 f"lies on the {'lower' if val == lo else 'upper'} end of")
        out.append(f"{name} = {val:.6g} {where} its bounds [{lo:.6g}, {hi:.6g}] "
                   f"(bounds.tau_{comp}_min, bounds.tau_{comp}_max)")
    return out


def why_undefined(scenario):
    """Why the loop linearized on the reference is not defined for this scenario (a true
    load on or beyond its bounds), as one clause; None when it is defined."""
    bad = loads_outside_bounds(scenario)
    return f"{'; '.join(bad)}: {NO_EQUILIBRIUM}" if bad else None


class LoadOutsideBoundsError(params.ParameterError):
    """The local analysis asked for a true load on or beyond its bounds (8)."""


def require_loads_inside(scenario, what):
    """Raise LoadOutsideBoundsError (exit 2) when a true load is not strictly inside its
    bounds: ``what`` (e.g. 'the local convergence') is not defined then."""
    reason = why_undefined(scenario)
    if reason:
        raise LoadOutsideBoundsError(f"{what} is not defined: {reason}")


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


def _interrupt_point():
    """Raise KeyboardInterrupt if SIGINT or SIGTERM arrived (odin.errors) but its
    KeyboardInterrupt was lost: CasADi's argument conversion (SWIG, DM_from_array) clears a
    KeyboardInterrupt raised inside it and carries on, so a long loop of CasADi calls would
    run to its end after Ctrl-C or SIGTERM. Called between chunks (CHUNK points, well under a
    second each)."""
    errors.interrupt_point()


# points per CasADi call (map): a chunk takes about 0.2 s (20 us a point, measured), so an
# interrupt is acted on within a fraction of a second, and its arrays (a few MB) stay small
CHUNK = 10_000


def estimates_outside(scenario, tau_hat):
    """Indices (point, component) of estimates not strictly inside the bounds (8): the
    saturated estimators reach only the open interval, so no observer state places them
    there (arctanh of +-1 or beyond)."""
    lo, hi = (np.array(v) for v in scenario.bounds.lo_hi())
    return np.argwhere(~((lo < tau_hat) & (tau_hat < hi)))


def error_states(lib, scenario, errors, tau_hat, segment, mode="state"):
    """Closed-loop states (ode_<mode> order) with the given tracking errors (N x 6: X1e, X2e,
    psi_e, r_e) and estimates tau_hat (N x 3) about the reference of ``segment``; for output
    feedback the state estimates are exact (X2~ = 0, r~ = 0). Every estimate must lie strictly
    inside its bounds (8) (the estimators cannot reach the others): else ParameterError naming
    it. Returns (states N x n, parameter vectors N x m)."""
    errs = np.atleast_2d(np.asarray(errors, dtype=float))
    tau_hat = np.atleast_2d(np.asarray(tau_hat, dtype=float))
    X, p = states_and_parameters(lib, scenario, errs, tau_hat, segment, mode)
    return X, np.tile(p, (len(errs), 1))


def states_and_parameters(lib, scenario, errs, tau_hat, segment, mode="state"):
    """error_states, returning the parameter vector once (the same at every point): (states
    N x n, parameter vector m), in chunks of CHUNK points; between chunks an interrupt that
    CasADi swallowed is raised again (_interrupt_point)."""
    bad = estimates_outside(scenario, tau_hat)
    if len(bad):
        k, j = bad[0]
        comp = ("Eu", "Ev", "Er")[j]
        lo, hi = scenario.bounds.lo_hi()
        raise params.ParameterError(
            f"estimate tau_hat_{comp} = {tau_hat[k, j]:.6g} (point {k}) is not strictly inside "
            f"its bounds ({lo[j]:.6g}, {hi[j]:.6g}): the saturated estimator reaches only "
            f"the open interval, so no observer state gives it")
    names = lib.names(f"ode_{params.SUFFIX[mode]}", "inputs", "x")
    obs_names = lib.names(f"controller_{params.SUFFIX[mode]}", "inputs", "xi")
    meas_names = lib.names(f"observer_centre_{params.SUFFIX[mode]}", "inputs", "meas")
    ref, tau_rd = reference_state(scenario, segment)
    k1 = np.array([scenario.gains.k11, scenario.gains.k12])
    lo, hi = (np.array(v) for v in scenario.bounds.lo_hi())
    inv = SIGMA_INVERSE[scenario.solver.saturation]
    fname = f"ode_{params.SUFFIX[mode]}"
    p = np.asarray(core.parameter_vector(lib, fname, scenario, scenario.reference.tau_ud0,
                                         tau_rd), dtype=float)
    diag = lib.function(f"diagnostics_{params.SUFFIX[mode]}")
    centre = lib.function(f"observer_centre_{params.SUFFIX[mode]}")
    values = scenario.named_values()
    p_centre = np.array([values[n] for n in
                         lib.names(f"observer_centre_{params.SUFFIX[mode]}", "inputs", "p")],
                        dtype=float)
    idx = {n: i for i, n in enumerate(names)}
    i_ref = [idx[n] for n in ("x_d", "y_d", "psi_d", "u_d", "v_d", "r_d")]
    i_meas = [idx[n] for n in meas_names]
    i_obs = [idx[n] for n in obs_names]
    i_args = [idx[n] for n in obs_names if n.startswith("xi_")]   # the estimators' xi
    psi_d = ref[2]
    X2d = np.array([math.cos(psi_d) * ref[3] - math.sin(psi_d) * ref[4],
                    math.sin(psi_d) * ref[3] + math.cos(psi_d) * ref[4]])
    N = len(errs)
    X = np.zeros((N, len(names)))
    for a in range(0, N, CHUNK):
        b_ = min(a + CHUNK, N)
        e, n = errs[a:b_], b_ - a
        args = inv((tau_hat[a:b_] - (hi + lo) / 2) / ((hi - lo) / 2))
        x = np.zeros((n, len(names)))
        x[:, i_ref] = ref
        x[:, idx["tau_ud"]] = scenario.reference.tau_ud0
        X1e, X2e, psi_e, r_e = e[:, 0:2], e[:, 2:4], e[:, 4], e[:, 5]
        x[:, idx["x"]], x[:, idx["y"]] = X1e[:, 0], X1e[:, 1]
        X2 = X2e + (-k1 * X1e + X2d)
        C, D = centre.map(n), diag.map(n)
        for step in range(3):   # alpha_psi does not depend on psi, alpha_r not on r
            psi = x[:, idx["psi"]]
            c, s = np.cos(psi), np.sin(psi)
            x[:, idx["u"]] = c * X2[:, 0] + s * X2[:, 1]
            x[:, idx["v"]] = -s * X2[:, 0] + c * X2[:, 1]
            if mode == "output":
                x[:, idx["Xhat21"]], x[:, idx["Xhat22"]] = X2[:, 0], X2[:, 1]
                x[:, idx["r_hat"]] = x[:, idx["r"]]
            xi0 = np.array(C(x[:, i_meas].T, x[:, i_obs].T, p_centre)).T
            x[:, i_obs] = xi0
            x[:, i_args] += args
            if step == 2:
                break            # psi and r are placed: the last alphas are not needed
            alphas = np.array(D(x.T, p)[1]).T
            if step == 0:
                x[:, idx["psi"]] = psi_e + alphas[:, 2]
            else:
                x[:, idx["r"]] = r_e + alphas[:, 3]
        X[a:b_] = x
        _interrupt_point()
    return X, p


def sample_errors(rng, n, radius):
    """X1e uniform in a disc, X2e ~ N(0, 2 m/s), psi_e uniform in (-pi, pi), r_e ~ N(0, 1)."""
    rad = radius * np.sqrt(rng.uniform(size=n))
    ang = rng.uniform(0, 2 * np.pi, n)
    return np.column_stack([rad * np.cos(ang), rad * np.sin(ang), rng.normal(0, 2.0, (n, 2)),
                            rng.uniform(-np.pi, np.pi, n), rng.normal(0, 1.0, n)])


# the rows tau~ != 0 draw each estimate uniformly over this part of its bounds (at scale 1)
DRAWN = (0.02, 0.98)


def scale_limit(scenario):
    """(limit, component): the rows tau~ != 0 place the estimates at true + scale (u - true),
    u uniform over DRAWN of the bounds; they stay strictly inside the bounds for every scale
    below ``limit`` (inf when no scale leaves them). Needs the true loads inside."""
    L = scenario.true_loads()   # those of the parameter vector (full plant: [environment])
    best = (math.inf, None)
    for j, comp in enumerate(("Eu", "Ev", "Er")):
        true = getattr(L, f"tau_{comp}")
        lo, hi = getattr(scenario.bounds, f"tau_{comp}_min"), getattr(scenario.bounds,
                                                                      f"tau_{comp}_max")
        for f in DRAWN:
            e = lo + (hi - lo) * f
            if e > true:
                lim = (hi - true) / (e - true)
            elif e < true:
                lim = (true - lo) / (true - e)
            else:
                continue
            best = min(best, (lim, comp), key=lambda x: x[0])
    return best


def evaluate(lib, scenario, n, seed, radius, scale=1.0, samples=None, tick=None, into=None):
    """Rows: (segment, tau~ case, points, fraction V4' < 0, worst V4', where it fails most).
    ``scale`` multiplies every sampled error (tracking and estimate errors alike).
    ``samples``, a list, receives (scale, segment, case, |X1e|, V4') of each row's points
    (the figure); ``tick()`` is called after each row (the progress); ``into``, a list,
    receives each row as it is finished, so a caller keeps them when interrupted."""
    rng = np.random.default_rng(seed)
    cost = f"cost_{params.SUFFIX['state']}"     # V4 is the state-feedback loop's (61)
    f = lib.function(cost)
    k_dot = lib.names(cost, "outputs", "cost").index("V4_dot")
    b = scenario.bounds
    lo, hi = (np.array(v) for v in b.lo_hi())
    L = scenario.true_loads()   # those of the parameter vector (full plant: [environment])
    true = np.array([L.tau_Eu, L.tau_Ev, L.tau_Er])
    rows = []
    for segment in ("line", "circle"):
        for case in ("tau~ = 0", "tau~ != 0"):
            errs = scale * sample_errors(rng, n, radius)
            th = np.tile(true, (n, 1)) if case == "tau~ = 0" else \
                true + scale * (lo + (hi - lo) * rng.uniform(*DRAWN, (n, 3)) - true)
            vd = np.empty(n)
            for a in range(0, n, CHUNK):     # chunks: bounded memory, interrupts acted on
                X, p = states_and_parameters(lib, scenario, errs[a:a + CHUNK],
                                             th[a:a + CHUNK], segment)
                vd[a:a + len(X)] = np.array(f.map(len(X))(X.T, p))[k_dot]
                _interrupt_point()
            del th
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
            if into is not None:
                into.append(rows[-1])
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


if __name__ == "__main__":
    errors.not_a_command("odin.lyapunov", "odin lyapunov")
