"""Fig. 2 drawn in a process of its own, started before the run, so that importing matplotlib
(about 0.3 s, more than the whole run without the figure) overlaps the main process's own
imports, simulation and writing (2 cores).

    render.start_early(sys.argv[1:])           # top of python -m odin.sim: forks at once
    ...                                        # imports, simulation; the process imports
    r = render.take()                          # matplotlib meanwhile
    paths = r.draw(render.figure_data(result, title), stem, pdf=False)   # waits for it

python -m odin.sim and the `odin` console script (odin.console, for `odin sim`) fork it
(``Renderer``) after importing NumPy, before CasADi: the copy has NumPy already. Started
later, once the runtime is imported, a process gains nothing over drawing in place (measured):
a run without one draws in place (``draw_here``), as does odin.sim when the process could not
be started, gave no answer within DRAW_TIMEOUT or died.

The main process sends ``figure_data`` (plain arrays, numbers and strings) through a pipe; the
process draws it with ``odin.plots.draw`` and saves stem.png (and stem.pdf) into the staging
folder of the output set, so that files still land only by ``odin.output.OutputSet.commit``.
What fails in the process is raised in the main one: an OSError as the same OSError (errno,
file name), a missing matplotlib as ``errors.RunError`` (as from ``draw_here``), anything else
as ``RenderError`` with the process's traceback attached. No process is left behind: ``draw``
and ``close`` end and reap it (also on Ctrl-C, which the process itself ignores: the main
process reports it), an unused one is ended at exit, and one whose main process died ends by
itself when its request pipe closes.

This module imports nothing but the standard library at the top: starting the process must
not wait for NumPy.
"""
from __future__ import annotations

import atexit
import os
import pathlib
import pickle
import signal
import subprocess
import sys
import tempfile
import threading

from . import errors

# the process: the folder holding this odin package first on sys.path, then serve()
_BOOT = ("import sys; sys.path.insert(0, sys.argv[1]); from odin import render; "
         "render.serve()")
_LIVE = set()
_EARLY = []


# seconds the figure's process may take to answer (it needs about one); beyond, it is ended
# and the figure drawn in the main process (a process that hangs must not hang the run)
DRAW_TIMEOUT = 120.0


class RenderTimeout(RuntimeError):
    """The figure's process did not answer within DRAW_TIMEOUT (it was ended)."""


class RenderError(RuntimeError):
    """The figure's process failed for a reason that is not an OSError or a missing package
    (a defect: the boundary reports it with the process's traceback)."""


class RenderDied(RenderError):
    """The figure's process ended without an answer (killed: out of memory, a signal);
    odin.sim then draws the figure in place."""


def title(s, source=None):
    """One line for the figure: where the parameters come from, feedback, plant, sigma, gains."""
    fb = "output feedback (Section 5)" if s.solver.feedback == "of" else \
        "state feedback (Section 4)"
    g = s.gains
    return (f"ODIN, {source + ', ' if source else ''}{fb}, {s.solver.plant} plant, "
            f"σ = {s.solver.sigma}; K₁ = {g.k11:g} I, K₂ = {g.k21:g} I, "
            f"k₃ = {g.k3:g}, k₄ = {g.k4:g}, β = {g.beta_u1:g}; observer init "
            f"{s.initial.observer_init}")


def figure_data(result, title_=None, north_east=False):
    """Everything Fig. 2 draws, as plain arrays, numbers and strings (picklable, no odin
    types): the time t (s), the path (m), the tracking errors (m, rad), the observer errors
    (m/s, rad/s), the estimates with their bounds (8) and true values (N, N m), the controls
    (40)/(65), the cost integrand W (72) when the run carries it (else the largest tracking
    error), the title and the path orientation."""
    import numpy as np
    r, s = result, result.scenario
    b, L = s.bounds, s.true_loads()
    d = {"t": r.t, "title": title_ or "ODIN closed loop", "north_east": bool(north_east),
         "feedback": s.solver.feedback,
         "x": r.state("x"), "y": r.state("y"), "x_d": r.state("x_d"), "y_d": r.state("y_d"),
         "psi_err": r.state("psi") - r.state("psi_d"), "psi_e": r.series("errors", "psi_e"),
         "tau_u": r.series("tau", "tau_u"), "tau_r": r.series("tau", "tau_r")}
    for n in ("X2_tilde1", "X2_tilde2", "r_tilde"):
        d[n] = r.series("state_tilde", n)
    for comp in ("Eu", "Ev", "Er"):
        d[f"tau_hat_{comp}"] = r.series("tau_hat", f"tau_hat_{comp}")
        d[f"tau_{comp}"] = float(getattr(L, f"tau_{comp}"))
        d[f"tau_{comp}_min"] = float(getattr(b, f"tau_{comp}_min"))
        d[f"tau_{comp}_max"] = float(getattr(b, f"tau_{comp}_max"))
    if "cost" in r.diag:
        d["W"] = r.series("cost", "W")
    else:
        d["max_error"] = np.abs(r.diag["errors"]).max(axis=1)
    held = getattr(r, "tau_held", None)
    if held is not None:   # a sampled-data run: what was commanded and what the plant got
        cmd = getattr(r, "tau_cmd", None)
        plant = getattr(r, "plant_input", None)
        cmd = held if cmd is None else cmd
        plant = held if plant is None else plant
        act = s.actuators
        for k, a in enumerate("ur"):
            d[f"tau_{a}_cmd"], d[f"tau_{a}_plant"] = cmd[:, k], plant[:, k]
            d[f"tau_{a}_max"] = float(getattr(act, f"tau_{a}_max"))
        at = getattr(r, "at_limit", None)
        if at is not None:
            d["at_limit_u"], d["at_limit_r"] = at[:, 0], at[:, 1]
        from .output import active_departures
        dep = active_departures(s)
        if dep:
            d["departures"] = "departures: " + ", ".join(f"{k} = {v:g}" if isinstance(v, float)
                                                          else f"{k} = {v}"
                                                          for k, v in dep.items())
    return d


