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
    143  terminated (SIGTERM, as a batch scheduler, systemd or ``timeout`` sends it): handled
         like Ctrl-C, ``terminated: ...`` says what was kept

An unexpected exception prints one line naming it and the report file that holds the full
traceback (under the cache directory, else the temporary directory); never a bare traceback.

CasADi turns a KeyboardInterrupt raised inside its integrators into a RuntimeError (the
message does not say so). ``run`` installs a SIGINT handler that records the interrupt, so the
runtime can tell an interrupt from an integrator failure: ``reraise_if_interrupted``. SIGTERM
gets the same handler (it raises KeyboardInterrupt too), so every path that keeps results on
Ctrl-C keeps them on SIGTERM.

What CasADi's integrators print on the standard error (CVODES prints a line for every
failed step, hundreds before a run gives up) is kept out of the terminal while the command
runs (``solver_messages``): the last NATIVE_TAIL lines go into a report file that the
command's last line names. Everything else (the progress bar, the messages) still reaches
the terminal.
Warnings print as one line, ``warning: ...``.
"""
from __future__ import annotations

import collections
import contextlib
import datetime
import errno
import io
import os
import pathlib
import signal
import sys
import tempfile
import threading
import traceback
import warnings

EXIT_OK, EXIT_FAILED, EXIT_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130
EXIT_TERMINATED = 128 + signal.SIGTERM     # 143, the shell's code for a SIGTERM
NATIVE_TAIL = 20    # lines of the integrators' messages kept in the report file


class InputError(ValueError):
    """Bad input on the command line or in a file: the message names the option, key or file
    and the value."""


UsageError = InputError


def check_path(target, what):
    """Refuse (InputError naming ``what``) a path that is not a str or an os.PathLike, or is
    empty: pathlib would take "" for the current folder."""
    if not isinstance(target, (str, os.PathLike)):
        raise InputError(f"{what} must be a file or folder path (a str or a pathlib.Path): "
                         f"got {type(target).__name__}")
    if not os.fspath(target).strip():
        raise InputError(f"{what} is an empty path: give a file or folder name (an empty "
                         "one would mean the current folder)")


def install_extra(extra: str) -> str:
    """How to install the optional extra ``extra``, for an installed package and in a clone."""
    return f"pip install 'odin-navigator[{extra}]' (in a clone: pip install -e '.[{extra}]')"


def not_a_command(module: str, command: str):
    """``python -m <module>`` of a library module whose program is ``command`` (odin.gains:
    `odin gains`): says so on stderr and exits 2, where Python would run the module, do
    nothing and exit 0."""
    sys.stderr.write(f"error: {module} is a library module, not a program: run `{command}` "
                     "(`odin --help` lists the commands)\n")
    raise SystemExit(2)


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
_TERMINATED = threading.Event()     # the interrupt was SIGTERM
_WATCH_DEPTH = [0]
_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _on_sigint(signum, frame):
    if signum == signal.SIGTERM:
        _TERMINATED.set()
    _INTERRUPT.set()
    raise KeyboardInterrupt


def interrupted() -> bool:
    """True once SIGINT arrived while ``watching_sigint`` was active."""
    return _INTERRUPT.is_set()


def interrupt_point():
    """Raise KeyboardInterrupt if SIGINT or SIGTERM arrived while ``watching_sigint`` is
    active but its KeyboardInterrupt was lost: CasADi's argument conversion (SWIG) clears a
    KeyboardInterrupt raised inside it and carries on, so a long loop of CasADi calls would run
    to its end. Long loops call this between their pieces. Outside a watch it does nothing (a
    flag left from an earlier interrupt must not stop later work)."""
    if _WATCH_DEPTH[0] > 0 and _INTERRUPT.is_set():
        raise KeyboardInterrupt


def is_interrupt(exc: BaseException) -> bool:
    """True when ``exc`` is an interrupt: a KeyboardInterrupt, or any error raised while
    ``watching_sigint`` is active after SIGINT or SIGTERM arrived (CasADi's Python layer turns
    a KeyboardInterrupt raised inside one of its calls into a SystemError, an AttributeError or
    a RuntimeError). A command that keeps partial results catches both. Outside a watch the
    flag does not count: one left from an earlier interrupt must not turn a real error into
    an interrupt."""
    return isinstance(exc, KeyboardInterrupt) or (_WATCH_DEPTH[0] > 0 and _INTERRUPT.is_set())


def reraise_if_interrupted(exc: BaseException):
    """Raise KeyboardInterrupt (from ``exc``) when ``exc`` is CasADi's RuntimeError for an
    interrupt, not an integrator failure (is_interrupt: the flag counts inside a watch)."""
    if is_interrupt(exc):
        raise KeyboardInterrupt("interrupted during integration") from exc


def _ours(sig) -> bool:
    """True when odin may handle ``sig`` here: SIGINT with Python's default handler (not
    ignored, as a shell ignores it in a background job), SIGTERM with the system's default;
    or either already with odin's."""
    handler = signal.getsignal(sig)
    return handler in ((signal.default_int_handler if sig == signal.SIGINT else signal.SIG_DFL),
                       _on_sigint)


