"""odin compare: the command line over odin.compare (its options and run; odin.compare holds
what it runs, for Python users too)."""
from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
import warnings
import numpy as np
from .. import cli, errors, loader, params, sampled
from ..baselines import loop, nmpc, paper, pid_los
from .. import compare  # noqa: E402

# `odin compare --help` describes the command with its library module's text
__doc__ = compare.__doc__


def _names(text, known, option):
    got = [x.strip() for x in text.split(",")]
    if any(not x for x in got) and any(got):        # "a,,b", "a,": a typo, not a list
        raise errors.InputError(f"{option} {text}: an empty name in the list; give the "
                                f"names separated by single commas, from {', '.join(known)}")
    got = [x for x in got if x]
    bad = [x for x in got if x not in known]
    if bad or not got:
        raise errors.InputError(f"{option}: unknown {', '.join(bad) or '(none given)'}; "
                                f"choose from {', '.join(known)}")
    cli.refuse_repeats(option, got, "name", "runs")
    return got


def configure(p):
    """The options of `odin compare` (and `python -m odin.commands.compare`)."""
    p.epilog = ("The base is the fast preset sampled at Ts = 20 ms with 1-ms controller "
                "sub-steps (--sample-time, --substeps change it), output feedback; its "
                f"defaults, as the options above state them: "
                f"--t-final {compare.T_FINAL:g}, --sample-time {compare.TS:g}, --substeps "
                f"Ts / {compare.SUBSTEP * 1e3:g} ms ({compare.substeps(compare.TS)}), --rtol and --atol "
                f"{compare.TOL:g}; the "
                "lawnmower scenarios run the mission's own duration (not --t-final). Writes "
                "comparison.csv, montecarlo.csv, tuned.json, metadata.json and, unless "
                "--no-plot, comparison_errors.png and comparison_metrics.png into --out.")
    cli.shared(p, "feedback", "t_final", "sample_time", "substeps", "rtol", "atol", "seed",
               "out", "no_plot", base="fast", base_note=" (the comparison's nominal)",
               defaults={"t_final": f"{compare.T_FINAL:g} (the lawnmowers: their mission's "
                                    "duration)",
                         "sample_time": f"{compare.TS:g}",
                         "substeps": f"Ts / {compare.SUBSTEP * 1e3:g} ms "
                                     f"({compare.substeps(compare.TS)})",
                         "rtol": f"{compare.TOL:g}", "atol": f"{compare.TOL:g}",
                         "feedback": "output"})
    p.add_argument("--budget", type=int, default=compare.BUDGET,
                   help=f"closed-loop evaluations of the tuning per contender, the same for "
                        f"each (default {compare.BUDGET}; 0: the hand designs)")
    p.add_argument("--objective", choices=list(compare.OBJECTIVES), default=compare.OBJECTIVE,
                   help="what the tuning minimizes on the training run: "
                        + "; ".join(f"{k}: {v}" for k, v in compare.OBJECTIVES.items())
                        + f" (default {compare.OBJECTIVE})")
    p.add_argument("-n", type=int, default=8, dest="n_mc",
                   help="Monte Carlo runs from far initial conditions per contender "
                        "(default 8; 0: none)")
    p.add_argument("--scenarios", default=",".join(compare.SCENARIOS),
                   help=f"comma-separated, from {', '.join(compare.SCENARIOS)} (default all)")
    p.add_argument("--contenders", default=",".join(compare.CONTENDERS),
                   help=f"comma-separated, from {', '.join(compare.CONTENDERS)} (default all)")
    p.add_argument("--tuned", metavar="FILE", default=None,
                   help="tuned.json of an earlier run: take those values, tune only the "
                        "contenders it lacks")
    p.add_argument("--boundaries", default="",
                   help=f"comma-separated robustness boundaries to bisect for "
                        f"{', '.join(compare.BOUNDARY_CONTENDERS)}, from {', '.join(compare.BOUNDARIES)} "
                        "(default none)")
    return p


