"""odin robustness: the command line over odin.robustness (its options and run; odin.robustness holds
what it runs, for Python users too)."""
from __future__ import annotations

import json
import math
import pathlib
import statistics
import sys
import time
import numpy as np
from .. import cli, core, errors, loader, metrics, params, sampled, scenario as scenario_mod
from .. import robustness  # noqa: E402

# `odin robustness --help` describes the command with its library module's text
__doc__ = robustness.__doc__


def _keep_rows(done, out):
    """What an interrupt leaves: the grid rows finished, in ``out``/maps.incomplete.json (the
    maps.json layout, no boundaries), or nothing."""
    from .. import output
    rows = {n: {b: [[r[0], r[1], r[2], r[3]] for r in rs] for b, rs in per.items() if rs}
            for n, per in done.items()}
    rows = {n: per for n, per in rows.items() if per}
    count = sum(len(rs) for per in rows.values() for rs in per.values())
    if not count:
        return "nothing was written: no grid row had finished"
    path = out / "maps.incomplete.json"
    try:
        output.write_text_atomic(path, json.dumps({"complete": False, "maps": rows}, indent=1))
    except OSError as e:
        return f"the {count} finished grid rows could not be written to {path} ({e})"
    return (f"the {count} grid rows finished are in {path}; the maps, their boundaries and "
            "the figures need the whole grid: run again")


def main(argv=None):
    def go(argv):
        p = cli.Parser(prog="python -m odin.commands.robustness", description=__doc__.split("\n\n")[0])
        p.add_argument("--out", type=cli.path, default=pathlib.Path("out/robustness"),
                       help="output folder of robustness.md and maps.json, created if missing "
                            "(default out/robustness)")
        p.add_argument("--figures", type=cli.path, default=pathlib.Path("docs/figures"),
                       help="folder of the robustness_*.png figures (default docs/figures)")
        p.add_argument("--quick", action="store_true", help="one seed, no bisection")
        p.add_argument("--cost", action="store_true", help="only the wall-time table")
        p.add_argument("--replot", action="store_true",
                       help="only redraw the figures from --out's maps.json")
        a = p.parse_args(argv)
        from .. import output
        if a.replot:       # reads --out: it must exist, and is not created
            given = [o for o, v in (("--quick", a.quick), ("--cost", a.cost)) if v]
            if given:
                raise errors.InputError(f"--replot with {' and '.join(given)}: --replot only "
                                        "redraws the figures of --out's maps.json and runs "
                                        "nothing; leave " + " and ".join(given) + " out")
            maps_file = a.out / "maps.json"
            try:
                js = json.loads(maps_file.read_text())
                result = {n: {b: [tuple(r) + (None,) for r in rows] for b, rows in per.items()}
                          for n, per in js["maps"].items()}
                bounds = {tuple(k.split(" ")): (tuple(v) if isinstance(v, list) else v)
                          for k, v in js["boundaries"].items()}
            except (FileNotFoundError, NotADirectoryError):
                raise errors.InputError(f"--replot: no {maps_file}; run the maps "
                                        "first") from None
            except (ValueError, KeyError, TypeError, AttributeError, UnicodeDecodeError) as e:
                raise errors.InputError(f"--replot: {maps_file} is not a maps.json of this "
                                        f"tool ({type(e).__name__}: {e}); run the maps "
                                        "again") from None
            a.figures = output.check_writable(a.figures, "--figures")
            print("wrote " + ", ".join(map(str, robustness.figures(result, bounds, a.figures))))
            return 0
        a.out = output.check_writable(a.out)   # an InputError naming --out, before any work
        a.figures = output.check_writable(a.figures, "--figures")
        a.out.mkdir(parents=True, exist_ok=True)
        if a.cost:
            text, times = robustness.cost()
            print(text)
            (a.out / "cost.md").write_text(text + "\n")
            return 0
        t0 = time.perf_counter()
        done = {}
        try:
            result, specs, seeds = robustness.maps(a.quick, into=done)
        except KeyboardInterrupt:      # Ctrl-C, SIGTERM: the finished rows kept
            raise errors.Interrupted(_keep_rows(done, a.out)) from None
        bounds = {}
        for name, per in result.items():
            _, make, seeded = specs[name]
            for bname, rows in per.items():
                mk = (lambda v, b=robustness.bases()[bname]: make(b, v))
                sd, nb = (seeds if seeded else (0,)), (0 if a.quick else 4)
                if name in robustness.FACTOR_MAPS:   # from the exact model outward, on each side
                    i1 = [r[0] for r in rows].index(1.0)
                    bounds[(name, bname)] = (robustness.boundary(rows[i1::-1], mk, sd, nb),
                                             robustness.boundary(rows[i1:], mk, sd, nb))
                else:
                    bounds[(name, bname)] = robustness.boundary(rows, mk, sd, nb)
        text = robustness.table(result, bounds)
        (a.out / "robustness.md").write_text(text + "\n")
        js = {n: {b: [[r[0], r[1], r[2], r[3]] for r in rows] for b, rows in per.items()}
              for n, per in result.items()}
        (a.out / "maps.json").write_text(json.dumps(
            {"maps": js, "boundaries": {f"{n} {b}": v for (n, b), v in bounds.items()}},
            default=str, indent=1))
        paths = robustness.figures(result, bounds, a.figures)
        print(text)
        print(f"\n{time.perf_counter() - t0:.0f} s; wrote {a.out / 'robustness.md'}, "
              f"{a.out / 'maps.json'}, " + ", ".join(map(str, paths)))
        return 0
    return errors.run(go, argv, "python -m odin.commands.robustness")


if __name__ == "__main__":
    sys.exit(main())