@contextlib.contextmanager
def watching_sigint():
    """Record SIGINT and SIGTERM in a flag for the duration (main thread only; elsewhere a
    no-op). The handler still raises KeyboardInterrupt, as Python's default one does for
    SIGINT. Each signal is watched only where ``_ours``: an ignored SIGINT (a background job)
    stays ignored, and SIGTERM is watched there all the same."""
    main = threading.current_thread() is threading.main_thread()
    sigs = [sig for sig in _SIGNALS if main and _ours(sig)]
    if not sigs:
        yield
        return
    if _WATCH_DEPTH[0] == 0:
        _INTERRUPT.clear()
        _TERMINATED.clear()
    previous = {sig: signal.signal(sig, _on_sigint) for sig in sigs}
    hook = sys.unraisablehook

    def unraisable(u):
        # the handler's KeyboardInterrupt raised inside a weak-reference callback or a
        # __del__, where Python can only print it ("Exception ignored in ..." and a
        # traceback) and drops it: not printed, but delivered again to the main thread, where
        # the handler raises it once the callback has returned (a server's loop, which checks
        # no flag, would otherwise run on)
        if isinstance(u.exc_value, KeyboardInterrupt) and _INTERRUPT.is_set():
            # from another thread, so that it lands after the callback (one that lands in a
            # callback again comes back here and is sent again); a signal whose handler is
            # no longer Python's is not delivered (interrupt_main does nothing then)
            import _thread
            import time
            signum = signal.SIGTERM if _TERMINATED.is_set() else signal.SIGINT

            def again():        # a bare thread: starting it does not wait (which the
                time.sleep(0.001)   # interrupt would break) and it needs no teardown
                _thread.interrupt_main(signum)
            _thread.start_new_thread(again, ())
            return
        hook(u)
    sys.unraisablehook = unraisable
    _WATCH_DEPTH[0] += 1
    try:
        yield
    finally:
        _WATCH_DEPTH[0] -= 1
        sys.unraisablehook = hook
        for sig, handler in previous.items():
            signal.signal(sig, handler)


@contextlib.contextmanager
def deferred_sigint():
    """Hold back SIGINT for the duration (a few renames that must not stop half-way), then
    raise KeyboardInterrupt if one arrived. Main thread only; elsewhere a no-op."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got = []
    previous = {sig: signal.signal(sig, lambda signum, frame: got.append(signum))
                for sig in _SIGNALS if _ours(sig)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if got:
        if signal.SIGTERM in got:
            _TERMINATED.set()
        _INTERRUPT.set()
        raise KeyboardInterrupt


def interrupt_word() -> str:
    """'interrupted' (Ctrl-C) or 'terminated' (SIGTERM): how the last interrupt came."""
    return "terminated" if _TERMINATED.is_set() else "interrupted"


def _interrupt_code() -> int:
    return EXIT_TERMINATED if _TERMINATED.is_set() else EXIT_INTERRUPTED


# --- the integrators' messages, and warnings ------------------------------------------------

class _Native:
    """The solver's messages: ``lines`` (the last NATIVE_TAIL), ``count`` (all of them)."""

    def __init__(self):
        self.lines, self.count, self._part = collections.deque(maxlen=NATIVE_TAIL), 0, ""

    def add(self, text):
        text = self._part + text
        *done, self._part = text.split("\n")
        for line in done:
            if line.strip():
                self.lines.append(line.rstrip())
                self.count += 1

    def close(self):
        self.add("\n")


