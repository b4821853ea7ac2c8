"""Wall time of `python -m odin.sim` end to end with the figure against the same run with
--no-plot (issue: the figure under 1.5x the run without it).

    python bench/figure.py [-n 7] [--cli] [-- extra sim options]

Both sides run as fresh processes from a temporary folder outside the clone, on this
checkout's odin, interleaved (no-plot, figure, no-plot, ...) so that a load change on the
machine hits both; prints each side's median and the ratio of the medians (`python -m
odin.sim`; with --cli `python -m odin sim`, the console script's path; both draw in a process
forked at their start). Then where the figure's time goes: the phases of what the figure's
process does (odin.render), each timed in a fresh interpreter (medians of the same number of
repeats): importing NumPy and matplotlib, building the figure (odin.plots.draw), drawing it
and writing the PNG (odin.plots.save), the PNG encoding alone. bench/run.py (make bench) uses
``end_to_end`` for its table.
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import pickle
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent

# the phases of the figure's process, in a fresh interpreter; argv: figure_data pickle, stem
PHASES = r"""
import json, pickle, sys, time
t0 = time.perf_counter()
import numpy
t1 = time.perf_counter()
from odin import plots
t2 = time.perf_counter()
data = pickle.load(open(sys.argv[1], "rb"))
fig = plots.draw(data)
t3 = time.perf_counter()
plots.save(fig, sys.argv[2])
t4 = time.perf_counter()
from PIL import Image
Image.fromarray(numpy.asarray(fig.canvas.buffer_rgba())).save(sys.argv[2] + "-again.png",
                                                               **plots.PNG)
t5 = time.perf_counter()
print(json.dumps({"import NumPy": t1 - t0, "import matplotlib (odin.plots)": t2 - t1,
                  "build (odin.plots.draw)": t3 - t2, "draw + PNG (odin.plots.save)": t4 - t3,
                  "  of which PNG encoding": t5 - t4}))
"""


def checkout_env():
    """The environment that runs this checkout's odin, whatever is installed."""
    return dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT)] + [q for q in os.environ.get("PYTHONPATH", "").split(os.pathsep) if q]))


def once(cwd, out, extra, env, entry=("odin.sim",)):
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", *entry, "--out", str(out), *extra], cwd=cwd,
                   env=env, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def end_to_end(n, entries=(("odin.sim",),), extra=(), folder=None):
    """{entry: {"--no-plot": [s, ...], "figure": [s, ...]}}: n interleaved rounds (each runs
    every entry without and with the figure, in turn) after one warm-up run of each, which
    fills the compile cache and matplotlib's font cache."""
    env = checkout_env()
    with tempfile.TemporaryDirectory() as d:
        d = pathlib.Path(folder or d)
        sides = (("--no-plot", ["--no-plot"]), ("figure", []))
        for e in entries:
            for _, opt in sides:
                once(d, d / "warm", [*extra, *opt], env, e)
        times = {e: {k: [] for k, _ in sides} for e in entries}
        for _ in range(n):
            for e in entries:
                for k, opt in sides:
                    times[e][k].append(once(d, d / k.strip("-"), [*extra, *opt], env, e))
    return times


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("-n", type=int, default=7, help="repeats of each side (default 7)")
    p.add_argument("--cli", action="store_true",
                   help="time `python -m odin sim` instead of `python -m odin.sim`")
    p.add_argument("extra", nargs="*", help="more options for both sides (after --)")
    a = p.parse_args(argv)
    entry = ("odin", "sim") if a.cli else ("odin.sim",)
    print(f"python -m {' '.join(entry)}")
    sides = end_to_end(a.n, (entry,), a.extra)[entry]
    med = {k: statistics.median(v) for k, v in sides.items()}
    for k, v in sides.items():
        print(f"{k:>9}: median {med[k]:.3f} s  (runs: {' '.join(f'{x:.3f}' for x in v)})")
    print(f"figure / no-plot: {med['figure'] / med['--no-plot']:.2f}x "
          f"(+{med['figure'] - med['--no-plot']:.3f} s for the figure)")
    with tempfile.TemporaryDirectory() as d:
        phases(pathlib.Path(d), a.n, checkout_env())


def phases(d, n, env):
    sys.path.insert(0, str(ROOT))
    from odin import params, render, sampled
    s = params.paper()
    r = sampled.run(s)
    (d / "data.pkl").write_bytes(pickle.dumps(render.figure_data(r, render.title(s))))
    runs = [json.loads(subprocess.run([sys.executable, "-c", PHASES, str(d / "data.pkl"),
                                       str(d / "phase")], env=env, check=True,
                                      capture_output=True, text=True).stdout)
            for _ in range(n)]
    print("the figure's process, fresh interpreter (medians):")
    for k in runs[0]:
        print(f"  {k:<32} {statistics.median(x[k] for x in runs):.3f} s")


if __name__ == "__main__":
    main()
