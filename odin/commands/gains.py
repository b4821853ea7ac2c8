"""odin gains: the command line over odin.gains (its options and run; odin.gains holds
what it runs, for Python users too)."""
from __future__ import annotations

import math
import pathlib
import sys
import warnings
import casadi as ca
import numpy as np
from .. import cli, core, errors, loader, lyapunov, output, params, scenario as scenario_mod
from .. import gains  # noqa: E402

# `odin gains --help` describes the command with its library module's text
__doc__ = gains.__doc__


def configure(p):
    """`odin gains check|tune|table` (and `odin gains ...`)."""
    sub = p.add_subparsers(dest="gains_cmd", metavar="{check,tune,table}")
    sp = sub.add_parser("check", help="admissibility and local convergence of a gain set",
                        description="conditions (10), (47), eps0 of (48), the bound (41), "
                                    "r_d^max and the local convergence (eigenvalues on the "
                                    "line, Floquet multipliers on the circle); exit 1 when a "
                                    "condition fails")
    sp.set_defaults(_command="gains-check", _prog=f"{p.prog} check", _run=run_check)
    cli.shared(sp, "preset", "scenario", "feedback", "saturation", "gain", "backend", "out",
               "no_plot")
    t = sub.add_parser("tune", help="find gains that minimize int (||X1e||^2 + psi_e^2) dt",
                       description="minimize the objective with IPOPT (exact sensitivities "
                                   "through CVODES) over K1 = k1 I, K2 = k2 I, k3, k4; writes "
                                   "tuned.toml and metadata.json into --out, and with --save "
                                   "FILE also the scenario file FILE; refuses (exit 1) a "
                                   "result worse than its start")
    t.set_defaults(_command="gains-tune", _prog=f"{p.prog} tune", _run=run_tune)
    cli.shared(t, "preset", "scenario", "feedback", "saturation", "gain", "t_final", "dt", "rtol",
               "atol", "out", "no_plot", base="fast",
               base_note=" (the start of the search: the paper's gains are far from any "
                         "optimum)")
    t.add_argument("--tau-u-max", type=float, default=2500.0, metavar="N",
                   help="actuator limit |tau_u| <= this at every sample, N (default 2500)")
    t.add_argument("--tau-r-max", type=float, default=100.0, metavar="NM",
                   help="actuator limit |tau_r| <= this at every sample, N m (default 100)")
    t.add_argument("--varpi0", type=float, default=50.0, metavar="N",
                   help="margin kept in (47): lhs <= |tau_ud| - varpi0, N (default 50)")
    t.add_argument("--max-iter", type=int, default=60, help="IPOPT iterations (default 60)")
    t.add_argument("--objective", choices=sorted(gains.OBJECTIVES), default="itse",
                   help="; ".join(f"{k}: {v}" for k, v in gains.OBJECTIVES.items())
                   + " (default itse: the weight t penalizes slow tails)")
    t.add_argument("--save", type=cli.path, metavar="FILE",
                   help="also write the tuned scenario to FILE, replacing it if it exists "
                        "(`make tune` uses --save scenarios/tuned.toml)")
    t.add_argument("--verbose", action="store_true", help="show IPOPT's own output")
    tb = sub.add_parser("table", help="measure and print the comparison table of gain sets (docs/gains.md)",
                        description="slowest time constants, time to 1e-3, peak controls and "
                                    "the tuning objectives for presets and scenario files "
                                    "(output feedback, 60 s unless a file says otherwise)")
    tb.set_defaults(_command="gains-table", _prog=f"{p.prog} table", _run=run_table)
    tb.add_argument("items", nargs="+", metavar="PRESET_OR_FILE",
                    help=f"a preset ({', '.join(sorted(params.PRESETS))}), a scenario file or "
                         "the name of a shipped scenario")
    cli.shared(tb, "out")
    p.set_defaults(_run=run)
    return p