class _Splitter(io.TextIOBase):
    """sys.stderr while a command runs: what CasADi writes (its integrators' messages come
    through sys.stderr from C++, so the innermost Python frame is CasADi's own module, or
    there is none) goes to ``native``; everything else to the terminal stream."""

    def __init__(self, terminal, native):
        super().__init__()
        self.terminal, self.native = terminal, native
        self._casadi = os.path.dirname(getattr(sys.modules.get("casadi"), "__file__", "") or "")

    def _from_casadi(self):
        try:
            f = sys._getframe(2)
        except ValueError:
            return True               # called from C with no Python frame (a C++ thread)
        if not self._casadi:
            mod = sys.modules.get("casadi")
            self._casadi = os.path.dirname(getattr(mod, "__file__", "") or "")
        return bool(self._casadi) and f.f_code.co_filename.startswith(self._casadi)

    def write(self, text):
        if self._from_casadi():
            self.native.add(text)
            return len(text)
        return self.terminal.write(text)

    def flush(self):
        self.terminal.flush()

    def fileno(self):
        return self.terminal.fileno()

    def isatty(self):
        return self.terminal.isatty()

    @property
    def encoding(self):
        return getattr(self.terminal, "encoding", "utf-8")

    def __getattr__(self, name):      # buffer, errors, ...: the terminal stream's
        return getattr(self.terminal, name)


@contextlib.contextmanager
def solver_messages():
    """Keep the messages CasADi's integrators print on sys.stderr (CVODES: a line for every
    failed step) out of the terminal for the duration; yields a _Native that holds them.
    Everything else written to sys.stderr passes through. Main thread only."""
    got = _Native()
    if threading.current_thread() is not threading.main_thread() or sys.stderr is None:
        yield got
        return
    old = sys.stderr
    sys.stderr = _Splitter(old, got)
    try:
        yield got
    finally:
        if sys.stderr.__class__ is _Splitter:
            sys.stderr = old
        got.close()


def _write_native(got, prog, argv):
    """The solver's messages into a report file; returns the clause that names it."""
    if not got.count:
        return ""
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    name = f"{prog.replace(' ', '_').replace('/', '_')}-{stamp}-{os.getpid()}-stderr.txt"
    text = (f"odin solver messages\ncommand: {prog} {' '.join(map(str, argv or []))}\n"
            f"{got.count} lines printed by the integrators (CasADi, CVODES); the last "
            f"{len(got.lines)}:\n\n" + "\n".join(got.lines) + "\n")
    for d in (report_dir(), pathlib.Path(tempfile.gettempdir()) / "odin-reports"):
        try:
            d.mkdir(parents=True, exist_ok=True)
            (d / name).write_text(text)
            return (f" ({got.count} integrator message{'s' if got.count > 1 else ''}, the "
                    f"last {len(got.lines)} in {d / name})")
        except OSError:
            continue
    return f" ({got.count} integrator messages; no report could be written)"


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    text = " ".join(str(message).split())
    _say(f"warning: {text}")


@contextlib.contextmanager
def one_line_warnings():
    """Warnings as one line each, ``warning: <message>``, without Python's source line."""
    previous = warnings.showwarning
    warnings.showwarning = _one_line_warning
    try:
        yield
    finally:
        warnings.showwarning = previous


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
        buf = getattr(sys.stderr, "buffer", None)
        if buf is not None and any("\udc80" <= ch <= "\udcff" for ch in line):
            # a path of non-UTF-8 bytes (surrogate-escaped by os.fsdecode): its own bytes, as
            # stdout prints them, so that a command the line suggests can be pasted; stderr's
            # text layer would print them as \udcff
            sys.stderr.flush()
            buf.write(line.encode(sys.stderr.encoding or "utf-8", "surrogateescape") + b"\n")
            buf.flush()
            return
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
    stdout = sys.stdout
    if stdout is not None and not isinstance(stdout, _WatchedStdout):
        sys.stdout = _WatchedStdout(stdout)
    try:
        return _run(main, argv, prog)
    finally:
        if isinstance(sys.stdout, _WatchedStdout) and sys.stdout is not stdout:
            sys.stdout = stdout


