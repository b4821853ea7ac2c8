"""Robustness maps (python -m odin.commands.robustness): tracking outside the theory.

Each map sweeps one departure (odin.departures) from the clean sampled-data loop of the fast
preset and of the tuned gains (scenarios/tuned.toml), output feedback, 60 s, Ts = 0.01 s with
1-ms controller sub-steps unless the map varies Ts, and records per run the RMS position
error sqrt(mean(X1e1^2 + X1e2^2)) and RMS heading error over 30-60 s (odin.metrics.robustness).
Tracking counts as LOST when the run fails or the RMS position error exceeds LOST_POSITION m or
the RMS heading error LOST_HEADING rad; the boundary is located between grid values by
bisection. Noise and sea maps take the median over SEEDS seeds.

    python -m odin.commands.robustness [--out DIR] [--quick]     maps, figures, robustness.md table
    python -m odin.commands.robustness --cost                    wall time of each departure / clean
"""
from __future__ import annotations

import json
import math
import pathlib
import statistics
import sys
import time

import numpy as np

from . import core, errors, loader, metrics, params, sampled, scenario as scenario_mod

TS = 0.01
SUBSTEPS_MAX = 256   # the generated step's limit (derive/sampled.py)
LOST_POSITION = 1.0   # m, RMS over the second half
LOST_HEADING = 0.5    # rad, RMS over the second half
SEEDS = (0, 1, 2)

SIGMAS = (0.0, 0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0)             # m; sigma_psi = sigma / 10 rad/m
SAMPLE_TIMES = (0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0)  # s
TAU_R_MAX = (math.inf, 100.0, 50.0, 30.0, 20.0, 15.0, 10.0, 9.0, 8.5, 7.0)  # N m
TAU_U_MAX = (math.inf, 2500.0, 2000.0, 1500.0, 1000.0, 500.0)  # N
FACTORS = (0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3)
HS = (0.0, 0.5, 1.0, 2.0, 3.0, 4.0, 6.0)                   # m, Tp = 8 s, JONSWAP


def substeps(Ts):
    """1-ms controller sub-steps, at most SUBSTEPS_MAX."""
    return min(SUBSTEPS_MAX, sampled.substeps_for(Ts))


def bases():
    """The two gain sets the maps are drawn for, sampled at TS."""
    tuned = scenario_mod.load(loader.package_data("scenarios") / "tuned.toml")
    out = {}
    for name, s in (("fast", params.fast()), ("tuned", tuned)):
        out[name] = s.replace(solver={"feedback": "output"},
                              controller={"sample_time": TS,
                                          "substeps": substeps(TS)})
    return out


def evaluate(s):
    """(rms_position m, rms_heading rad, lost, metrics or None) of one run."""
    # the full model through the serialized functions: the compiled plant_full has no
    # Jacobian, which CVODES needs (odin.departures does the same)
    lib = loader.library(s.solver.saturation, "serialized") if s.solver.plant == "full" else None
    try:
        r = sampled.run(s, lib, validate=True)
    except core.SimulationError:
        return math.inf, math.inf, True, None
    m = metrics.robustness(r)
    finite = all(math.isfinite(v) for v in m.values())
    pos, hdg = (m["rms_position"], m["rms_heading"]) if finite else (math.inf, math.inf)
    return pos, hdg, (not finite or pos > LOST_POSITION or hdg > LOST_HEADING), m


#: The robustness strip of the design page (odin app): one departure of the maps each, at a
#: value of the maps' grids, on the settings the page shows (label, the scenario's change).
STRIP = (
    ("as set", {}),
    ("noise 0.1 m", {"sensors": {"sigma_x": 0.1, "sigma_y": 0.1, "sigma_psi": 0.01,
                                 "seed": 0}}),
    ("Ts 0.05 s", {"controller": {"sample_time": 0.05, "substeps": substeps(0.05)}}),
    ("tau_r limit 15 N m", {"actuators": {"tau_r_max": 15.0}}),
    ("tau_u limit 2000 N", {"actuators": {"tau_u_max": 2000.0}}),
    ("mass, inertia +20 %", {"model_error": {"m_RB": 1.2, "m_A": 1.2, "J": 1.2}}),
    ("damping -20 %", {"model_error": {"d_l": 0.8, "d_r": 0.8}}),
)