def run(args):
    """`odin gains` without a subcommand: its help."""
    raise errors.InputError(f"{args._prog}: choose a subcommand: check, tune or table (see "
                            f"{args._prog} --help)")


def run_check(args):
    s = cli.scenario(args)
    lib = loader.library(s.solver.saturation, args.backend)
    out = cli.outdir(args)
    ok, report = _checked(s, lib)   # gains.check refuses a NaN first (validate_numbers)
    figures = {}
    if not args.no_plot and "modes" in report:   # (no modes: a condition failed first)
        from .. import plots
        figures["gains_check.png"] = plots.gains_check_figure(
            report["modes"], plots.title(s, cli.source(args)))
    written = cli.write_outputs(args, out, figures=figures, owns=("gains_check.png",),
                                scenario=s.as_dict(), admissible=ok, report=_plain(report))
    print("wrote " + ", ".join(map(str, written)))
    if not ok:   # the failed condition is printed with its numbers above
        return 1
    try:
        params.validate(s)
    except params.ParameterError as e:   # after the report: the gain set fails, exit 1
        raise errors.RunError(str(e)) from None
    return 0


def _plain(v):
    """A report as JSON-able values (complex numbers as [re, im])."""
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, complex):
        return [v.real, v.imag]
    if isinstance(v, np.generic):
        return v.item()
    return v


def run_tune(args):
    s = cli.scenario(args)
    # before minutes of tuning: the arguments, and (47) satisfiable with the margin
    gains.check_tune(s, args.tau_u_max, args.tau_r_max, args.varpi0, args.max_iter,
                     args.objective, option=lambda name: "--" + name.replace("_", "-"))
    out = cli.outdir(args)         # both checked before minutes of tuning
    if args.save is not None:
        output.check_file_writable(args.save, "--save")
    history = []   # (iteration, objective): the figure's cost panel
    last = []      # the last iterate (k1, k2, k3, k4), for a tuning that is stopped

    def iteration(k, f, z):   # the progress of the tuning: one line per IPOPT iteration
        history.append((k, f))
        last[:] = [float(v) for v in z]
        print(f"iteration {k:3d} of at most {args.max_iter}: objective {f:.6g}, k1 = "
              f"{z[0]:.4g}, k2 = {z[1]:.4g}, k3 = {z[2]:.4g}, k4 = {z[3]:.4g}", flush=True)
    try:
        tuned, stats = gains.tune(s, args.tau_u_max, args.tau_r_max, args.varpi0,
                            max_iter=args.max_iter, objective=args.objective,
                            verbose=args.verbose, progress=iteration)
    except RuntimeError as e:
        errors.reraise_if_interrupted(e)
        raise
    if errors.interrupted():      # IPOPT stops on Ctrl-C and returns: not a tuned result
        kept = f"{out} and {args.save} are" if args.save is not None else f"{out} is"
        where = ""
        if history and last:     # what the iterations found is not lost with the stop
            k1, k2, k3, k4 = last
            where = (f"; after {history[-1][0]} iterations (objective {history[0][1]:.6g} -> "
                     f"{history[-1][1]:.6g}) the last iterate, not an optimum and not checked "
                     f"against (47) or the limits, is --gain k11={k1!r} --gain k12={k1!r} "
                     f"--gain k21={k2!r} --gain k22={k2!r} --gain k3={k3!r} --gain k4={k4!r} "
                     "(odin gains check it)")
        raise errors.Interrupted(f"tuning stopped; nothing was written, {kept} "
                                 f"unchanged{where}")
    g = tuned.gains
    j0, j1 = stats["objective_start"], stats["objective"]
    print(f"IPOPT: {stats['status']} after {stats['iterations']} iterations; objective "
          f"{gains.OBJECTIVES[args.objective]}: {j0:.6g} -> {j1:.6g}")
    if not j1 < j0:
        raise errors.RunError(
            f"tuning did not improve the objective {gains.OBJECTIVES[args.objective]}: {j0:.6g} at "
            f"the start, {j1:.6g} at the result (IPOPT: {stats['status']}); nothing written. "
            "Try another start (--preset, --scenario) or more iterations (--max-iter)")
    params.validate(tuned)
    if lyapunov.why_undefined(tuned) is None:     # (47) holds; the loop must also converge
        grows = [seg for seg, m in gains.local_modes(loader.library(tuned.solver.saturation),
                                                     tuned).items()
                 if m is not None and not m["rate"] > 0]
        if grows:
            raise errors.RunError(
                f"the tuned gains satisfy (47) but the loop linearized on the "
                f"{' and the '.join(grows)} diverges (odin gains check says how); nothing "
                "written. Try another start (--preset, --scenario)")
    print(f"gains: K1 = {g.k11:.6g} I, K2 = {g.k21:.6g} I, k3 = {g.k3:.6g}, k4 = {g.k4:.6g} "
          f"(factor {j0 / j1:.3g})")
    r = core.simulate(tuned)
    peak = np.abs(r.diag["tau"]).max(axis=0)
    print(f"peak |tau_u| = {peak[0]:.6g} N (limit {args.tau_u_max:g}), peak |tau_r| = "
          f"{peak[1]:.6g} N m (limit {args.tau_r_max:g})")
    head = (f"# Gains tuned by `odin gains tune --objective {args.objective}` (IPOPT, "
            f"{stats['status']}):\n# minimize {gains.OBJECTIVES[args.objective]} subject to (47) "
            f"with varpi0 = {args.varpi0:g} N,\n"
            f"# |tau_u| <= {args.tau_u_max:g} N, |tau_r| <= {args.tau_r_max:g} N m at every "
            "sample.\n")
    text = head + scenario_mod.to_toml(tuned, "paper")
    figures = {}
    if not args.no_plot:
        from .. import plots
        figures["gains_tune.png"] = plots.gains_tune_figure(
            core.simulate(s), r, history, gains.OBJECTIVES[args.objective],
            f"odin gains tune from {cli.source(args)}: {gains.OBJECTIVES[args.objective]} "
            f"{j0:.4g} -> {j1:.4g}")
    written = cli.write_outputs(args, out, {"tuned.toml": text}, figures=figures,
                                owns=("gains_tune.png",), scenario_start=s.as_dict(),
                                scenario=tuned.as_dict(), ipopt=_plain(stats),
                                peak_tau=peak.tolist())
    if args.save is not None:
        output.write_text_atomic(args.save, text)
        written.append(args.save)
    print("wrote " + ", ".join(map(str, written)))
    return 0


