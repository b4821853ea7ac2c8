"""Wall time of `python -m odin.sim` end to end with the figure against the same run with
--no-plot (issue: the figure under 1.5x the run without it).

    python bench/figure.py [-n 7] [-- extra sim options]

Both sides run as fresh processes from a temporary folder outside the clone, interleaved
(no-plot, figure, no-plot, ...) so that a load change on the machine hits both; prints each
side's median and the ratio of the medians.
"""
from __future__ import annotations

import argparse
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent


def once(cwd, out, extra, env):
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "odin.sim", "--out", str(out), *extra], cwd=cwd,
                   env=env, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("-n", type=int, default=7, help="repeats of each side (default 7)")
    p.add_argument("extra", nargs="*", help="more options for both sides (after --)")
    a = p.parse_args(argv)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT)] + [q for q in os.environ.get("PYTHONPATH", "").split(os.pathsep) if q]))
    with tempfile.TemporaryDirectory() as d:
        once(d, pathlib.Path(d) / "warm", a.extra, env)        # the compiled-C cache, page cache
        sides = {"--no-plot": [], "figure": []}
        for _ in range(a.n):
            sides["--no-plot"].append(once(d, pathlib.Path(d) / "np", [*a.extra, "--no-plot"],
                                           env))
            sides["figure"].append(once(d, pathlib.Path(d) / "fig", a.extra, env))
    med = {k: statistics.median(v) for k, v in sides.items()}
    for k, v in sides.items():
        print(f"{k:>9}: median {med[k]:.3f} s  (runs: {' '.join(f'{x:.3f}' for x in v)})")
    print(f"figure / no-plot: {med['figure'] / med['--no-plot']:.2f}x "
          f"(+{med['figure'] - med['--no-plot']:.3f} s for the figure)")


if __name__ == "__main__":
    main()
