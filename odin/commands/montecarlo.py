"""odin montecarlo: the command line over odin.montecarlo (its options and run; odin.montecarlo holds
what it runs, for Python users too)."""
from __future__ import annotations

import argparse
import contextlib
import csv
import json
import math
import os
import pathlib
import shlex
import sys
import textwrap
import time
import warnings
import casadi as ca
import numpy as np
from .. import cli, core, errors, integrate, loader, metrics, params, sampled, scenario as scenario_mod
from .. import montecarlo  # noqa: E402

# `odin montecarlo --help` describes the command with its library module's text
__doc__ = montecarlo.__doc__


def configure(p):
    """The options of `odin montecarlo` (and `odin montecarlo`)."""
    p.epilog = textwrap.fill("Worst cases are printed with the command that re-runs each alone (--rerun I "
                "with the same -n, --seed and options). Writes summary.csv, its units "
                "summary.units.csv (and with --format netcdf summary.nc), montecarlo.png "
                "(unless --no-plot) and metadata.json into --out.", break_on_hyphens=False)
    p.add_argument("-n", type=int, default=1000, help="number of runs (default 1000)")
    cli.shared(p, "seed", "preset", "scenario", "feedback", "plant", "saturation", "gain",
               "t_final", "dt",
               "rtol", "atol", "integrator", "sample_time", "substeps", "departure", "draw",
               "backend", "out", "format",
               "no_plot", base="fast",
               base_note=" (not the paper's: with its K2 = I no run converges within 60 s, "
                         "see odin gains check)")
    # the option's name before the shared vocabulary; same meaning as --t-final
    p.add_argument("--horizon", dest="t_final", type=float, help=argparse.SUPPRESS)
    p.add_argument("--radius", type=float, default=50.0,
                   help="initial positions uniform in a disc of this radius, m (default 50)")
    p.add_argument("--vary-gains", action="store_true",
                   help="also draw K1, K2 (satisfying (47)), k3, k4")
    p.add_argument("--chunk", type=int, default=64, help="runs per integrator call, the unit "
                   "of work of a thread or a Dask task (default 64)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on the Dask distributed cluster at ADDRESS (extra 'dask'); "
                        "each chunk runs on one thread of a worker")
    p.add_argument("--worst", type=int, default=5, help="worst cases to list (default 5)")
    p.add_argument("--rerun", type=int, metavar="I",
                   help="re-run run I alone with full output (time series, Fig. 2) in --out")
    cli.shared(p, "no_progress")
    p.add_argument("--resume", metavar="DIR", type=cli.path,
                   help="continue the incomplete set in DIR (metadata.json complete false, as "
                        "Ctrl-C leaves it) with its own options, to the numbers one run of the "
                        "whole set gives; the complete set goes to DIR, or for OUT.incomplete "
                        "to OUT (which it replaces; OUT.incomplete is removed); only "
                        + ", ".join(RESUME_FREE) + " may be given with it")
    return p


# the options a resumed sweep may change: none changes a number of the summary
RESUME_FREE = ("--no-progress", "--no-plot", "--worst", "--scheduler")