def run(a):
    if a.budget < 0 or a.n_mc < 0:
        raise errors.InputError(f"--budget and -n must be >= 0: got --budget {a.budget}, "
                                f"-n {a.n_mc}")
    import importlib.util
    if a.budget > 0 and importlib.util.find_spec("scipy") is None:
        raise errors.InputError("--budget: the tuning uses SciPy's Nelder-Mead, which is not "
                                "installed (the 'compare' extra): "
                                + errors.install_extra("compare")
                                + ", or --budget 0 for the hand designs")
    scen = _names(a.scenarios, list(compare.SCENARIOS), "--scenarios")
    cont = _names(a.contenders, list(compare.CONTENDERS), "--contenders")
    bnames = _names(a.boundaries, list(compare.BOUNDARIES), "--boundaries") if a.boundaries else []
    given = None
    if a.tuned is not None:
        try:
            given = json.loads(open(a.tuned).read())
            for k, v in given.items():
                if k not in compare.CONTENDERS or set(v["values"]) != set(compare.CONTENDERS[k].start):
                    raise ValueError(f"contender {k!r} or its parameters")
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:
            raise errors.InputError(f"--tuned {a.tuned}: not a tuned.json of odin compare "
                                    f"({e})") from None
    b = _base(a, cont, given)
    # every scenario the comparison builds, checked as odin sim checks a run, and the work
    # estimated: refused here (exit 2), before any tuning
    est = compare.check(b, cont, scen, a.budget, a.n_mc, tuned=given, boundaries=bnames,
                        objective=a.objective)
    out = cli.outdir(a)
    print(f"estimated work: about {params.format_duration(sum(p[2] for p in est.values()))} "
          f"({_runs(sum(p[0] for p in est.values()), 'closed-loop')})", flush=True)
    t0 = time.perf_counter()
    acc = {}
    try:
        compare.compare(b, cont, scen, a.budget, a.n_mc, a.seed, tuned=given, boundaries=bnames,
                        acc=acc, objective=a.objective)
    except (KeyboardInterrupt, Exception) as e:
        if not errors.is_interrupt(e):         # Ctrl-C or SIGTERM, also inside CasADi
            raise
        final, _ = _write(a, out, b, acc, cont, scen, bnames, time.perf_counter() - t0, False)
        raise errors.Interrupted(
            f"{len(acc.get('tuned', {}))} contenders tuned, {len(acc.get('rows', []))} "
            f"scenario runs and {len(acc.get('mc', []))} Monte Carlo runs had finished; they "
            f"are kept in {final} (metadata.json: complete false)") from None
    wall = time.perf_counter() - t0
    final, written = _write(a, out, b, acc, cont, scen, bnames, wall, True)
    print(f"done in {wall:.1f} s; wrote " + ", ".join(map(str, written)))
    rows, mc = acc["rows"], acc["mc"]
    slack = compare.unconverged(rows, mc)
    if slack:        # finished runs, but an optimizer's unconverged solves were applied
        first = slack[0]
        print(f"warning: {len(slack)} run{'s' * (len(slack) != 1)} applied solves that did "
              f"not converge (the solver's last iterate); the first, {_where(first)}: "
              f"{first['solver_failures']}"
              + (f" of {first['solves']}" if first.get("solves") else "")
              + f" solves; the counts are comparison.csv's and montecarlo.csv's "
              f"solver_failures and {final / 'metadata.json'} (\"unconverged_solves\")",
              file=sys.stderr)
    failed = compare.failures(rows, mc, acc["tuned"])
    runs = [f for f in failed if "tuning" not in f]
    if runs:
        first = runs[0]
        where = _where(first)
        what = (f"every run failed ({_runs(len(rows), 'scenario')}, "
                f"{_runs(len(mc), 'Monte Carlo')})"
                if len(runs) == len(rows) + len(mc) else
                f"{len(runs)} of {len(rows) + len(mc)} runs failed")
        msg = (f"{what}; the first, {where}: {first['reason']}; every reason is in "
               f"{final / 'metadata.json'} (\"failures\")")
        if len(runs) == len(rows) + len(mc):
            raise errors.RunError(msg)
        print(f"warning: {msg}", file=sys.stderr)
    return 0


