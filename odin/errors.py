"""The error boundary of every command line, and the error classes it maps to exit codes.

This module is the bottom of the runtime: it imports nothing of odin. Each module raises its
own subclass of InputError (bad input, exit 2) or RunError (a failed run, exit 1), so the
boundary maps them without knowing them.

Exit codes mean one thing in every command:

    0    done
    1    the run failed (integrator failure, compiler failure, every Monte Carlo run failed,
         the disk filled up while writing): ``error: ...`` says what happened and what was kept
    2    bad input (a parameter, a scenario file, an option): ``error: ...`` names the file,
         key or option and the value
    130  interrupted (Ctrl-C): ``interrupted: ...`` says what was kept

An unexpected exception prints one line naming it and the report file that holds the full
traceback (under the cache directory, else the temporary directory); never a bare traceback.

CasADi turns a KeyboardInterrupt raised inside its integrators into a RuntimeError (the
message does not say so). ``run`` installs a SIGINT handler that records the interrupt, so the
runtime can tell an interrupt from an integrator failure: ``reraise_if_interrupted``.
"""
from __future__ import annotations

import contextlib
import datetime
import errno
import os
import pathlib
import signal
import sys
import tempfile
import threading
import traceback

EXIT_OK, EXIT_FAILED, EXIT_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


class InputError(ValueError):
    """Bad input on the command line or in a file: the message names the option, key or file
    and the value."""


UsageError = InputError


class RunError(RuntimeError):
    """A run that failed for a reason other than its input (exit 1); the message says what
    happened, what was kept and what to do."""


class Interrupted(KeyboardInterrupt):
    """A KeyboardInterrupt that knows what was kept: ``Interrupted("12 of 100 rows kept in
    out/mc/summary.csv (marked incomplete)")``."""

    def __init__(self, kept: str):
        super().__init__(kept)
        self.kept = kept


# --- interrupts ------------------------------------------------------------------------------

_INTERRUPT = threading.Event()
_WATCH_DEPTH = [0]


def _on_sigint(signum, frame):
    _INTERRUPT.set()
    raise KeyboardInterrupt


def interrupted() -> bool:
    """True once SIGINT arrived while ``watching_sigint`` was active."""
    return _INTERRUPT.is_set()


def reraise_if_interrupted(exc: BaseException):
    """Raise KeyboardInterrupt (from ``exc``) when ``exc`` is CasADi's RuntimeError for an
    interrupt, not an integrator failure."""
    if _INTERRUPT.is_set():
        raise KeyboardInterrupt("interrupted during integration") from exc


@contextlib.contextmanager
def watching_sigint():
    """Record SIGINT in a flag for the duration (main thread only; elsewhere a no-op). The
    handler still raises KeyboardInterrupt, as Python's default one does."""
    install = (threading.current_thread() is threading.main_thread()
               and signal.getsignal(signal.SIGINT) in (signal.default_int_handler, _on_sigint))
    if not install:
        yield
        return
    if _WATCH_DEPTH[0] == 0:
        _INTERRUPT.clear()
    previous = signal.signal(signal.SIGINT, _on_sigint)
    _WATCH_DEPTH[0] += 1
    try:
        yield
    finally:
        _WATCH_DEPTH[0] -= 1
        signal.signal(signal.SIGINT, previous)


@contextlib.contextmanager
def deferred_sigint():
    """Hold back SIGINT for the duration (a few renames that must not stop half-way), then
    raise KeyboardInterrupt if one arrived. Main thread only; elsewhere a no-op."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: got.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if got:
        _INTERRUPT.set()
        raise KeyboardInterrupt


# --- crash reports ---------------------------------------------------------------------------

def cache_dir() -> pathlib.Path:
    """The cache folder: $ODIN_CACHE, else $XDG_CACHE_HOME/odin (~/.cache/odin). It holds the
    compiled libraries (odin.loader) and the crash reports (reports/)."""
    base = os.environ.get("ODIN_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "odin")
    return pathlib.Path(base)


def report_dir() -> pathlib.Path:
    """Where crash reports go: <cache>/reports, else the temporary directory."""
    return cache_dir() / "reports"


def write_report(exc: BaseException, prog: str, argv) -> pathlib.Path | None:
    """Write the full traceback of ``exc`` with the command line into a report file; return
    its path (None when no directory is writable)."""
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    name = f"{prog.replace(' ', '_').replace('/', '_')}-{stamp}-{os.getpid()}.txt"
    text = (f"odin crash report\ncommand: {prog} {' '.join(map(str, argv or []))}\n"
            f"python: {sys.version.split()[0]}\n\n"
            + "".join(traceback.format_exception(type(exc), exc, exc.__traceback__)))
    for d in (report_dir(), pathlib.Path(tempfile.gettempdir()) / "odin-reports"):
        try:
            d.mkdir(parents=True, exist_ok=True)
            path = d / name
            path.write_text(text)
            return path
        except OSError:
            continue
    return None


def _where(exc: BaseException) -> str:
    """file:line of the innermost frame of odin's own code (else the innermost frame)."""
    tb = traceback.extract_tb(exc.__traceback__)
    if not tb:
        return "?"
    mine = [f for f in tb if f"{os.sep}odin{os.sep}" in f.filename
            and not f.filename.endswith("errors.py")]
    f = (mine or tb)[-1]
    return f"{pathlib.Path(f.filename).name}:{f.lineno} in {f.name}"