class Renderer:
    """The figure's process (see the module docstring). Start it as early as possible.

    ``fork``: copy this process (os.fork) instead of starting a new interpreter, which saves
    the interpreter's start and NumPy's import (together ~0.1 s); by default only while no
    thread but NumPy's could be copied: one Python thread, CasADi not imported, and NumPy not
    imported either except on Linux, where its OpenBLAS ends its thread pool before a fork
    (its own pthread_atfork handler) and starts it again when needed."""

    def __init__(self, fork=None):
        if fork is None:
            fork = (hasattr(os, "fork") and threading.active_count() == 1
                    and "casadi" not in sys.modules
                    and ("numpy" not in sys.modules or sys.platform.startswith("linux")))
        self._stderr = tempfile.TemporaryFile()     # what the process says on stderr
        self._proc = None
        if fork:
            req_r, req_w = os.pipe()
            rep_r, rep_w = os.pipe()
            pid = os.fork()
            if pid == 0:                 # the figure's process: never returns
                try:
                    signal.signal(signal.SIGINT, signal.SIG_IGN)
                    os.close(req_w)
                    os.close(rep_r)
                    null = os.open(os.devnull, os.O_RDWR)   # not the terminal's stdin/stdout
                    os.dup2(null, 0)
                    os.dup2(null, 1)
                    os.dup2(self._stderr.fileno(), 2)
                    serve(os.fdopen(req_r, "rb"), os.fdopen(rep_w, "wb"))
                finally:
                    os._exit(0)
            os.close(req_r)
            os.close(rep_w)
            self.pid = pid
            self._send, self._recv = os.fdopen(req_w, "wb"), os.fdopen(rep_r, "rb")
        else:
            root = str(pathlib.Path(__file__).resolve().parent.parent)
            self._proc = subprocess.Popen([sys.executable, "-c", _BOOT, root],
                                          stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                          stderr=self._stderr)
            self.pid, self._send, self._recv = self._proc.pid, self._proc.stdin, \
                self._proc.stdout
        self.returncode = None
        _LIVE.add(self)

    def draw(self, data, stem, pdf=False, dpi=100):
        """Have the process draw ``data`` (figure_data) and save stem.png (and stem.pdf);
        wait for it and return the paths. The process ends here, whatever happens."""
        payload = pickle.dumps((data, str(stem), bool(pdf), dpi),
                               protocol=pickle.HIGHEST_PROTOCOL)
        try:
            def send():
                # from a thread: a request larger than the pipe's buffer blocks until the
                # process reads it, and a process that never does must not hang this one
                # (the timeout of _read_reply covers it; close() kills it, the write fails)
                try:
                    self._send.write(payload)
                    self._send.close()
                except (OSError, ValueError):   # it ended early; what it said comes next
                    pass
            threading.Thread(target=send, name="odin-figure-request", daemon=True).start()
            out = self._read_reply()     # complete when the process closes its end
            self._reap(kill=False)
            self._stderr.seek(0)
            err = self._stderr.read().decode(errors="replace")
        finally:
            self.close()
        try:
            reply = pickle.loads(out)
        except Exception:      # noqa: BLE001 - no reply: the process died
            tail = " | ".join(err.strip().splitlines()[-3:]) or "nothing on stderr"
            raise RenderDied(f"the figure's process ended (status {self.returncode}) "
                             f"without drawing the figure ({tail})") from None
        if reply[0] == "ok":
            return reply[1]
        raise _exception(*reply[1:])

    def _read_reply(self):
        """Everything the process writes until it closes the pipe; RenderTimeout after
        DRAW_TIMEOUT s (where select works on pipes: not on Windows)."""
        if sys.platform.startswith("win"):
            return self._recv.read()
        import select
        import time
        fd, chunks = self._recv.fileno(), []
        deadline = time.monotonic() + DRAW_TIMEOUT
        while True:
            left = deadline - time.monotonic()
            ready = select.select([fd], [], [], max(left, 0.0))[0] if left > 0 else []
            if not ready:
                raise RenderTimeout(f"the figure's process gave no answer within "
                                    f"{DRAW_TIMEOUT:g} s")
            chunk = os.read(fd, 1 << 16)
            if not chunk:
                return b"".join(chunks)
            chunks.append(chunk)

    def _reap(self, kill):
        if self.returncode is not None:
            return
        if kill:
            try:
                os.kill(self.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        if self._proc is not None:
            self.returncode = self._proc.wait()
        else:
            while True:
                try:
                    self.returncode = os.waitstatus_to_exitcode(os.waitpid(self.pid, 0)[1])
                    break
                except InterruptedError:
                    continue
                except ChildProcessError:
                    self.returncode = -1
                    break

    def close(self):
        """End the process (when it still runs) and reap it, so that none is left behind
        (no zombie, no orphan); idempotent."""
        if self in _LIVE:
            _LIVE.discard(self)
            self._reap(kill=True)
            for f in (self._send, self._recv, self._stderr):
                try:
                    f.close()
                except (OSError, ValueError):
                    pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def draw_here(data, stem, pdf=False, dpi=100):
    """What the figure's process does, in this process: odin.plots.draw and save; a missing
    matplotlib is an errors.RunError, as from the process."""
    try:
        from . import plots
    except ImportError as e:
        if not e.name:
            raise
        raise _missing(e.name.split(".")[0], str(e)) from None
    return plots.save(plots.draw(data), stem, pdf=pdf, dpi=dpi)


def _missing(package, message):
    return errors.RunError(f"the figure needs {package}, which is not installed ({message}); "
                           f"nothing was written: pip install {package}, or run with "
                           f"--no-plot")


def _exception(kind, missing, message, errno_, strerror, filename, trace):
    """The exception the main process raises for what failed in the figure's process."""
    if errno_ is not None:
        return OSError(errno_, strerror, filename)
    if kind == "MemoryError":
        return MemoryError(message)
    if missing:
        return _missing(missing, message)
    e = RenderError(f"drawing the figure failed: {kind}: {message}")
    e.add_note("in the figure's process:\n" + trace)
    return e


def _failure(e):
    import traceback
    missing = e.name.split(".")[0] if isinstance(e, ImportError) and e.name else None
    errno_ = e.errno if isinstance(e, OSError) and e.errno is not None else None
    return ("error", type(e).__name__, missing, str(e), errno_,
            getattr(e, "strerror", None), getattr(e, "filename", None),
            "".join(traceback.format_exception(type(e), e, e.__traceback__)))


def serve(request_file=None, reply_file=None):
    """The figure's process: import matplotlib, read one request (default: from stdin), draw,
    save, write the reply (default: to stdout). An empty request (the main process needs no
    figure, or it ended) ends it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # Ctrl-C is the main process's to report
    request_file = request_file or sys.stdin.buffer
    reply_file = reply_file or sys.stdout.buffer
    try:
        from . import plots
        failed = None
    except BaseException as e:  # noqa: BLE001 - reported to the main process
        failed = _failure(e)
    request = request_file.read()
    if not request:
        os._exit(0)
    reply = failed
    if reply is None:
        try:
            data, stem, pdf, dpi = pickle.loads(request)
            reply = ("ok", plots.save(plots.draw(data), stem, pdf=pdf, dpi=dpi))
        except BaseException as e:  # noqa: BLE001 - reported to the main process
            reply = _failure(e)
    reply_file.write(pickle.dumps(reply, protocol=pickle.HIGHEST_PROTOCOL))
    reply_file.flush()
    # the files are closed: skip the interpreter's teardown of matplotlib (~0.1 s), for which
    # the main process would wait
    os._exit(0)


def start_early(argv):
    """Start the figure's process for python -m odin.sim before anything heavy is imported,
    unless the command line asks for no figure: --no-plot, --help, --version or an
    abbreviation argparse takes for one of them. ``take`` hands it to the run. Never raises:
    without it the run draws in place."""
    def names(a, option, shortest):      # the unambiguous prefixes argparse accepts
        return len(a) >= shortest and option.startswith(a)
    if any(a == "-h" or names(a, "--no-plot", 5) or names(a, "--help", 3)
           or names(a, "--version", 3) for a in argv):
        return
    try:
        _EARLY.append(Renderer())
    except Exception:       # noqa: BLE001 - (fork refused, a warning made an error): draw in place
        pass


def take():
    """The process start_early started (None when there is none); a second call gets None."""
    return _EARLY.pop() if _EARLY else None


@atexit.register
def _end_all():
    for r in list(_LIVE):
        r.close()