class StripError(errors.InputError):
    """The strip cannot run for these settings (the full plant: a few seconds per run)."""


def strip(s, cancelled=lambda: False):
    """The robustness strip of the settings ``s``: [(label, RMS position m, RMS heading rad,
    lost)] for each row of STRIP, on the sampled-data loop at the sample time of ``s`` (at TS
    with 1-ms sub-steps when ``s`` is continuous), the measures and the LOST rule of the
    maps (evaluate). None when ``cancelled()`` turned true between two runs. The full plant
    (the sea) is refused: through the serialized functions one run takes seconds."""
    if s.solver.plant == "full":
        raise StripError("the robustness strip runs on the reduced plant (the full model, "
                         "which the sea needs, takes seconds per run)")
    if s.controller.sample_time is None:
        s = s.replace(controller={"sample_time": TS, "substeps": substeps(TS)})
    rows = []
    for label, change in STRIP:
        if cancelled():
            return None
        pos, hdg, lost, _ = evaluate(s.replace(**change) if change else s)
        rows.append((label, pos, hdg, lost))
    return rows


def _median_over_seeds(make, seeds):
    vals = [evaluate(make(sd)) for sd in seeds]
    pos = statistics.median(v[0] for v in vals)
    hdg = statistics.median(v[1] for v in vals)
    lost = sum(v[2] for v in vals) * 2 > len(vals)
    extra = [v[3] for v in vals if v[3] is not None]
    return pos, hdg, lost, (extra[0] if extra else None)


def maps(quick=False, into=None):
    """Every map for every base: {map: {base: [(value, pos, hdg, lost, metrics), ...]}}.
    ``into``: a dict that receives the rows as they finish (what an interrupt leaves)."""
    seeds = SEEDS[:1] if quick else SEEDS
    specs = {
        "noise": (SIGMAS, lambda b, v: lambda sd: b.replace(sensors={
            "sigma_x": v, "sigma_y": v, "sigma_psi": v / 10, "seed": sd}), True),
        "sample_time": (SAMPLE_TIMES, lambda b, v: lambda sd: b.replace(controller={
            "sample_time": v, "substeps": substeps(v)}), False),
        "tau_r_max": (TAU_R_MAX, lambda b, v: lambda sd: b.replace(actuators={
            "tau_r_max": v}), False),
        "tau_u_max": (TAU_U_MAX, lambda b, v: lambda sd: b.replace(actuators={
            "tau_u_max": v}), False),
        "mass_factor": (FACTORS, lambda b, v: lambda sd: b.replace(model_error={
            "m_RB": v, "m_A": v, "J": v}), False),
        "damping_factor": (FACTORS, lambda b, v: lambda sd: b.replace(model_error={
            "d_l": v, "d_r": v}), False),
        "Hs": (HS, lambda b, v: lambda sd: b.replace(solver={"plant": "full"}, sea={
            "Hs": v, "Tp": 8.0, "seed": sd}), True),
    }
    out = {} if into is None else into
    for name, (grid, make, seeded) in specs.items():
        out[name] = {}
        for bname, b in bases().items():
            rows = out[name][bname] = []
            for v in grid:
                pos, hdg, lost, m = _median_over_seeds(make(b, v), seeds if seeded else (0,))
                rows.append((v, pos, hdg, lost, m))
                print(f"{name:15s} {bname:6s} {v:>8g}: RMS position {pos:.4g} m, heading "
                      f"{hdg:.4g} rad{'  LOST' if lost else ''}", flush=True)
    return out, specs, seeds