def _resume(a):
    """--resume DIR: the options of the incomplete set in DIR (its metadata.json), the CSV
    text of the rows it holds (header included) and those rows as the sweep keeps them;
    refuses a complete set, a missing or unreadable one, and any option that would change
    the numbers."""
    d = a.resume
    texts = {}
    for name in ("metadata.json", "summary.csv"):
        try:
            texts[name] = (d / name).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as e:
            why = e.strerror if isinstance(e, OSError) else f"not UTF-8 text (byte {e.start})"
            raise errors.InputError(f"--resume {d}: not a Monte Carlo set ({name}: {why})") \
                from None
    try:
        meta = json.loads(texts["metadata.json"])
    except ValueError as e:
        raise errors.InputError(f"--resume {d}: not a Monte Carlo set (metadata.json: {e})") \
            from None
    head = texts["summary.csv"]
    redo = "; the set was changed after it was written: run the sweep again without --resume"
    defaults, flags = _defaults()
    if not isinstance(meta, dict):
        raise errors.InputError(f"--resume {d}: not a Monte Carlo set (metadata.json holds a "
                                f"{type(meta).__name__}, not a table)")
    opts = meta.get("options")
    lacking = (["options"] if not isinstance(opts, dict) else
               sorted(k for k in defaults if k not in opts and not k.startswith("_")))
    if not isinstance(meta.get("command"), str):
        lacking.append("command")
    lacking += [k for k in ("scenario", "draws") if k not in meta]
    if lacking:
        raise errors.InputError(f"--resume {d}: not a Monte Carlo set (metadata.json has no "
                                f"{', '.join(lacking)}){redo}")
    # the values the resume reads: of their JSON types (a switch a JSON boolean)
    wrong = [k for k, t in (("complete", bool), ("rows_written", int)) if
             type(meta.get(k)) is not t]
    wrong += sorted(k for k, v in defaults.items() if isinstance(v, bool)
                    and type(opts.get(k)) is not bool)
    if wrong:
        raise errors.InputError(f"--resume {d}: not a Monte Carlo set (metadata.json: "
                                f"{', '.join(wrong)} of the wrong type){redo}")
    if meta.get("complete"):
        raise errors.InputError(f"--resume {d}: the set is complete ({meta.get('rows_written')} "
                                "runs); nothing to resume")
    given = {k for k, v in vars(a).items() if not k.startswith("_") and k != "resume"
             and v != defaults.get(k)}
    free = {f.lstrip("-").replace("-", "_") for f in RESUME_FREE}
    if given - free:
        bad = ", ".join(flags.get(k, k) for k in sorted(given - free))
        raise errors.InputError(f"--resume takes the set's own options; only "
                                f"{', '.join(RESUME_FREE)} may be given with it, not {bad}")
    # the set's options through the command's own parser (their types and checks), written
    # as the command line that gives them
    opts = dict(meta["options"], resume=None, rerun=None, out=None)
    if isinstance(opts["gain"], list):
        opts["gain"] = [tuple(g) if isinstance(g, list) else g for g in opts["gain"]]
    try:
        line = _rerun_options(argparse.Namespace(**opts), skip=("resume", "rerun", "out"))
        parsed = vars(_parser().parse_args(shlex.split(line)))
        argv = shlex.split(meta["command"])
    except (errors.InputError, TypeError, ValueError) as e:
        raise errors.InputError(f"--resume {d}: metadata.json's options do not parse "
                                f"({str(e).splitlines()[0]}){redo}") from None
    b = argparse.Namespace(**{k: v for k, v in vars(a).items() if k.startswith("_")})
    for k, v in parsed.items():
        if not k.startswith("_"):
            setattr(b, k, v)
    for k in free:
        setattr(b, k, getattr(a, k))
    b.resume = None
    b.out = d.with_name(d.name[:-len(".incomplete")]) if d.name.endswith(".incomplete") else d
    b._argv = argv
    gains = _drawn_gains(b)
    if gains:
        raise errors.InputError(
            f"--resume {d}: the set was started with --vary-gains and {gains}, which odin "
            "now refuses (--vary-gains draws that gain in every run: the --gain did not act); "
            "its runs are those of the sweep without that --gain: run the sweep again without "
            "--resume and without it")
    # the scenario and the draw ranges the set ran, as metadata.json records them: the runs
    # still to do are those of the same sweep whatever the --scenario file holds now (or
    # wherever it is from here)
    try:
        base = scenario_mod.from_dict(meta["scenario"], "scenario")
        ranges = _recorded_ranges(meta["draws"])
        with warnings.catch_warnings():     # the sweep's own check says them, once
            warnings.simplefilter("ignore")
            params.validate(base)
    except (errors.InputError, TypeError, ValueError) as e:
        raise errors.InputError(f"--resume {d}: metadata.json's scenario is not one the "
                                f"sweep can run ({str(e).splitlines()[0]}){redo}") from None
    # the options are what the printed re-run lines repeat: they must be the numbers the set
    # ran (a NaN or another t_final written into metadata.json ran the recorded scenario and
    # printed re-run lines that fail or run other runs)
    differ = [f"{flags.get(n, n)} {parsed[n]!r} against {group}.{n} = "
              f"{getattr(getattr(base, group), n)!r}"
              for group, names in (("solver", cli.SOLVER_FIELDS),
                                   ("controller", cli.CONTROLLER_FIELDS))
              for n in names if parsed.get(n) is not None
              and parsed[n] != getattr(getattr(base, group), n)]
    differ += [f"--gain {n}={v!r} against gains.{n} = {getattr(base.gains, n, None)!r}"
               for n, v in parsed.get("gain") or () if getattr(base.gains, n, None) != v]
    if differ:
        raise errors.InputError(f"--resume {d}: metadata.json's options and its scenario "
                                f"disagree ({'; '.join(differ)}){redo}")
    b._resume_base, b._resume_ranges = base, ranges
    # the rows as written, every one ending with LF (a line without one, the last, is what
    # an interrupted write leaves: SIGKILL, a power cut before the file reached the disk)
    parts = head.split("\n")
    lines = [ln + "\n" for ln in parts[:-1]] + ([parts[-1]] if parts[-1] else [])
    cut = len(lines) > 1 and not lines[-1].endswith("\n")
    columns = montecarlo.COLUMNS + tuple(f"{g}.{k}" for g, k, _, _ in ranges)
    if not lines or lines[0] != ",".join(columns) + "\n":
        raise errors.InputError(f"--resume {d}: summary.csv line 1 is not the header of the "
                                f"sweep (its columns and those of the draws in metadata.json)"
                                f"{redo}")
    if len(lines) - 1 != meta["rows_written"]:
        raise errors.InputError(f"--resume {d}: summary.csv has {len(lines) - 1} rows, "
                                f"metadata.json says {meta['rows_written']}{redo}")
    if meta["rows_written"] > b.n:
        raise errors.InputError(f"--resume {d}: {meta['rows_written']} rows are kept of a set of "
                                f"-n {b.n} runs{redo}")
    rows = []
    for n, line in enumerate(lines[1:len(lines) - cut], start=2):
        try:
            fields = next(csv.reader([line]), [])
            if len(fields) != len(columns) or fields[columns.index("converged")] not in (
                    "True", "False"):
                raise ValueError
            r = dict(zip(columns, fields))
            nums = {c: float(r[c]) for c in columns if c not in ("run", "converged", "status")}
            rows.append({"run": int(r["run"]), "converged": r["converged"] == "True",
                         "status": r["status"],
                         **{c: nums[c] for c in ("x0", "y0", "psi0", "t_settle",
                                                 "final_max_error", "max_bound_excursion")}})
        except (csv.Error, ValueError):
            raise errors.InputError(f"--resume {d}: summary.csv line {n} is not a row of the "
                                    f"sweep{redo}") from None
    if [r["run"] for r in rows] != list(range(len(rows))):
        raise errors.InputError(f"--resume {d}: summary.csv does not hold runs 0.."
                                f"{len(rows) - 1} in order{redo}")
    if cut:
        head = "".join(lines[:-1])
        warnings.warn(f"--resume {d}: summary.csv line {len(lines)}, the last, is cut short "
                      f"(it has no end of line: its write was interrupted); it is dropped and "
                      f"its run {len(rows)} is run again, the {len(rows)} rows before it kept",
                      stacklevel=2)
    _scenario_file_note(b, base, ranges, d)
    return b, head, rows, d


