"""Progress of the long commands (odin montecarlo, odin gains tune, odin lyapunov): tqdm's bar
on a terminal; written to anything else (a log file, a pipe) one plain line per 10 %, so a log
holds no carriage-return frames and the 100 % line once.

    with progress.Progress(total=1000, desc="montecarlo", unit="run") as bar:
        for ...:
            bar.update(n)

``enabled=False`` (--no-progress) prints nothing.
"""
from __future__ import annotations

import sys
import time


class Progress:
    """``total`` units of work, reported on ``file`` (default stderr)."""

    def __init__(self, total, desc, unit, enabled=True, file=None, step=10):
        self.total, self.desc, self.unit = int(total), desc, unit
        self.file = file if file is not None else sys.stderr
        self.enabled = enabled and self.total > 0 and self.file is not None
        self.done, self.step, self.next_pct = 0, step, step
        self.t0 = time.perf_counter()
        self.bar = None
        if self.enabled and _is_terminal(self.file):
            from tqdm import tqdm
            self.bar = tqdm(total=self.total, desc=desc, unit=unit, file=self.file)

    def update(self, n=1):
        self.done += n
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.update(n)
            return
        pct = 100.0 * self.done / self.total
        if pct + 1e-9 >= self.next_pct:
            shown = min(100, int(pct // self.step) * self.step)
            self._line(shown)
            self.next_pct = shown + self.step

    def _line(self, pct):
        wall = time.perf_counter() - self.t0
        try:
            print(f"{self.desc}: {pct:3d} % ({self.done}/{self.total} {self.unit}s, "
                  f"{wall:.1f} s)", file=self.file, flush=True)
        except (OSError, ValueError):   # the log went away: the work goes on
            self.enabled = False

    def close(self):
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def _is_terminal(f):
    try:
        return f.isatty()
    except (AttributeError, ValueError, OSError):
        return False