def boundary(rows, make, seeds, bisections=4):
    """The departure value where tracking is lost, between the last grid value kept and the
    first lost (bisection; geometric for the limits, which shrink). None: never lost."""
    grid = [r[0] for r in rows]
    lost = [r[3] for r in rows]
    if not any(lost):
        return None
    i = lost.index(True)
    if i == 0:
        return grid[0]
    lo, hi = grid[i - 1], grid[i]
    for _ in range(bisections):
        mid = math.sqrt(lo * hi) if (math.isfinite(lo) and lo > 0 and hi > 0) else \
            (2 * hi if not math.isfinite(lo) else 0.5 * (lo + hi))
        if _median_over_seeds(make(mid), seeds)[2]:
            hi = mid
        else:
            lo = mid
    return hi


FACTOR_MAPS = ("mass_factor", "damping_factor")
XLABEL = {"noise": r"position noise $\sigma_x = \sigma_y$ (m), $\sigma_\psi = \sigma/10$",
          "sample_time": "controller sample time $T_s$ (s)",
          "tau_r_max": r"yaw moment limit $\tau_{r,max}$ (N m)",
          "tau_u_max": r"surge force limit $\tau_{u,max}$ (N)",
          "mass_factor": r"plant mass and inertia factor ($m_{RB}, m_A, J$)",
          "damping_factor": r"plant damping factor ($d_l, d_r$)",
          "Hs": r"significant wave height $H_s$ (m), JONSWAP, $T_p$ = 8 s"}
FIGURES = {"noise": ("noise",), "ts": ("sample_time",), "limits": ("tau_r_max", "tau_u_max"),
           "model": ("mass_factor", "damping_factor"), "sea": ("Hs",)}


def figures(result, bounds, folder):
    from . import plots  # noqa: F401 - selects the Agg backend
    import matplotlib.pyplot as plt
    folder = pathlib.Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for fig_name, names in FIGURES.items():
        fig, axes = plt.subplots(1, len(names), figsize=(6.2 * len(names), 4.2),
                                 layout="constrained", squeeze=False)
        for a, name in zip(axes[0], names):
            for bname, colour in (("fast", "tab:blue"), ("tuned", "tab:orange")):
                rows = result[name][bname]
                x = np.array([r[0] for r in rows], dtype=float)
                big = 3 * max(r[0] for r in rows if math.isfinite(r[0]))
                x = np.where(np.isfinite(x), x, big)   # "no limit" drawn at the right
                pos = np.array([min(r[1], 1e3) for r in rows])
                lost = np.array([r[3] for r in rows])
                a.plot(x, pos, "o-", color=colour, label=f"{bname}: RMS position error")
                a.plot(x, [min(r[2], 1e3) for r in rows], "s--", color=colour, alpha=0.6,
                       ms=4, label=f"{bname}: RMS heading error (rad)")
                a.plot(x[lost], pos[lost], "x", color="tab:red", ms=11, mew=2)
                if not all(math.isfinite(r[0]) for r in rows) and colour == "tab:blue":
                    a.annotate("no limit", (big, pos[0]), textcoords="offset points",
                               xytext=(0, 8), ha="center", fontsize=8)
                bd = bounds.get((name, bname))
                for v in (bd if isinstance(bd, tuple) else (bd,)):
                    if v is not None and math.isfinite(v):
                        a.axvline(v, color=colour, lw=0.8, ls=":")
            a.axhline(LOST_POSITION, color="tab:red", lw=0.8)
            if name in ("noise", "sample_time"):
                a.set_xscale("symlog", linthresh=0.01) if name == "noise" else a.set_xscale("log")
            if name in ("tau_r_max", "tau_u_max"):
                a.set_xscale("log")
                a.invert_xaxis()
                ticks = [r[0] for r in result[name]["fast"] if math.isfinite(r[0])]
                a.set_xticks(ticks, [f"{v:g}" for v in ticks], fontsize=8)
                a.minorticks_off()
            a.set_yscale("log")
            a.set_xlabel(XLABEL[name])
            a.set_ylabel("over 30–60 s: m (position), rad (heading)")
            a.grid(True, alpha=0.35)
            a.legend(fontsize=7)
        fig.suptitle(f"ODIN outside the theory, output feedback, Ts = {TS:g} s unless varied; "
                     f"red line: lost (RMS position > {LOST_POSITION:g} m), ×: lost runs, "
                     "dotted: boundary", fontsize=9)
        p = folder / f"robustness_{fig_name}.png"
        fig.savefig(p, dpi=90)
        plt.close(fig)
        paths.append(p)
    return paths