def _run(main, argv, prog):
    native = _Native()
    _NATIVE[0] = ""
    try:
        try:
            with watching_sigint(), one_line_warnings(), solver_messages() as native:
                try:
                    rc = main(argv)
                except Exception as e:     # noqa: BLE001 - re-raised, or as what it was
                    if is_interrupt(e):
                        # Ctrl-C that arrived inside CasADi's Python layer comes out as
                        # another error (SystemError, NotImplementedError from its argument
                        # conversion): an interrupt
                        raise KeyboardInterrupt from e
                    raise
                if sys.stdout is not None:   # None when started with stdout closed (>&-)
                    sys.stdout.flush()       # a closed pipe shows here, not at interpreter exit
        finally:
            _NATIVE[0] = _write_native(native, prog, argv)
        if _NATIVE[0]:
            _say(f"note: the integrator printed messages{_NATIVE[0]}")
        return EXIT_OK if rc is None else int(rc)
    except SystemExit as e:      # argparse (exit 2 after its own "error:" line), --help (0)
        if e.code is None or isinstance(e.code, int):
            return e.code or 0
        _say(f"error: {_message(e)}")   # SystemExit("message"): a usage error
        return EXIT_INPUT
    except KeyboardInterrupt as e:
        kept = e.kept if isinstance(e, Interrupted) else "nothing was written"
        _say(f"{interrupt_word()}: {kept}")
        return _interrupt_code()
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
        return _classify(e, prog, argv)


_NATIVE = [""]   # the clause naming the report of the compiled code's stderr, for _classify


# the errors of writing that are the disk's, not the program's: what they mean and what to do
_DISK_ERRORS = {errno.ENOSPC: "no space left on device",
                errno.EDQUOT: "disk quota exceeded",
                errno.EFBIG: "file too large (a file-size limit, ulimit -f, or the file "
                             "system's largest file)",
                errno.EIO: "input/output error of the disk",
                errno.EROFS: "read-only file system"}
DISK_ADVICE = {errno.ENOSPC: "free some space and run again",
               errno.EDQUOT: "free some space within the quota and run again",
               errno.EFBIG: "raise the limit, write to another file system, or ask for less "
                            "output (a larger --dt, a shorter --t-final)",
               errno.EIO: "check the disk and run again",
               errno.EROFS: "choose a writable --out"}


class _WatchedStdout:
    """sys.stdout as ``run`` leaves it to the command: every write and flush passed on, the
    errno of one that failed kept (a full disk under a redirected stdout must not be taken
    for a failed write of the results: Python drops the buffer, so it cannot be asked
    afterwards)."""

    def __init__(self, stream):
        self._stream, self.failed = stream, None

    def write(self, text):
        try:
            return self._stream.write(text)
        except OSError as e:
            self.failed = e.errno
            raise

    def flush(self):
        try:
            return self._stream.flush()
        except OSError as e:
            self.failed = e.errno
            raise

    def __getattr__(self, name):
        return getattr(self._stream, name)


def _stdout_fails(code) -> bool:
    """True when printing to the standard output failed for the reason ``code`` (an errno)
    during the command: the error came from printing, not from writing the results."""
    return isinstance(sys.stdout, _WatchedStdout) and sys.stdout.failed == code


def _classify(e: Exception, prog, argv) -> int:
    # every module's error classes derive from these two (this module imports none of them)
    native = _NATIVE[0]
    if isinstance(e, InputError):
        _say(f"error: {_message(e)}")
        return EXIT_INPUT
    if isinstance(e, RunError):
        _say(f"error: {_message(e)}{native}")
        return EXIT_FAILED
    if isinstance(e, OSError) and e.errno in _DISK_ERRORS:
        if not e.filename and _stdout_fails(e.errno):
            # the printed lines, not the results (stdout redirected to a full disk)
            _say(f"error: {_DISK_ERRORS[e.errno]} writing the standard output: what the "
                 f"command printed is cut short; {DISK_ADVICE[e.errno]} (results are "
                 "replaced only when complete: --out's metadata.json says whether they are)")
            return EXIT_FAILED
        where = f" writing {e.filename}" if e.filename else ""
        _say(f"error: {_DISK_ERRORS[e.errno]}{where}: {DISK_ADVICE[e.errno]} (results are "
             "replaced only when complete, so the previous ones are unchanged)")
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