def _where(entry):
    """Which run an entry of compare.failures or compare.unconverged names."""
    return (f"{entry['contender']} on {entry['scenario']}" if "scenario" in entry else
            f"{entry['contender']} Monte Carlo run {entry['montecarlo_run']}")


def _runs(n, kind):
    return f"{n} {kind} run{'s' * (n != 1)}"


def _base(a, cont, given):
    """The comparison's base scenario of the options, --sample-time, --t-final and
    --substeps checked first with messages that name them (the base also sets the output
    step solver.dt to Ts)."""
    res = params.TIME_RESOLUTION
    T = a.t_final if a.t_final is not None else compare.T_FINAL
    t_opt = f"--t-final {T:g} s" + (" (the default)" if a.t_final is None else "")
    if not (math.isfinite(T) and T >= res):
        raise errors.InputError(f"--t-final {T:g} s: the duration of a run must be at least "
                                f"the time resolution {res:g} s and finite (solver.t_final)")
    if T > params.MAX_MAGNITUDE:
        raise errors.InputError(f"--t-final {T:g} s: the duration of a run must be at most "
                                f"{params.MAX_MAGNITUDE:g} s (solver.t_final)")
    Ts = a.sample_time if a.sample_time is not None else compare.TS
    if a.sample_time is not None:
        if not (math.isfinite(Ts) and Ts >= res):
            raise errors.InputError(
                f"--sample-time {Ts:g} s: the controller's sample time must be positive, at "
                f"least the time resolution {res:g} s, and finite (controller.sample_time; "
                "the comparison's output step solver.dt is Ts too)")
        if Ts > T:
            raise errors.InputError(
                f"--sample-time {Ts:g} s exceeds {t_opt}: a run needs at least one controller "
                "period (controller.sample_time <= solver.t_final)")
    # a sample every whole period and at 0 (solver.dt = Ts), periods counted as the loop does
    samples = params.whole_periods(T, Ts) + 1
    if samples > params.MAX_SAMPLES:
        ts_opt = (f"--sample-time {params.format_exact(Ts)} s" if a.sample_time is not None
                  else f"the default sample time {Ts:g} s")
        raise errors.InputError(
            f"--t-final {params.format_exact(T)} s" + (" (the default)" if a.t_final is None
                                                      else "")
            + f" at {ts_opt}: {params.format_count(samples, True)} samples (one every controller "
            f"period), more than the cap of {params.MAX_SAMPLES:,}; give a --t-final of at most "
            f"{(params.MAX_SAMPLES - 1) * Ts:.10g} s at this sample time, or a "
            "longer --sample-time")
    tunes = a.budget > 0 and any(c not in (given or {}) for c in cont)
    if a.objective != compare.OBJECTIVE and not tunes:
        raise errors.InputError(
            f"--objective {a.objective} acts on the tuning, and this comparison tunes nothing "
            f"(--budget {a.budget}" + ("" if a.budget == 0 else ", every contender given by "
                                       "--tuned") + "); leave --objective out")
    if a.objective == "steady":     # at least one period in the training run's second half
        T_tr = compare.training(compare.base(t_final=T), "steady").solver.t_final
        if Ts > T_tr / 2:
            raise errors.InputError(
                f"--sample-time {Ts:g} s with --objective steady: the objective integrates the "
                f"second half of the {T_tr:g}-s training run, which needs a controller period "
                f"of at most {T_tr / 2:g} s")
    if a.sample_time is not None:
        T_train = compare.training(compare.base(t_final=T), a.objective).solver.t_final
        if tunes and Ts > T_train:
            raise errors.InputError(
                f"--sample-time {Ts:g} s exceeds the tuning's training run of {T_train:g} s "
                f"(--budget {a.budget}): a run needs at least one controller period; give "
                f"--sample-time {T_train:g} or less, or --budget 0")
    tol = {}
    lo, hi = params.TOL_RANGE
    for opt, v in (("rtol", a.rtol), ("atol", a.atol)):
        tol[opt] = 1e-8 if v is None else v
        if not lo <= tol[opt] <= hi:
            raise errors.InputError(f"--{opt} {tol[opt]:g}: the plant integrator's tolerance "
                                    f"must lie in [{lo:g}, {hi:g}] (solver.{opt})")
    b = compare.base(a.feedback or "output", T, Ts, tol["rtol"], tol["atol"])
    lib = loader.library(b.solver.saturation)
    if a.substeps is not None:
        if a.substeps < 1:       # an int: the parser's type
            raise errors.InputError(f"--substeps {a.substeps}: controller.substeps must be a "
                                    "whole number >= 1")
        b = b.replace(controller={"substeps": a.substeps})
    try:
        sampled.check_substeps(b.controller, lib)
    except params.ParameterError as e:
        if a.substeps is not None:
            raise errors.InputError(f"--substeps {a.substeps}: {e}") from None
        n_max = lib.entry["substeps_max"]
        raise errors.InputError(
            f"--sample-time {Ts:g} s at the comparison's {compare.SUBSTEP * 1e3:g}-ms "
            f"controller sub-steps needs controller.substeps = {b.controller.substeps}, more "
            f"than the generated step's maximum {n_max} (derive/sampled.py): give --substeps "
            f"{n_max} or fewer (sub-steps of Ts/N), or --sample-time "
            f"{n_max * compare.SUBSTEP:g} s or less") from None
    return b