def _drawn_gains(a):
    """'--gain k4=3' (each --gain, joined) that --vary-gains would override: the gains it
    draws in every run (odin.montecarlo.VARIED_GAINS), else ''."""
    if not getattr(a, "vary_gains", False):
        return ""
    return ", ".join(f"--gain {n}={v:g}" for n, v in getattr(a, "gain", None) or ()
                     if n in montecarlo.VARIED_GAINS)


def _recorded_ranges(items):
    """metadata.json's draws ([[group, key, lo, hi], ...]) -> the sweep's ranges, checked as
    --draw is (ValueError or ParameterError naming the item otherwise)."""
    if not isinstance(items, list):
        raise ValueError(f"draws is a {type(items).__name__}, not a list")
    text = []
    for r in items:
        if not (isinstance(r, list) and len(r) == 4 and all(isinstance(x, str) for x in r[:2])
                and all(params.is_real(x) for x in r[2:])):
            raise ValueError(f"draws: {json.dumps(r)[:80]} is not [group, key, lo, hi]")
        text.append(f"{r[0]}.{r[1]}={float(r[2])!r}:{float(r[3])!r}")
    return montecarlo.parse_draws(text, where="draws")


def _scenario_file_note(b, base, ranges, d):
    """A resumed set runs the scenario its metadata.json records; when its --scenario file,
    read from here, now gives another one (or cannot be read), say so: the file's change is
    not taken, and the re-run commands printed for the worst cases read the file as it is."""
    if b.scenario is None:
        return
    c = argparse.Namespace(**vars(b))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            now, now_ranges = cli.scenario(c), _ranges(c)
        same = (json.dumps(now.as_dict(), sort_keys=True) ==
                json.dumps(base.as_dict(), sort_keys=True) and now_ranges == ranges)
        why = "now gives another scenario than the set's"
    except (errors.InputError, OSError) as e:
        same = False
        text = str(e).splitlines()[0] if str(e) else type(e).__name__
        for prefix in (f"--scenario {b.scenario}: ", f"{b.scenario}: "):
            text = text[len(prefix):] if text.startswith(prefix) else text
        why = f"cannot be read from here ({text})"
    if not same:
        warnings.warn(f"--resume {d}: the set's scenario file {b.scenario} {why}; the runs "
                      f"still to do run the scenario recorded in {d / 'metadata.json'}, as "
                      "the first ones did"
                      + ("; the re-run commands printed for the worst cases read the file as "
                         "it is when they run" if b.worst > 0 else ""), stacklevel=2)