def table(result, bounds):
    lines = []
    for name, per in result.items():
        lines.append(f"\n{XLABEL[name]}\n")
        lines.append("| value | fast: RMS position (m) | heading (rad) | tuned: RMS position (m) "
                     "| heading (rad) |")
        lines.append("|---|---|---|---|---|")
        for rf, rt in zip(per["fast"], per["tuned"]):
            def cell(r):
                return ("lost" if r[3] and not math.isfinite(r[1]) else
                        f"{r[1]:.3g}{' (lost)' if r[3] else ''} | {r[2]:.3g}") \
                    if math.isfinite(r[1]) else "failed | —"
            lines.append(f"| {rf[0]:g} | {cell(rf)} | {cell(rt)} |")
        for b in ("fast", "tuned"):
            bd = bounds.get((name, b))
            if name in FACTOR_MAPS:
                lo, hi = bd
                lines.append(f"\n- {b}: tracking lost " + (
                    "nowhere on the grid" if lo is None and hi is None else " and ".join(
                        x for x in ((f"below a factor {lo:.3g}" if lo is not None else ""),
                                    (f"above a factor {hi:.3g}" if hi is not None else ""))
                        if x)))
            else:
                lines.append(f"\n- {b}: " + ("tracking kept over the whole grid" if bd is None
                                             else f"tracking lost at {bd:.3g}"))
    return "\n".join(lines)


def cost(repeats=5):
    """Wall time of one 60-s sampled run with each departure / the clean sampled run (median
    of ``repeats`` on each side, integrators built once before timing)."""
    b = bases()["fast"]
    cases = {
        "clean (reduced)": b,
        "sensors": b.replace(sensors={"sigma_x": 0.1, "sigma_y": 0.1, "sigma_psi": 0.01,
                                      "drift_sigma_x": 0.05}),
        "actuators (sat + rate)": b.replace(actuators={"tau_u_max": 2000.0,
                                                       "tau_r_max": 50.0,
                                                       "rate_u_max": 1e4,
                                                       "rate_r_max": 500.0}),
        "actuators + lag": b.replace(actuators={"tau_r_max": 50.0, "lag": 0.2}),
        "model_error": b.replace(model_error={"m_RB": 1.2, "d_l": 0.8}),
        "clean (full)": b.replace(solver={"plant": "full"}),
        "sea (full)": b.replace(solver={"plant": "full"},
                                sea={"Hs": 2.0, "current_sigma": 0.05, "gust_sigma_x": 20.0}),
    }
    times = {}
    for name, s in cases.items():
        lib = loader.library(s.solver.saturation, "serialized" if s.solver.plant == "full"
                             else "auto")
        sampled.run(s, lib)   # build and warm
        ts = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            sampled.run(s, lib)
            ts.append(time.perf_counter() - t0)
        times[name] = statistics.median(ts)
    lines = ["| run | median wall time (s) | ratio to its clean run |", "|---|---|---|"]
    for name, t in times.items():
        ref = times["clean (full)" if "full" in name else "clean (reduced)"]
        lines.append(f"| {name} | {t:.3f} | {t / ref:.2f} |")
    return "\n".join(lines), times


if __name__ == "__main__":
    errors.not_a_command("odin.robustness", "python -m odin.commands.robustness")
