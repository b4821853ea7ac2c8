"""odin sim (python -m odin.sim): simulate the ODIN closed loop; by default the paper's
Section 6 experiment (output feedback, the paper's gains, 60 s).

Prints a summary and writes into the output folder the files the epilog below lists; every
saved array and column: docs/output.md.
"""
from __future__ import annotations

import sys

if __name__ == "__main__":
    # python -m odin.sim: the figure's process is forked now, after NumPy (which it needs too)
    # and before CasADi, and imports matplotlib while this one imports CasADi and the runtime,
    # simulates and writes (odin.render; not with --no-plot)
    import numpy  # noqa: F401
    from .. import render as _render
    _render.start_early(sys.argv[1:])

import contextlib  # noqa: E402
import pathlib  # noqa: E402
import shutil  # noqa: E402
import textwrap  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

from .. import cli, core, errors, loader, metrics, mission, output, params, render, sampled  # noqa: E402
from .. import summary as summary_mod  # noqa: E402


# every file `odin sim` may leave in --out: a new set removes those it does not write
SIM_FILES = output.SIM_FILES + ("path.gif", "path.mp4") + mission.FILES


def configure(p):
    """The options of `odin sim` (and `python -m odin.sim`)."""
    p.epilog = textwrap.fill("Command-line options override the preset or the scenario file. Writes "
                "timeseries.npz, timeseries.csv and its units timeseries.units.csv (with --format "
                "netcdf timeseries.nc instead), metadata.json, fig2.png (unless --no-plot) "
                "and, with --animate, path.gif or path.mp4 into --out.", break_on_hyphens=False)
    cli.shared(p, "preset", "scenario", "feedback", "plant", "saturation", "gain")
    p.add_argument("--observer-init", choices=params.OBSERVER_INIT,
                   help="initial observer state xi(0): 'centre' puts every estimate at the "
                        "centre of its bounds; 'zero' takes xi(0) = 0; default: the "
                        "scenario's (centre)")
    cli.shared(p, "t_final", "dt", "rtol", "atol", "integrator", "sample_time", "substeps",
               "departure", "seed", "backend", "out", "format", "no_plot",
               seed_note=cli.SEED_DEPARTURES)
    p.add_argument("--mission", metavar="FILE", type=cli.path, default=None,
                   help="fly a mission: waypoints or a pattern in a TOML file ([mission] keys) "
                        "or a CSV file (x,y[,speed]); overrides the scenario file's [mission] "
                        "(docs/missions.md); writes mission_legs.csv, mission_track.csv, "
                        "mission_reference.csv and, unless --no-plot, mission.png")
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
        cli.set_by_option(args, "initial", "observer_init")
    return s


def run(args):
    if args.no_plot:
        drawn = [f for f, on in (("--pdf", args.pdf),
                                 ("--north-east", args.north_east and not args.animate)) if on]
        if drawn:
            raise errors.InputError(f"{' and '.join(drawn)} "
                                    f"{'changes' if len(drawn) == 1 else 'change'} the figure, "
                                    "and --no-plot draws none: give one or the other")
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
            lib = loader.library(s.solver.saturation, args.backend)
        except loader.NotGeneratedError:   # an input error already; cli names the file's key
            raise
        except (ValueError, FileNotFoundError) as e:   # no generated/
            raise errors.InputError(str(e)) from None
        t0 = time.perf_counter()
        failed = stopped = None
        try:
            result = sampled.run(s, lib, validate=False)   # the continuous loop without Ts
        except core.SimulationError as e:
            failed, result = e, e.result
        except core.InterruptedRun as e:   # Ctrl-C: the samples before it written, no figure
            stopped, result = e, e.result
        wall = time.perf_counter() - t0
        # after the run an interrupt keeps the samples all the same: what it stops is not made
        # (its partial files removed), the set is marked incomplete
        late = []

        def unless_interrupted(what, step):
            if stopped is not None:     # interrupted in the run: its flag stays set
                return step()
            if late:
                return None
            before = set(o.dir.iterdir())
            try:
                done = step()
                errors.interrupt_point()    # one that CasADi's Python layer swallowed
                return done
            except BaseException as e:      # inside CasADi's Python layer: another error
                if not errors.is_interrupt(e):
                    raise
            for f in set(o.dir.iterdir()) - before:
                shutil.rmtree(f) if f.is_dir() else f.unlink()
            late.append(what)
            return None

        tc = None if stopped is not None else unless_interrupted(
            "while computing the summary", lambda: summary_mod.time_constant(lib, s))
        try:
            with errors.deferred_sigint():      # the samples' files whole
                names = [p.name for p in output.write_files(result, o.dir, args.format,
                                                            command=cli.command_line(args))]
        except KeyboardInterrupt:
            late.append(late[0] if late else "while writing the samples")
        if not args.no_plot and stopped is None:
            def draw():
                data = render.figure_data(result, render.title(s, cli.source(args), tc),
                                          north_east=args.north_east)
                stem = o.dir / "fig2"
                # without a process started before NumPy was imported there is no time to
                # gain from one (measured): draw here
                paths = None
                if figure is not None:
                    try:
                        paths = figure.draw(data, stem, pdf=args.pdf)
                    except (render.RenderTimeout, render.RenderDied) as e:
                        errors.interrupt_point()    # the signal reached its process too
                        print(f"warning: {e}; drawing the figure in this process",
                              file=sys.stderr)
                if paths is None:
                    paths = render.draw_here(data, stem, pdf=args.pdf)
                return [pathlib.Path(p).name for p in paths]
            names += unless_interrupted("while drawing the figure", draw) or []
        if args.animate and stopped is None:
            def animation():
                from .. import animate
                return [pathlib.Path(animate.save(result, o.dir / "path",
                                                  north_east=args.north_east)).name]
            names += unless_interrupted("while drawing the animation", animation) or []
        # --- a mission's results (odin.mission) ---
        plan, mission_meta, mission_report = getattr(args, "_mission_plan", None), {}, None
        if plan is not None:
            def mission_files():
                return mission.write_outputs(result, plan, o.dir, plot=not args.no_plot,
                                             title=cli.source(args), north_east=args.north_east)
            made = unless_interrupted("while writing the mission's files", mission_files)
            if made is not None:
                more, mission_meta["mission"], mission_report = made
                names += more
        # --- end of the mission hook ---
        requested, completed = output.run_progress(result)
        meta = cli.metadata(args, **output.metadata(result, wall, lib), **mission_meta)
        final = o.commit(mission.compact_metadata(meta, plan) if mission_meta else meta,
                         result.complete and not late, requested, completed)
    if stopped is not None or late:
        raise errors.Interrupted(
            f"the samples up to t = {result.t[-1]:g} s are kept in {final} (marked "
            "incomplete" + (f"; interrupted after the run, {late[0]}" if late else "")
            + ")" + ("" if final == out else
                     f", the complete previous results in {out} are unchanged"))
    print(summary_mod.summary(result, wall, tc))
    if plan is not None:
        print(mission.summary_text(mission_report, plan))
        missed = mission.not_flown(mission_report, plan, result.scenario)
        if missed and result.complete:
            warnings.warn(missed, mission.NotFlownWarning)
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
