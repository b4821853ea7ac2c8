"""The console summary of a run (odin sim, odin montecarlo --rerun): errors, settling,
estimates inside their bounds (8), the slowest closed-loop mode, the controls commanded and
at the plant."""
from __future__ import annotations

import numpy as np

from . import metrics, output, params


TIME_CONSTANT = "slowest closed-loop time constant on the line (odin gains check)"


def slow_mode_note(time_constant, t_final, undefined=None, fast_gains=False, failed=False):
    """What the slowest closed-loop mode means for a run of ``t_final`` seconds: one line, or two
    when the mode is too slow for the run to show convergence (the paper's gains: 938 s).
    ``undefined``: why there is no time constant (lyapunov.why_undefined), said in its line.
    ``fast_gains``: the run has the fast preset's gains (no advice to use them); ``failed``:
    the run failed or is not finite (the mode explains nothing of it: no note)."""
    if time_constant is None:
        return [f"{TIME_CONSTANT}: not defined: {undefined}"] if undefined else []
    if not time_constant > 0:
        return [f"slowest closed-loop mode on the line (odin gains check): unstable "
                f"(rate {-1 / time_constant:+.4g} 1/s)"]
    lines = [f"{TIME_CONSTANT}: {time_constant:.4g} s"]
    if time_constant > t_final / 5 and not failed:
        lines.append(f"note: with this time constant the position errors decay like "
                     f"exp(-t / {time_constant:.4g} s), too slowly to converge within "
                     f"{t_final:g} s; on the line this is what these gains do, not a failure "
                     "(odin gains check also tests the circle)"
                     + ("" if fast_gains else
                        ". `odin sim --preset fast` (K2 = 600 I) converges within 30 s"))
    return lines


def time_constant(lib, s):
    """The slowest time constant (s) of the loop linearized on the straight line, or None when
    it cannot be computed for this scenario: it needs the nominal continuous loop's
    equilibrium, which a true load on or beyond its bounds (8) takes away
    (lyapunov.why_undefined says so; ``summary`` prints it); a failure here must not fail the
    run."""
    from . import gains, lyapunov
    if lyapunov.why_undefined(s):
        return None
    try:
        return gains.line_mode(lib, s)["time_constant"]
    except Exception:   # noqa: BLE001 - an extra line of the summary, never a reason to fail
        return None


