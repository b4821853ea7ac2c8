"""python -m odin.sim: simulate the ODIN closed loop; by default the paper's Section 6 run.

Writes timeseries.npz, timeseries.csv, metadata.json and fig2.png/.pdf into the output folder
and prints a summary. See README.md for every saved array and column.
"""
from __future__ import annotations

import argparse
import pathlib
import sys
import time

import numpy as np

from . import core, loader, output, params, scenario as scenario_mod


FEEDBACK_ALIASES = {"of": "of", "output": "of", "sf": "sf", "state": "sf"}


def build_parser():
    p = argparse.ArgumentParser(
        prog="python -m odin.sim",
        description="Simulate the inverse optimal tracking controller of the ODIN (paper, "
                    "Sections 4-6). With no options: the Section 6 experiment, output feedback, "
                    "the paper's gains, 60 s.",
        epilog="Command-line options override the preset and the scenario file, in that order.")
    p.add_argument("--preset", choices=sorted(params.PRESETS), default=None,
                   help="starting parameter set: 'paper' (Section 6 as printed, default) or "
                        "'fast' (K2 = 600 I, satisfies (47), errors < 1e-3 within 60 s)")
    p.add_argument("--scenario", metavar="FILE", type=pathlib.Path,
                   help="TOML scenario file setting any parameter (see scenarios/section6.toml)")
    p.add_argument("--feedback", choices=sorted(FEEDBACK_ALIASES),
                   help="'output' (or 'of'): output feedback, only eta measured (Section 5, "
                        "default); 'state' (or 'sf'): state feedback (Section 4)")
    p.add_argument("--plant", choices=params.PLANTS,
                   help="'reduced': model (7) with the constant loads [loads] (default); 'full': "
                        "model (1) with ocean current, wind and waves [environment]")
    p.add_argument("--sigma", help="saturation function of Definition 3.1, one of the folders "
                                   "of generated/ (default tanh)")
    p.add_argument("--observer-init", choices=params.OBSERVER_INIT,
                   help="initial observer state xi(0): 'centre' puts every estimate at the "
                        "centre of its bounds (default); 'zero' takes xi(0) = 0")
    p.add_argument("--t-final", type=float, metavar="S", help="duration in s (default 60)")
    p.add_argument("--dt", type=float, metavar="S", help="output sample period in s "
                                                         "(default 0.05)")
    p.add_argument("--rtol", type=float, help="CVODES relative tolerance (default 1e-10)")
    p.add_argument("--atol", type=float, help="CVODES absolute tolerance (default 1e-10)")
    p.add_argument("--backend", choices=("auto", "compiled", "serialized"), default="auto",
                   help="'compiled' generated C (needs a C compiler), 'serialized' CasADi "
                        "virtual machine, 'auto' compiled when a compiler exists (default)")
    p.add_argument("--out", type=pathlib.Path, default=pathlib.Path("out/sim"),
                   help="output folder (default out/sim)")
    p.add_argument("--no-plot", action="store_true", help="skip the figure")
    return p


def scenario_from_args(args):
    if args.scenario is not None:
        s = scenario_mod.load(args.scenario)
        if args.preset is not None:
            raise SystemExit("error: give either --preset or --scenario (a scenario file "
                             "names its preset itself)")
    else:
        s = params.PRESETS[args.preset or "paper"]()
    feedback = FEEDBACK_ALIASES[args.feedback] if args.feedback else None
    solver = {k: v for k, v in (("feedback", feedback), ("sigma", args.sigma), ("plant", args.plant),
                                ("t_final", args.t_final), ("dt", args.dt),
                                ("rtol", args.rtol), ("atol", args.atol)) if v is not None}
    changes = {"solver": solver}
    if args.observer_init is not None:
        changes["initial"] = {"observer_init": args.observer_init}
    return s.replace(**changes)


def summary(result, wall):
    r, s = result, result.scenario
    lines = [f"feedback {s.solver.feedback}, sigma {s.solver.sigma}, "
             f"t = 0..{r.t[-1]:g} s, {len(r.t)} samples, wall time {wall:.3f} s"]
    e = r.diag["errors"]
    lines.append("final tracking errors: " + ", ".join(
        f"{n} = {v:+.3e}" for n, v in zip(r.diag_names["errors"], e[-1])))
    big = np.abs(e).max(axis=1)
    above = np.nonzero(~(big < 1e-3))[0]     # NaN counts as above: never "converged"
    lines.append("all tracking errors < 1e-3 from t = "
                 + (f"{r.t[above[-1] + 1]:g} s" if len(above) and above[-1] + 1 < len(r.t)
                    else ("0 s" if not len(above) else "never within the run")))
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
    above = np.nonzero(~(obs < 1e-4))[0]
    lines.append("observer errors (X2~, r~, tau~) < 1e-4 from t = "
                 + (f"{r.t[above[-1] + 1]:g} s" if len(above) and above[-1] + 1 < len(r.t)
                    else ("0 s" if not len(above) else "never within the run")))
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
    tau = r.diag["tau"]
    lines.append(f"peak |tau_u| = {np.abs(tau[:, 0]).max():.6g} N, "
                 f"peak |tau_r| = {np.abs(tau[:, 1]).max():.6g} N m")
    return "\n".join(lines)


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        s = scenario_from_args(args)
        params.validate(s)
    except (params.ParameterError, scenario_mod.ScenarioFileError, ValueError,
            FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    # --out is checked before any work; the files appear there only when all are complete
    with output.OutputSet(args.out, owns=output.SIM_FILES) as o:
        try:
            lib = loader.library(s.solver.sigma, args.backend)
        except (ValueError, FileNotFoundError) as e:   # --sigma not generated, no generated/
            print(f"error: {e}", file=sys.stderr)
            return 2
        t0 = time.perf_counter()
        failed = None
        try:
            result = core.simulate(s, lib, validate=False)
        except core.SimulationError as e:
            failed, result = e, e.result
        wall = time.perf_counter() - t0
        names = [p.name for p in output.write_files(result, o.dir)]
        if not args.no_plot:
            from . import plots
            names += [pathlib.Path(p).name
                      for p in plots.save(plots.fig2(result, _title(s)), o.dir / "fig2")]
        requested, completed = output.run_progress(result)
        final = o.commit(output.metadata(result, wall, lib), result.complete, requested,
                         completed)
    print(summary(result, wall))
    print("wrote " + ", ".join(str(final / n) for n in names + [output.METADATA]))
    if failed is not None:
        where = ("" if final == args.out else
                 f"; the samples computed are kept in {final} (marked incomplete), the "
                 f"complete previous results in {args.out} are unchanged")
        print(f"error: {failed}{where}", file=sys.stderr)
        return 1
    return 0


def _title(s):
    fb = "output feedback (Section 5)" if s.solver.feedback == "of" else \
        "state feedback (Section 4)"
    g = s.gains
    return (f"ODIN, {fb}; K1 = {g.k11:g} I, K2 = {g.k21:g} I, k3 = {g.k3:g}, k4 = {g.k4:g}, "
            f"beta = {g.beta_u1:g}, observer init {s.initial.observer_init}")


if __name__ == "__main__":
    from .errors import run
    sys.exit(run(main, prog="python -m odin.sim"))