def _write(a, out, b, acc, cont, scen, bnames, wall, complete):
    """Write the output set of what ``acc`` holds; (final folder, paths written)."""
    from .. import output
    rows, mc, tuned = acc.get("rows", []), acc.get("mc", []), acc.get("tuned", {})
    traces, bounds = acc.get("traces", {}), acc.get("bounds", {})
    files = {"comparison.csv": compare.csv_text(rows, compare.COLUMNS),
             "montecarlo.csv": compare.csv_text(mc, ("contender", "run", "x0", "y0", "psi0",
                                             "completed", "rms_position_tail", "converged",
                                             "solver_failures")),
             "tuned.json": json.dumps(tuned, indent=1, default=float) + "\n"}
    if bounds:
        files["boundaries.csv"] = compare.csv_text(
            [dict(boundary=k, contender=c, lost_at=("never" if v is None else float(v)))
             for k, per in bounds.items() for c, v in per.items()],
            ("boundary", "contender", "lost_at"))
    summary = {name: sum(r["converged"] for r in mc if r["contender"] == name)
               for name in cont}
    meta = cli.metadata(a, scenario=b.as_dict(), wall_time_s=wall, budget=a.budget,
                        objective=(dict(name=a.objective, what=compare.OBJECTIVES[a.objective])
                                   if any(v.get("evaluations") for v in tuned.values())
                                   else None),
                        tuning=tuned, failures=compare.failures(rows, mc, tuned),
                        unconverged_solves=compare.unconverged(rows, mc),
                        boundaries=bounds, montecarlo_converged=summary,
                        montecarlo_runs=a.n_mc, scenarios={k: compare.SCENARIOS[k][0] for k in scen})
    owns = ("comparison.csv", "montecarlo.csv", "tuned.json", "boundaries.csv")
    figs = not a.no_plot and bool(traces)
    with output.OutputSet(out, owns=owns + compare.FIGURES + (output.METADATA,)) as o:
        for name, text in files.items():
            (o.dir / name).write_text(text)
        if figs:
            compare.figures(rows, traces, cont, o.dir)
        final = o.commit(json.loads(json.dumps(meta, default=cli.jsonable)),
                         complete=complete,
                         requested={"contenders": cont, "scenarios": scen,
                                    "montecarlo_runs": a.n_mc, "boundaries": bnames},
                         completed={"tuned": list(tuned), "scenario_runs": len(rows),
                                    "montecarlo_runs": len(mc)})
    return final, sorted(final / n for n in list(files) + [output.METADATA]
                         + (list(compare.FIGURES) if figs else []))


def main(argv=None):
    return cli.module_main(configure, run, "python -m odin.commands.compare", "compare",
                           __doc__.split("\n\n")[0], argv)


if __name__ == "__main__":
    sys.exit(main())
