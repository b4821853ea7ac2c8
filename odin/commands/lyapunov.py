"""odin lyapunov: the command line over odin.lyapunov (its options and run; odin.lyapunov holds
what it runs, for Python users too)."""
from __future__ import annotations

import math
import sys
import textwrap
import numpy as np
from .. import cli, core, errors, loader, params
from .. import lyapunov  # noqa: E402

# `odin lyapunov --help` describes the command with its library module's text
__doc__ = lyapunov.__doc__


def configure(p):
    """The options of `odin lyapunov` (and `odin lyapunov`)."""
    p.epilog = textwrap.fill("State feedback only (V4 is the Lyapunov function of Section 4): --feedback "
                "does not apply. Writes lyapunov.csv (one row per scale, segment and case) with its "
                "units lyapunov.units.csv, "
                "lyapunov.png (the sampled V4' against 0; unless --no-plot) and metadata.json "
                "into --out.", break_on_hyphens=False)
    cli.shared(p, "preset", "scenario", "saturation", "gain", "seed", "t_final", "dt", "rtol",
               "atol", "backend", "out", "no_plot", "no_progress")
    p.add_argument("-n", type=int, default=2000, help="points per segment and case "
                                                      "(default 2000)")
    p.add_argument("--radius", type=float, default=10.0,
                   help="radius of the disc X1e is drawn from, m (default 10)")
    for k in (1, 2, 3):
        p.add_argument(f"--rho{k}", type=float, help=f"Lyapunov weight rho{k} (default: the "
                                                     "scenario's, 1)")
    p.add_argument("--scales", default="1,0.1,0.01",
                   help="comma-separated factors applied to every sampled error, to look at "
                        "smaller neighbourhoods of the reference (default 1,0.1,0.01)")
    return p


def run(a):
    try:
        scales = [float(x) for x in a.scales.split(",")]
    except ValueError:
        raise errors.InputError(f"--scales must be numbers separated by commas: got "
                                f"{a.scales!r}") from None
    if a.n < 1:
        raise errors.InputError(f"-n must be >= 1 (points per segment and case): got {a.n}")
    if not 0 < a.radius < math.inf:
        raise errors.InputError(f"--radius must be > 0 and finite: got {a.radius:g}")
    bad = [x for x in scales if not 0 < x < math.inf]
    if bad:
        raise errors.InputError(f"--scales must be > 0 and finite: got {bad[0]:g} in "
                                f"{a.scales}")
    cli.refuse_repeats("--scales", scales, "scale", "rows", shown="{:g}".format)
    if a.radius > params.MAX_MAGNITUDE:       # V4 squares X1e: 1e300 m gave NaN rows, exit 0
        raise errors.InputError(f"--radius must be at most {params.MAX_MAGNITUDE:g} m (as "
                                f"montecarlo --radius): got {a.radius:g}")
    lyapunov.check_work(a.n, scales, figure=not a.no_plot)
    s = cli.scenario(a)
    params.validate_choices(s)          # the file's words, before state feedback is chosen
    s = s.replace(solver={"feedback": "state"})
    rho = {f"rho{k}": getattr(a, f"rho{k}") for k in (1, 2, 3)
           if getattr(a, f"rho{k}") is not None}
    s = s.replace(weights=rho)
    cli.set_by_option(a, "solver", "feedback")
    cli.set_by_option(a, "weights", *rho)
    params.validate(s)
    _check_estimates(s, scales)
    out = cli.outdir(a)
    lib = loader.library(s.solver.saturation, a.backend)
    w = s.weights
    source = f"scenario {a.scenario}" if a.scenario else f"preset {a.preset or a._base}"
    print(f"{source}, rho = ({w.rho1:g}, {w.rho2:g}, {w.rho3:g}), state feedback, "
          f"{a.n} points per row, seed {a.seed}, "
          f"X1e in a disc of {a.radius:g} m, X2e ~ N(0, 2), psi_e ~ U(-pi, pi), r_e ~ N(0, 1)")
    print(f"{'scale':>6} {'segment':8} {'case':10} {'V4dot<0':>8} {'max V4dot':>11} "
          f"{'med|X1e| fail':>14} {'med|psi_e| fail':>16}")
    from ..progress import Progress
    samples = None if a.no_plot else []   # the figure's points: kept only for the figure
    rows = []                            # every finished row: kept when interrupted
    try:
        with Progress(4 * len(scales) + 1, "lyapunov", "row", enabled=not a.no_progress) as bar:
            for sc in scales:
                lyapunov.evaluate(lib, s, a.n, a.seed, a.radius, sc, samples, bar.update, rows)
            run_ = lyapunov.along_run(lib, s)
            bar.update()
    except BaseException as e:
        if not errors.is_interrupt(e) or not rows:
            raise
        final = _write(a, out, s, rows, None, {}, complete=False)[0].parent
        raise errors.Interrupted(
            f"{len(rows)} of {4 * len(scales)} rows had finished (the run along the reference "
            f"not done); they are kept in {final / 'lyapunov.csv'} (metadata.json: complete "
            "false)") from None
    for row in rows:
        fx = row["median_X1e_norm_where_fails"]
        fp = row["median_abs_psi_e_where_fails"]
        print(f"{row['scale']:6g} {row['segment']:8} {row['case']:10} "
              f"{row['fraction_negative']:8.4f} "
              f"{row['max_V4_dot']:11.4g} {('-' if fx is None else f'{fx:.3g}'):>14} "
              f"{('-' if fp is None else f'{fp:.3g}'):>16}")
    print(f"along the run of the {source} ({run_['samples']} samples): V4' < 0 at "
          f"{run_['fraction_negative']:.4f} of them, last V4' > 0 at t = "
          f"{run_['last_time_positive']} s, max V4' = {run_['max_V4_dot']:.4g}")
    figures = {}
    if not a.no_plot:
        from .. import plots
        figures["lyapunov.png"] = plots.lyapunov_figure(
            samples, f"odin lyapunov, {source}, rho = ({w.rho1:g}, {w.rho2:g}, {w.rho3:g}): "
                     f"{a.n} points per row, seed {a.seed}")
    written = _write(a, out, s, rows, run_, figures)
    print("wrote " + ", ".join(map(str, written)))
    return 0