def _parser():
    p = cli.command_parser("odin montecarlo", "montecarlo", "")
    configure(p)
    return p


def _defaults():
    """The options' defaults and each one's flag, by dest (for --resume's check)."""
    p = _parser()
    flags = {}
    for act in p._actions:
        if act.option_strings and act.help != argparse.SUPPRESS:
            flags.setdefault(act.dest, act.option_strings[0])
    return vars(p.parse_args([])), flags


# the options that change no number of run I: where and how the results are written and
# shown, and how the sweep is spread over threads or a cluster
RERUN_FREE = ("out", "format", "no_plot", "worst", "rerun", "resume", "no_progress", "scheduler",
              "chunk")


def _rerun_options(a, skip=RERUN_FREE):
    """The options that define the sweep, as the command line that repeats them: every option
    of the command outside ``skip`` that differs from its default (-n, --seed and --radius
    always), each value written so that it parses back to the same one."""
    p = _parser()
    opts = []
    for act in p._actions:
        if (not act.option_strings or act.help == argparse.SUPPRESS or act.dest in skip
                or isinstance(act, (argparse._HelpAction, argparse._VersionAction))):
            continue
        v = getattr(a, act.dest, None)
        if v == act.default and act.dest not in ("n", "seed", "radius"):
            continue
        flag = max(act.option_strings, key=len)
        if act.nargs == 0:                 # a switch (--vary-gains, --no-...)
            opts.append(flag)
            continue
        for item in (v if isinstance(act, argparse._AppendAction) else [v]):
            text = _rerun_value(item)
            # a value that looks like an option (a file named -s.toml) joined with '='
            opts.append(f"{flag}={text}" if text.startswith("-") and flag.startswith("--")
                        else f"{flag} {text}")
    return " ".join(opts)