def summary(result, wall, time_constant=None):
    r, s = result, result.scenario
    lines = [f"feedback {s.solver.feedback}, saturation {s.solver.saturation}, "
             f"t = 0..{r.t[-1]:g} s, {len(r.t)} samples, wall time {wall:.3f} s"]
    e = r.diag["errors"]
    lines.append("final tracking errors: " + ", ".join(
        f"{n} = {v:+.3e}" for n, v in zip(r.diag_names["errors"], e[-1])))
    conv, t_settle = metrics.settling(r.t, np.abs(e).max(axis=1), metrics.TOL)
    lines.append(f"all tracking errors < {metrics.TOL_TEXT}"
                 + (f" from t = {t_settle:g} s" if conv else ": not within the run"))
    for i, n in enumerate(r.diag_names["tau_hat"]):
        comp = n.split("_")[-1]
        lo, hi = getattr(s.bounds, f"tau_{comp}_min"), getattr(s.bounds, f"tau_{comp}_max")
        col = r.diag["tau_hat"][:, i]
        lines.append(f"{n}: range [{col.min():.6g}, {col.max():.6g}] within bounds "
                     f"[{lo:.6g}, {hi:.6g}]: {bool(col.min() >= lo and col.max() <= hi)}; "
                     f"final error {r.diag['tau_tilde'][-1, i]:+.3e}")
    n1 = np.hypot(r.series("errors", "X1e1"), r.series("errors", "X1e2"))
    k = int(np.argmax(n1))
    half = np.nonzero(n1[k:] <= n1[k] / 2)[0]
    lines.append(f"||X1e||: {n1[0]:.4g} m at t = 0, peak {n1[k]:.4g} m at t = {r.t[k]:g} s, "
                 + (f"halved by t = {r.t[k + half[0]]:g} s" if len(half)
                    else f"not halved within the run ({n1[-1]:.4g} m at the end)"))
    obs = np.abs(np.column_stack([r.diag["state_tilde"], r.diag["tau_tilde"]])).max(axis=1)
    conv, t_obs = metrics.settling(r.t, obs, 1e-4)
    lines.append("observer errors (X2~, r~, tau~) < 1e-4"
                 + (f" from t = {t_obs:g} s" if conv else ": not within the run"))
    W = r.series("cost", "W")
    lines.append(f"cost integrand W (72): {W[0]:.4g} at t = 0, {W[-1]:.4g} at the end, "
                 f"minimum {W.min():.4g}")
    bad = [n for n, a in r.diag.items() if not np.all(np.isfinite(a))]
    if bad or not np.all(np.isfinite(r.x)):
        rows = ~np.all(np.isfinite(r.x), axis=1)
        for n in bad:
            rows |= ~np.all(np.isfinite(r.diag[n]), axis=1)
        lines.append(f"NON-FINITE values (NaN or inf) from t = {r.t[np.argmax(rows)]:g} s in "
                     f"{', '.join(bad) or 'the state'}: this run is not converged")
    if time_constant is None:
        from . import lyapunov
        undefined = lyapunov.why_undefined(s)
    else:
        undefined = None
    finite = np.all(np.isfinite(r.x)) and not bad
    lines += slow_mode_note(time_constant, float(r.t[-1]), undefined,
                            fast_gains=s.gains == params.FAST_GAINS,
                            failed=not (r.complete and finite))
    lines += controls_summary(r)
    return "\n".join(lines)


def controls_summary(r):
    """The controls' lines of the summary: the peaks of the control law, and for a
    sampled-data run what the controller commanded and what the plant received (after the
    actuators' magnitude limit, rate limit and lag), the time at each limit and the departures."""
    tau = r.diag["tau"]
    cols = dict(output.plant_input_columns(r))
    if not cols:
        return [f"peak |tau_u| = {np.abs(tau[:, 0]).max():.6g} N, "
                f"peak |tau_r| = {np.abs(tau[:, 1]).max():.6g} N m"]
    lines = []
    act = r.scenario.actuators
    if act.lag > 0:
        lines.append(f"thruster lag {act.lag:g} s: the plant receives the lagged actuator "
                     "output")
    def peak(v, unit):   # the last row is NaN (no period follows it): none finished, none
        v = np.abs(v[~np.isnan(v)])
        return f"{v.max():.6g} {unit}" if v.size else "none (no controller period finished)"
    for a, unit in (("u", "N"), ("r", "N m")):
        cmd, plant = cols[f"tau_{a}_cmd"], cols[f"tau_{a}_plant"]
        line = f"peak |tau_{a}| commanded {peak(cmd, unit)}, at the plant {peak(plant, unit)}"
        limits = [f"{what} {v:g} {u}" for what, v, u in (
            ("limit", getattr(act, f"tau_{a}_max"), unit),
            ("rate", getattr(act, f"rate_{a}_max"), unit + "/s")) if np.isfinite(v)]
        frac = r.stats.get(f"time_at_limit_{a}")
        if limits and frac is not None:
            periods = max(r.stats.get("samples", 1) - 1, 1)
            line += (f" ({', '.join(limits)}; at the limit {frac * 100:.3g} % of the time, "
                     f"{frac * periods * r.scenario.controller.sample_time:.4g} s)")
        lines.append(line)
    dep = params.departure_values(r.scenario)
    if dep:
        lines.append("departures: " + ", ".join(f"{k} = {v:g}" if isinstance(v, float)
                                                else f"{k} = {v}" for k, v in dep.items()))
    return lines