def run_table(args):
    out = cli.outdir(args)
    rows = _table(args.items)
    written = cli.write_outputs(args, out, rows=rows)
    print("wrote " + ", ".join(map(str, written)))
    return 0


def _time_constant(tau):
    """A time constant (s) for the table: a mode that grows (tau < 0) says so, a segment the
    reference never has (NaN: tau_rd is 0 at the end, no circle) too."""
    if math.isnan(tau):
        return "no such segment"
    return f"{tau:.4g}" if not tau < 0 else f"diverges (grows by e in {-tau:.4g} s)"


def main(argv=None):
    return cli.module_main(configure, run, "python -m odin.commands.gains", "gains",
                           __doc__.split("\n\n")[0], argv)


def _checked(s, lib=None):
    """check(s), with a numerical failure of the linearization reported as a failed run."""
    try:
        return gains.check(s, lib)
    except gains.AnalysisError:          # its own message: what failed and what to do
        raise
    except (RuntimeError, ArithmeticError) as e:
        errors.reraise_if_interrupted(e)
        raise errors.RunError(f"the local convergence analysis failed numerically for these "
                              f"parameters ({type(e).__name__}: {str(e).splitlines()[0][:160]}); "
                              "they are far from the design's range: check the scenario") from e


def _table(items):
    scen = [_table_item(item) for item in items]
    dropped = [(item, _not_run(item, s)) for item, s in zip(items, scen)]
    for item, s in zip(items, scen):   # every item is checked before the first (slow) row
        try:
            params.validate(s)
        except params.ParameterError as e:
            raise params.ParameterError(f"PRESET_OR_FILE {item}: {e}") from None
    print("| gains | slowest time constant, line (s) | circle (s) | all errors < 1e-3 from (s) "
          "| peak \\|tau_u\\| (N) | peak \\|tau_r\\| (N m) | int(‖X1e‖² + ψ_e²) dt "
          "| int t(‖X1e‖² + ψ_e²) dt |")
    print("|---|---|---|---|---|---|---|---|")
    rows, notes = [], []
    for item, s in zip(items, scen):
        with warnings.catch_warnings():   # validate above warned once per item; the runs
            warnings.simplefilter("ignore", params.LoadOutsideBoundsWarning)   # would again
            row = gains.table_row(s)
            row["objective_ise"] = gains.objective_value(loader.library(s.solver.saturation),
                                                         s, "ise")
        t3 = "never within the run" if row["t_1e-3"] is None else f"{row['t_1e-3']:g}"
        tl, tc = (("not defined",) * 2 if row["time_constants_not_defined"] else
                  (_time_constant(row["tau_line"]), _time_constant(row["tau_circle"])))
        print(f"| {item} | {tl} | {tc} | {t3} | "
              f"{row['peak_tau_u']:.5g} | {row['peak_tau_r']:.4g} | {row['objective_ise']:.5g} "
              f"| {row['objective']:.5g} |", flush=True)
        if row["time_constants_not_defined"]:
            notes.append(f"{item}: time constants not defined: "
                         f"{row['time_constants_not_defined']}")
        rows.append({"item": item, **row})
    for item, parts in dropped:
        if not parts:
            continue
        draws = [p.startswith("[draws]") for p in parts]
        who = []
        if not all(draws):
            who.append(f"odin sim --scenario {item} runs the scenario whole")
        if any(draws):
            who.append(f"odin montecarlo --scenario {item} draws its [draws]")
        notes.append(f"{item}: not run by the table, which measures the gains on the "
                     f"continuous loop along [reference]: {', '.join(parts)} "
                     f"({'; '.join(who)})")
    for note in notes:   # after the table, which stays one block
        print(f"note: {note}")
    return rows