def _rerun_value(v):
    """One option's value as the command line gives it back: floats in their shortest
    round-trip form (repr), a --gain pair as NAME=VALUE, text quoted for the shell."""
    if isinstance(v, tuple):
        name, value = v
        return f"{name}={_rerun_value(value)}"
    if isinstance(v, float):
        return repr(v)
    return shlex.quote(str(v))


def _ranges(a):
    """Departure ranges: the scenario file's [draws] table, then --draw (which wins)."""
    file_draws = ()
    if getattr(a, "scenario", None) is not None:
        path = cli.scenario_path(a.scenario)
        file_draws = montecarlo.parse_draws(scenario_mod.load_draws(path),
                                            where=f"{path}: [draws]")
    cli_draws = montecarlo.parse_draws(a.draw or ())
    twice = cli.given_twice(f"{g}.{k}" for g, k, _, _ in cli_draws)
    if twice:
        raise params.ParameterError(
            f"--draw {twice} is given twice: "
            + ", ".join(f"{lo:g}:{hi:g}" for g, k, lo, hi in cli_draws if f"{g}.{k}" == twice)
            + "; give each key one range")
    fixed = {item.partition("=")[0].strip() for item in (getattr(a, "departure", None) or ())}
    both = sorted(fixed & {f"{g}.{k}" for g, k, _, _ in cli_draws})
    if both:
        raise params.ParameterError(
            f"{both[0]} is both set (--departure) and drawn (--draw): a drawn value replaces "
            "the set one in every run; give one of the two")
    merged = {}
    for g, k, lo, hi in file_draws + cli_draws:
        merged[(g, k)] = (g, k, lo, hi)
        cli.set_by_option(a, g, k)        # a drawn value's message is not the file's [g] k
    a._draw_labels = {(g, k): f"{path}: [draws] {g}.{k} = [{lo:g}, {hi:g}]"
                      for g, k, lo, hi in file_draws
                      if (g, k) not in {(c[0], c[1]) for c in cli_draws}}
    return tuple(merged.values())


