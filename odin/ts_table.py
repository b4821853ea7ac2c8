"""The sampled-data controller against the continuous one, as a table (docs/deployment.md).

``python -m odin.commands.ts_table`` prints, for both presets and both feedback modes, the continuous
run and each sample time of TABLE_TS with sub-steps of at most 1 ms (odin.sampled.H_MAX): the
largest tracking error at the end, the RMS of ||X1e|| and the largest estimate error over the
last 30 s; then the largest Ts keeping every tracking error below 1e-2 at the end, found by
bisection between the grid values.
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from . import core, errors, params, sampled

TABLE_TS = (0.001, 0.01, 0.02, 0.05, 0.1, 0.2)


def final_metrics(r):
    """(largest |tracking error| at the end, RMS of ||X1e|| (m) over the last 30 s, largest
    |tau_tilde| (N or N m) over the last 30 s), or the failure time for a failed run."""
    e = r.diag["errors"]
    late = r.t >= r.t[-1] - 30.0 - 1e-9
    X1e = np.hypot(e[late, 0], e[late, 1])
    return (float(np.abs(e[-1]).max()), float(np.sqrt(np.mean(X1e ** 2))),
            float(np.abs(r.diag["tau_tilde"][late]).max()))


def run_metrics(s):
    try:
        r = sampled.run(s)
    except core.SimulationError as e:
        return None, e.result.t[-1]
    m = final_metrics(r)
    return (m if all(np.isfinite(m)) else None), r.t[-1]


def table(presets=("fast", "paper"), feedbacks=("output", "state"), sample_times=TABLE_TS,
          threshold=1e-2, bisections=4, out=print):
    """Markdown rows: continuous and each Ts, both feedback modes, and the largest Ts (found
    by bisection between the grid values) with every tracking error below ``threshold`` at
    the end of the run."""
    out("| preset, feedback | Ts (ms) | substeps | largest tracking error at 60 s | "
        "RMS ‖X1e‖ over 30–60 s (m) | largest \\|τ̃\\| over 30–60 s (N, N m) |")
    out("|---|---|---|---|---|---|")
    best = {}
    for preset in presets:
        for fb in feedbacks:
            base = params.PRESETS[preset](feedback=fb)
            rows = [(None, base)] + [
                (Ts, base.replace(controller={"sample_time": Ts, "substeps": sampled.substeps_for(Ts)}))
                for Ts in sample_times]
            ok = []
            for Ts, s in rows:
                m, t_end = run_metrics(s)
                label = "continuous" if Ts is None else f"{Ts * 1e3:g}"
                n = "—" if Ts is None else str(s.controller.substeps)
                if m is None:
                    out(f"| {preset}, {fb} | {label} | {n} | fails at t = {t_end:.3g} s | | |")
                else:
                    out(f"| {preset}, {fb} | {label} | {n} | {m[0]:.3g} | {m[1]:.3g} | "
                        f"{m[2]:.3g} |")
                if Ts is not None:
                    ok.append((Ts, m is not None and m[0] < threshold))
            best[(preset, fb)] = _largest_ok(base, ok, threshold, bisections)
    out("")
    for (preset, fb), Ts in best.items():
        out(f"- {preset}, {fb}: largest Ts with every tracking error < {threshold:g} at 60 s: "
            + ("none of the grid" if Ts is None else f"{Ts * 1e3:.3g} ms"))
    return best


def _largest_ok(base, ok, threshold, bisections):
    """Bisect between the largest passing grid value and the next failing one."""
    passing = [Ts for Ts, good in ok if good]
    if not passing:
        return None
    lo = max(passing)
    above = [Ts for Ts, good in ok if Ts > lo]
    if not above:
        return lo
    hi = min(above)
    for _ in range(bisections):
        mid = 0.5 * (lo + hi)
        m, _ = run_metrics(base.replace(controller={"sample_time": mid,
                                                    "substeps": sampled.substeps_for(mid)}))
        if m is not None and m[0] < threshold:
            lo = mid
        else:
            hi = mid
    return lo


if __name__ == "__main__":
    errors.not_a_command("odin.ts_table", "python -m odin.commands.ts_table")