def _write(a, out, s, rows, run_, figures, complete=True):
    """lyapunov.csv, its units, the figures and metadata.json into --out; the paths. An
    interrupted command writes the rows it finished with complete false (no figure)."""
    from .. import output
    keys = list(rows[0])
    table = ",".join(keys) + "\n" + "".join(
        ",".join("" if r[k] is None else str(r[k]) for k in keys) + "\n" for r in rows)
    return cli.write_outputs(a, out, {"lyapunov.csv": table,
                                      "lyapunov.units.csv": output.units_text(keys)},
                             figures=figures, columns=output.column_info(keys),
                             owns=("lyapunov.png",), scenario=s.as_dict(), rows=rows,
                             along_run=run_, complete=complete)


def _check_estimates(s, scales):
    """The estimates the rows place must be ones the estimators reach: strictly inside the
    bounds (8). ParameterError (exit 2) naming the load or the scale otherwise."""
    bad = lyapunov.loads_outside_bounds(s)
    if bad:
        raise params.ParameterError(
            f"{'; '.join(bad)}: the rows tau~ = 0 place every estimate at its true load, and "
            "the estimates lie strictly inside their bounds (8) (tau_hat = centre + half-width "
            "sigma, |sigma| < 1), so no such state exists; odin lyapunov needs the true loads "
            "strictly inside the bounds")
    limit, comp = lyapunov.scale_limit(s)
    over = [x for x in scales if x >= limit]
    if over:
        raise params.ParameterError(
            f"--scales {over[0]:g}: the rows tau~ != 0 place the estimates at true + scale "
            f"(u - true), u uniform over {lyapunov.DRAWN[0]:g}..{lyapunov.DRAWN[1]:g} of the "
            f"bounds; beyond scale {limit:.6g} tau_hat_{comp} leaves its bounds "
            f"(bounds.tau_{comp}_min, bounds.tau_{comp}_max), where no estimator state puts "
            f"it: every scale must be below {limit:.6g}")


def main(argv=None):
    return cli.module_main(configure, run, "python -m odin.commands.lyapunov", "lyapunov",
                           __doc__.split("\n\n")[0] + " State feedback (Section 4).", argv)


if __name__ == "__main__":
    sys.exit(main())