def run(a):
    resumed = None
    if getattr(a, "resume", None) is not None:
        a, head, done, resumed = _resume(a)
    for name, value, cond, need in (
            ("-n", a.n, a.n >= 1, ">= 1"),
            ("--radius", a.radius, 0 < a.radius <= params.MAX_MAGNITUDE,
             f"> 0 and at most {params.MAX_MAGNITUDE:.0e} m".replace("e+", "e")),
            ("--chunk", a.chunk, a.chunk >= 1, ">= 1"), ("--seed", a.seed, a.seed >= 0, ">= 0"),
            ("--worst", a.worst, a.worst >= 0, ">= 0")):
        if not cond:
            raise params.ParameterError(f"{name} must be {need}: got {value:g}")
    gains = _drawn_gains(a)
    if gains:
        raise errors.InputError(f"{gains} cannot act with --vary-gains, which draws "
                                f"{', '.join(montecarlo.VARIED_GAINS)} in every run: give "
                                "the one or the other (--gain of any other gain acts)")
    # a resumed set runs the scenario and ranges it recorded (_resume), not the file's now
    base = a._resume_base if resumed else cli.scenario(a)
    montecarlo.check_size(a.n, base)
    montecarlo.check_vary_gains(base, a.vary_gains)   # before a --rerun draws its gains
    ranges = a._resume_ranges if resumed else _ranges(a)
    if ranges:   # every drawn run must be valid too (e.g. noise needs --sample-time)
        montecarlo.check_draw_ranges(montecarlo.Draws(base, a.seed, a.radius, a.vary_gains,
                                                      draws=ranges),
                                     getattr(a, "_draw_labels", None))
    if a.rerun is not None and not 0 <= a.rerun < a.n:
        raise params.ParameterError(f"--rerun {a.rerun} is not a run of -n {a.n}")
    horizon = base.solver.t_final
    from .. import output
    output.check_format(a.format)
    # a resumed set is written where it is: no other folder to choose (--out is refused)
    out = (output.check_writable(a.out, "--resume", "make it writable, or copy the set to a "
                                 "writable place and resume the copy") if resumed
           else cli.outdir(a))
    if a.rerun is not None:
        from .. import summary as summary_mod
        s = montecarlo.Draws(base, a.seed, a.radius, a.vary_gains, draws=ranges).scenario(a.rerun)
        toml_name = f"run{a.rerun}.toml"
        with output.OutputSet(out, owns=output.SIM_FILES + (toml_name,)) as o:
            (o.dir / toml_name).write_text(scenario_mod.to_toml(s))
            t0 = time.perf_counter()
            failed = None
            try:
                r = sampled.run(s, validate=False)
            except core.SimulationError as e:
                failed, r = e, e.result
            wall = time.perf_counter() - t0
            names = [p.name for p in output.write_files(r, o.dir, a.format,
                                                        command=cli.command_line(a))]
            if not a.no_plot:
                from .. import plots
                fig = plots.fig2(r, plots.title(s, f"Monte Carlo run {a.rerun}"))
                names += [pathlib.Path(p).name for p in plots.save(fig, o.dir / "fig2")]
            requested, completed = output.run_progress(r)
            final = o.commit(cli.metadata(a, **output.metadata(r, wall), rerun=a.rerun),
                             r.complete, requested, completed)
        print(summary_mod.summary(r, wall))
        print("wrote " + ", ".join(str(final / n) for n in names + [output.METADATA, toml_name]))
        if failed is not None:
            raise errors.RunError(f"{failed} (kept in {final})")
        return 0
    if a.scheduler:
        try:
            import dask.distributed  # noqa: F401
        except ImportError:
            raise errors.InputError("--scheduler needs the 'dask' extra: "
                                    + errors.install_extra("dask")) from None
    so = base.solver
    summary_columns = montecarlo.COLUMNS + tuple(f"{g}.{k}" for g, k, _, _ in ranges)
    meta = cli.metadata(a, n_requested=a.n, seed=a.seed, radius_m=a.radius,
                        columns=output.column_info(summary_columns),
                        horizon_s=so.t_final, dt_s=so.dt, rtol=so.rtol, atol=so.atol,
                        vary_gains=a.vary_gains, scheduler=a.scheduler,
                        draws=[list(r) for r in ranges],
                        scenario=base.as_dict())
    # --out is checked before any run; summary.csv is streamed into a temporary folder beside
    # it and replaces the previous summary only when complete
    with output.OutputSet(out, owns=montecarlo.SUMMARY_FILES) as o:
        output.write_units(o.dir / "summary.units.csv", summary_columns)
        t0 = time.perf_counter()
        rows = list(done) if resumed else []
        try:
            montecarlo.sweep(base, a.n, a.seed, a.radius, a.vary_gains, a.chunk, a.scheduler,
                  o.dir / "summary.csv", not a.no_progress, a.backend, into=rows, ranges=ranges,
                  start=len(rows), head=head if resumed else None)
        except montecarlo.SchedulerLost as e:
            raise errors.RunError(f"{e}; {_keep_partial(o, meta, rows, a, out)}") from None
        except (KeyboardInterrupt, Exception) as e:
            if not errors.is_interrupt(e):     # Ctrl-C or SIGTERM, also inside CasADi
                raise
            raise errors.Interrupted(_keep_partial(o, meta, rows, a, out)) from None
        wall = time.perf_counter() - t0
        ok = [r for r in rows if montecarlo.finished(r)]
        conv = [r for r in rows if r["converged"]]
        written = ["summary.csv", "summary.units.csv"]
        if a.format == "netcdf":
            output.csv_to_netcdf(o.dir / "summary.csv", o.dir / "summary.nc", "run", {
                "title": "ODIN Monte Carlo summary", "history": cli.command_line(a),
                "seed": a.seed, "runs": a.n, "radius_m": a.radius, "horizon_s": so.t_final,
                "draws": json.dumps([list(r) for r in ranges]), "scenario": base.as_dict()})
            written.append("summary.nc")
        if ok and not a.no_plot:
            montecarlo.figure(rows, o.dir / "montecarlo.png", horizon)
            written.append("montecarlo.png")
        # a set in which every run failed is a failed result: marked incomplete, so it never
        # replaces a complete summary (it goes to <out>.incomplete then)
        final = o.commit(dict(meta, rows_written=len(rows), runs_failed=len(rows) - len(ok),
                              converged=len(conv), wall_time_s=wall),
                         complete=bool(ok), requested={"runs": a.n},
                         completed={"runs": len(rows)})
    if resumed is not None and resumed != final:   # the incomplete copy beside it: now whole
        import shutil
        shutil.rmtree(resumed, ignore_errors=True)
    if not ok:
        first = rows[0]["status"] if rows else "no run finished"
        raise errors.RunError(f"every one of the {a.n} runs failed (run 0: {first}); their "
                              f"rows are in {final / 'summary.csv'} (marked incomplete"
                              + ("" if final == out else f"; the complete previous results in "
                                 f"{out} are unchanged")
                              + "). Try a looser --rtol, a shorter --t-final or check the "
                              "scenario's gains")
    fails = [r for r in rows if not montecarlo.finished(r)]
    ts = np.array([r["t_settle"] for r in conv])
    ran = a.n - (len(done) if resumed else 0)
    print((f"{a.n} runs ({len(done)} from {resumed}, {ran} now)" if resumed else f"{a.n} runs")
          + f" in {wall:.2f} s ({ran / wall:.1f} runs/s): {len(conv)} converged "
          f"(every tracking error < {montecarlo.TOL:g} until {horizon:g} s), {a.n - len(conv)} not"
          + (f", {len(fails)} integrator failures" if fails else ""))
    if len(conv):
        print(f"settling time: median {np.median(ts):.3g} s, 95th percentile "
              f"{np.percentile(ts, 95):.3g} s, max {ts.max():.3g} s")
    exc = np.max([r["max_bound_excursion"] for r in ok])   # NaN shows (Python's max hides it)
    print(f"largest excursion of an estimate outside its bounds: {exc:.3g}")
    worst = sorted(rows, key=lambda r: (r["converged"], -(r["t_settle"] if r["converged"]
                                                          else r["final_max_error"])))
    opts = _rerun_options(a)
    if a.worst > 0:
        print("worst cases:")
    for r in worst[:a.worst]:
        what = (f"converged, settles at {r['t_settle']:.3g} s" if r["converged"] else
                f"NOT converged, final max error {r['final_max_error']:.3g}")
        what += f" (integrator: {r['status']})"
        rerun_dir = final / f"run{r['run']}"
        print(f"  run {r['run']}: x0 = ({r['x0']:.3g}, {r['y0']:.3g}) m, psi0 = "
              f"{r['psi0']:.3g} rad, {what}; re-run: odin montecarlo {opts} "
              f"--rerun {r['run']} --out {shlex.quote(str(rerun_dir))}")
    print("wrote " + ", ".join(str(final / n) for n in written + [output.METADATA]))
    return 0


def _keep_partial(o, meta, rows, a, out):
    """Commit the rows of a sweep that stopped early (Ctrl-C, SIGTERM, a lost scheduler),
    marked incomplete; return what was kept, for the message."""
    final = o.commit(dict(meta, rows_written=len(rows)), complete=False,
                     requested={"runs": a.n}, completed={"runs": len(rows)})
    return (f"{len(rows)} of {a.n} runs had finished; their rows are kept in "
            f"{final / 'summary.csv'} (metadata.json: complete false, rows_written "
            f"{len(rows)}, seed {a.seed})"
            + ("" if final == out else f"; the complete previous results in {out} "
               "are unchanged")
            + f"; continue it with: odin montecarlo --resume {shlex.quote(str(final))}")


def main(argv=None):
    return cli.module_main(configure, run, "python -m odin.commands.montecarlo", "montecarlo",
                           __doc__.split("\n\n")[0], argv)


if __name__ == "__main__":
    sys.exit(main())
