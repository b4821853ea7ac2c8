"""odin sim (python -m odin.sim): simulate the ODIN closed loop; by default the paper's
Section 6 experiment (output feedback, the paper's gains, 60 s).

Writes timeseries.npz, timeseries.csv, metadata.json and fig2.png into the output folder and
prints a summary. See README.md for every saved array and column.
"""
from __future__ import annotations

import sys

if __name__ == "__main__":
    # python -m odin.sim: the figure's process is forked now, after NumPy (which it needs too)
    # and before CasADi, and imports matplotlib while this one imports CasADi and the runtime,
    # simulates and writes (odin.render; not with --no-plot)
    import numpy  # noqa: F401
    from . import render as _render
    _render.start_early(sys.argv[1:])

import contextlib  # noqa: E402
import pathlib  # noqa: E402
import textwrap  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from . import cli, core, errors, loader, metrics, mission, output, params, render, sampled  # noqa: E402


# every file `odin sim` may leave in --out: a new set removes those it does not write
SIM_FILES = output.SIM_FILES + ("path.gif", "path.mp4") + mission.FILES


def configure(p):
    """The options of `odin sim` (and `python -m odin.sim`)."""
    p.epilog = textwrap.fill("Command-line options override the preset or the scenario file. Writes "
                "timeseries.npz, timeseries.csv and its units timeseries.units.csv (with --format "
                "netcdf timeseries.nc instead), metadata.json, fig2.png (unless --no-plot) "
                "and, with --animate, path.gif or path.mp4 into --out.", break_on_hyphens=False)
    cli.shared(p, "preset", "scenario", "feedback", "plant", "sigma", "gain")
    p.add_argument("--observer-init", choices=params.OBSERVER_INIT,
                   help="initial observer state xi(0): 'centre' puts every estimate at the "
                        "centre of its bounds; 'zero' takes xi(0) = 0; default: the "
                        "scenario's (centre)")
    cli.shared(p, "t_final", "dt", "rtol", "atol", "integrator", "sample_time", "substeps",
               "departure", "seed", "backend", "out", "format", "no_plot",
               seed_note=cli.SEED_DEPARTURES)
    p.add_argument("--mission", metavar="FILE", type=pathlib.Path, default=None,
                   help="fly a mission: waypoints or a pattern in a TOML file ([mission] keys) "
                        "or a CSV file (x,y[,speed]); overrides the scenario file's [mission] "
                        "(docs/missions.md); writes mission_legs.csv, mission_track.csv, "
                        "mission.png")
    p.add_argument("--pdf", action="store_true", help="also write fig2.pdf (vector)")
    p.add_argument("--north-east", action="store_true",
                   help="draw the path with x (north) up and y (east) to the right, as "
                        "marine charts do (default: x to the right, y up)")
    p.add_argument("--animate", action="store_true",
                   help="also write an animation of the path: path.mp4 when ffmpeg is "
                        "installed, else path.gif (matplotlib's Pillow writer)")
    return p


def scenario_from_args(args):
    """The scenario of the options, with --observer-init applied (not yet validated)."""
    s = cli.scenario(args)
    if args.observer_init is not None:
        s = s.replace(initial={"observer_init": args.observer_init})
    return s


def slow_mode_note(time_constant, t_final):
    """What the slowest closed-loop mode means for a run of ``t_final`` seconds: one line, or two
    when the mode is too slow for the run to show convergence (the paper's gains: 938 s)."""
    if time_constant is None:
        return []
    if not time_constant > 0:
        return [f"slowest closed-loop mode on the line (odin gains check): unstable "
                f"(rate {-1 / time_constant:+.4g} 1/s)"]
    lines = [f"slowest closed-loop time constant on the line (odin gains check): "
             f"{time_constant:.4g} s"]
    if time_constant > t_final / 5:
        lines.append(f"note: with this time constant the position errors decay like "
                     f"exp(-t / {time_constant:.4g} s), too slowly to converge within "
                     f"{t_final:g} s; this is what these gains do, not a failure. "
                     f"`odin sim --preset fast` (K2 = 600 I) converges within 30 s")
    return lines


def time_constant(lib, s):
    """The slowest time constant (s) of the loop linearized on the straight line, or None when
    it cannot be computed for this scenario (it needs the nominal continuous loop's
    equilibrium, which every scenario has; a failure here must not fail the run)."""
    from . import gains
    try:
        return gains.line_mode(lib, s)["time_constant"]
    except Exception:   # noqa: BLE001 - an extra line of the summary, never a reason to fail
        return None