# --- the boundary ----------------------------------------------------------------------------

def _say(line: str):
    try:
        print(line, file=sys.stderr, flush=True)
    except (OSError, ValueError):
        pass


def _message(e: BaseException) -> str:
    msg = str(e).strip()
    return msg[len("error: "):] if msg.startswith("error: ") else msg


def run(main, argv=None, prog: str | None = None) -> int:
    """Call ``main(argv)`` and map what it raises to a line on stderr and an exit code (module
    docstring). Use as ``sys.exit(errors.run(main))``."""
    prog = prog or getattr(main, "__module__", "odin")
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        with watching_sigint():
            rc = main(argv)
            if sys.stdout is not None:   # None when started with stdout closed (>&-)
                sys.stdout.flush()       # a closed pipe shows here, not at interpreter exit
        return EXIT_OK if rc is None else int(rc)
    except SystemExit as e:      # argparse (exit 2 after its own "error:" line), --help (0)
        if e.code is None or isinstance(e.code, int):
            return e.code or 0
        _say(f"error: {_message(e)}")   # SystemExit("message"): a usage error
        return EXIT_INPUT
    except KeyboardInterrupt as e:
        kept = e.kept if isinstance(e, Interrupted) else "nothing was written"
        _say(f"interrupted: {kept}")
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # the reader of stdout went away (`| head`): stop quietly, without a second
        # BrokenPipeError when Python flushes stdout at exit
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError):
            pass
        return EXIT_FAILED
    except Exception as e:       # noqa: BLE001 - this is the boundary
        if _INTERRUPT.is_set():
            # Ctrl-C that arrived inside CasADi's Python layer comes out as another error
            # (SystemError, NotImplementedError from its argument conversion): an interrupt
            _say("interrupted: nothing was written")
            return EXIT_INTERRUPTED
        return _classify(e, prog, argv)


def _classify(e: Exception, prog, argv) -> int:
    # every module's error classes derive from these two (this module imports none of them)
    if isinstance(e, InputError):
        _say(f"error: {_message(e)}")
        return EXIT_INPUT
    if isinstance(e, RunError):
        _say(f"error: {_message(e)}")
        return EXIT_FAILED
    if isinstance(e, OSError) and e.errno == errno.ENOSPC:
        where = f" writing {e.filename}" if e.filename else ""
        _say(f"error: no space left on device{where}: free some space and run again "
             "(results are replaced only when complete, so the previous ones are unchanged)")
        return EXIT_FAILED
    if isinstance(e, OSError) and e.filename:
        _say(f"error: {e.strerror or _message(e)}: {e.filename}")
        return EXIT_FAILED
    if isinstance(e, MemoryError):
        _say("error: out of memory: shorten the run (--t-final), use a coarser --dt or fewer "
             "Monte Carlo runs")
        return EXIT_FAILED
    if type(e).__name__ == "LinAlgError":
        _say(f"error: linear algebra failed ({_message(e)}): the matrices of this parameter "
             "set are singular or not finite; check the parameters")
        return EXIT_FAILED
    path = write_report(e, prog, argv)
    where = f"full report in {path}" if path else "no report could be written"
    _say(f"error: internal error {type(e).__name__}: {_message(e).splitlines()[0] if str(e) else ''}"
         f" (at {_where(e)}; {where}); please report it")
    return EXIT_FAILED