def _not_run(item, s):
    """What of the scenario of ``item`` gains.table_row does not run (it simulates the
    continuous loop of s): its [mission], its [draws], its sample time, its departure
    tables."""
    parts = []
    if item not in params.PRESETS:
        from .. import mission
        path = cli.scenario_path(item)
        if mission.load_scenario(path)[1] is not None:
            parts.append("[mission]")
        if scenario_mod.load_draws(path):
            parts.append("[draws] (odin montecarlo's ranges)")
    if s.controller.sample_time is not None:
        parts.append(f"controller.sample_time ({s.controller.sample_time:g} s)")
    active = params.departures_active(s)
    if active:
        parts.append("departures (" + ", ".join(f"[{t}]" for t in active) + ")")
    return parts


def _table_item(item):
    """The scenario of one PRESET_OR_FILE of `gains table`: a preset, a scenario file or a
    shipped scenario; a ScenarioFileError naming the positional argument otherwise."""
    if item in params.PRESETS:
        return params.PRESETS[item]()
    try:
        path = cli.scenario_path(item)
    except scenario_mod.ScenarioFileError as e:
        # cli.scenario_path words its message for --scenario: name the positional argument
        msg = str(e)
        prefix = next((p for p in (f"--scenario {item}: ", "--scenario: ")
                       if msg.startswith(p)), "")
        rest = msg[len(prefix):]
        shown = item if item.strip() else repr(item)
        raise scenario_mod.ScenarioFileError(
            f"PRESET_OR_FILE {shown}: not a preset ({', '.join(sorted(params.PRESETS))}), and "
            f"as a file: {rest}") from None
    return scenario_mod.load(path)


if __name__ == "__main__":
    sys.exit(main())