def summary(result, wall, time_constant=None):
    r, s = result, result.scenario
    lines = [f"feedback {s.solver.feedback}, sigma {s.solver.sigma}, "
             f"t = 0..{r.t[-1]:g} s, {len(r.t)} samples, wall time {wall:.3f} s"]
    e = r.diag["errors"]
    lines.append("final tracking errors: " + ", ".join(
        f"{n} = {v:+.3e}" for n, v in zip(r.diag_names["errors"], e[-1])))
    conv, t_settle = metrics.settling(r.t, np.abs(e).max(axis=1), metrics.TOL)
    lines.append(f"all tracking errors < {metrics.TOL_TEXT} from t = "
                 + (f"{t_settle:g} s" if conv else "never within the run"))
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
    lines.append("observer errors (X2~, r~, tau~) < 1e-4 from t = "
                 + (f"{t_obs:g} s" if conv else "never within the run"))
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
    lines += slow_mode_note(time_constant, float(r.t[-1]))
    lines += controls_summary(r)
    return "\n".join(lines)


def controls_summary(r):
    """The controls' lines of the summary: the peaks of the control law, and for a
    sampled-data run what the controller commanded and what the plant received (after the
    actuators' saturation, rate limit and lag), the time at each limit and the departures."""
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
    for a, unit in (("u", "N"), ("r", "N m")):
        cmd, plant = cols[f"tau_{a}_cmd"], cols[f"tau_{a}_plant"]
        line = (f"peak |tau_{a}| commanded {np.nanmax(np.abs(cmd)):.6g} {unit}, at the plant "
                f"{np.nanmax(np.abs(plant)):.6g} {unit}")
        limits = [f"{what} {v:g} {u}" for what, v, u in (
            ("saturation", getattr(act, f"tau_{a}_max"), unit),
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


def run(args):
    s = scenario_from_args(args)
    params.validate(s)
    output.check_format(args.format)
    out = cli.outdir(args)
    # --out is checked before any work; the files appear there only when all are complete
    # the figure's process, when the top of python -m odin.sim started one (odin.render)
    figure = render.take()
    if args.no_plot and figure is not None:
        figure = figure.close()
    with figure or contextlib.nullcontext(), output.OutputSet(out, owns=SIM_FILES) as o:
        try:
            lib = loader.library(s.solver.sigma, args.backend)
        except (ValueError, FileNotFoundError) as e:   # --saturation not generated, no generated/
            raise errors.InputError(str(e)) from None
        t0 = time.perf_counter()
        failed = None
        try:
            result = sampled.run(s, lib, validate=False)   # the continuous loop without Ts
        except core.SimulationError as e:
            failed, result = e, e.result
        wall = time.perf_counter() - t0
        tc = time_constant(lib, s)
        names = [p.name for p in output.write_files(result, o.dir, args.format,
                                                    command=cli.command_line(args))]
        if not args.no_plot:
            data = render.figure_data(result, render.title(s, cli.source(args), tc),
                                      north_east=args.north_east)
            stem = o.dir / "fig2"
            # without a process started before NumPy was imported there is no time to gain
            # from one (measured): draw here
            paths = None
            if figure is not None:
                try:
                    paths = figure.draw(data, stem, pdf=args.pdf)
                except (render.RenderTimeout, render.RenderDied) as e:   # draw it here
                    print(f"warning: {e}; drawing the figure in this process",
                          file=sys.stderr)
            if paths is None:
                paths = render.draw_here(data, stem, pdf=args.pdf)
            names += [pathlib.Path(p).name for p in paths]
        if args.animate:
            from . import animate
            names.append(pathlib.Path(animate.save(result, o.dir / "path",
                                                   north_east=args.north_east)).name)
        # --- a mission's results (odin.mission) ---
        plan, mission_meta = getattr(args, "_mission_plan", None), {}
        if plan is not None:
            more, mission_meta["mission"], mission_report = mission.write_outputs(
                result, plan, o.dir, plot=not args.no_plot, title=cli.source(args))
            names += more
        # --- end of the mission hook ---
        requested, completed = output.run_progress(result)
        meta = cli.metadata(args, **output.metadata(result, wall, lib), **mission_meta)
        final = o.commit(mission.compact_metadata(meta, plan) if plan is not None else meta,
                         result.complete, requested, completed)
    print(summary(result, wall, tc))
    if plan is not None:
        print(mission.summary_text(mission_report, plan))
    print("wrote " + ", ".join(str(final / n) for n in names + [output.METADATA]))
    if failed is not None:
        where = ("" if final == out else
                 f"; the samples computed are kept in {final} (marked incomplete), the "
                 f"complete previous results in {out} are unchanged")
        raise errors.RunError(f"{failed}{where}")
    return 0


def main(argv=None):
    return cli.module_main(configure, run, "python -m odin.sim", "sim", __doc__, argv)


if __name__ == "__main__":
    sys.exit(main())   # main goes through the error boundary (odin.errors.run) itself
