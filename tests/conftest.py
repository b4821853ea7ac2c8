"""Shared fixtures: seeds and tolerances live here, once; and the memory guard of the suite."""
import contextlib
import importlib.util
import os
import signal

import numpy as np
import pytest

SEED = 20261213
RTOL_CODEGEN = 1e-10      # generated C / serialized / SymPy, per evaluation
RTOL_BACKENDS = 1e-12     # compiled C against serialized CasADi, per evaluation
ATOL_TRAJECTORY = 1e-8    # compiled against serialized, along a simulated trajectory
RTOL_AD = 1e-10           # exact SymPy partials against CasADi AD
TRACKING_TOL = 1e-3       # "all tracking errors below 1e-3"
RTOL_REFERENCE = 1e-10    # generated functions against tests/reference/, per element


# Memory guard: the address space of the test process (and of every subprocess it starts) is
# capped, so a runaway loop that allocates without bound raises MemoryError in its test instead
# of exhausting the machine. The whole suite peaks well below the default; ODIN_TEST_MEMORY_GB
# changes it. Time guard: pytest-timeout, default in pyproject.toml ([tool.pytest.ini_options]).
MEMORY_LIMIT_GB = float(os.environ.get("ODIN_TEST_MEMORY_GB", "6"))


def install_memory_guard(limit_gb=None):
    """Cap RLIMIT_AS of this process at ``limit_gb`` GiB (never raising an existing hard cap).
    Returns the soft limit in bytes now in force, or None where the platform has no such
    limit."""
    try:
        import resource
    except ImportError:       # not POSIX: no guard
        return None
    limit = int((MEMORY_LIMIT_GB if limit_gb is None else limit_gb) * 2**30)
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    if hard != resource.RLIM_INFINITY:
        limit = min(limit, hard)
    if soft == resource.RLIM_INFINITY or soft > limit:
        resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    return resource.getrlimit(resource.RLIMIT_AS)[0]


def one_line_error(capsys):
    """The command's stderr, checked to be one line 'error: ...' and no traceback."""
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err, err
    return err


@contextlib.contextmanager
def keep_interrupt_flag():
    """In place of errors.watching_sigint: a test sets the interrupt flag itself and it
    stays set through the command (a watch is active, as with the real one, which would
    clear the flag when it starts)."""
    from odin import errors
    errors._WATCH_DEPTH[0] += 1
    try:
        yield
    finally:
        errors._WATCH_DEPTH[0] -= 1


def staging_rows(parent, more_than=8):
    """True once an output set being written in ``parent`` (its staging folder
    .<out>.tmp-...) holds a summary.csv of more than ``more_than`` rows: a sweep under way,
    ready to be interrupted."""
    for d in parent.iterdir():
        f = d / "summary.csv"
        if ".tmp-" in d.name and f.exists() and len(f.read_text().splitlines()) > more_than:
            return True
    return False


def _importable(module):
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:   # a parent package is missing
        return False


def extra_reason(extra, *modules):
    """The skip reason of a test whose optional ``modules`` (of ``extra``) are absent."""
    return (f"needs the '{extra}' extra ({', '.join(modules)} not installed): "
            f"pip install -e '.[{extra}]'")


def needs_extra(extra, *modules):
    """Mark a test (or a module, as ``pytestmark``) of an optional capability: skipped, naming
    the extra of pyproject.toml to install, when one of ``modules`` cannot be imported."""
    missing = [m for m in modules if not _importable(m)]
    return pytest.mark.skipif(bool(missing), reason=extra_reason(extra, *missing))


def pytest_configure(config):
    install_memory_guard()
    # A background job of a shell (`python -m pytest &`, a script's `cmd &`) starts with SIGINT
    # ignored, and so does every program it starts: the Ctrl-C tests, which send SIGINT to the
    # suite's own process and to the commands they start, then fail with "SIGINT did not
    # arrive". Python's own handler back on: a program started from here gets SIGINT's default
    # (a caught signal is reset at exec), as from a terminal.
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture
def rng():
    return np.random.default_rng(SEED)


@pytest.fixture(scope="session")
def lib():
    from odin import loader
    return loader.library("tanh", "compiled")


@pytest.fixture(scope="session")
def lib_serialized():
    from odin import loader
    return loader.library("tanh", "serialized")


_symbolic = {"n": 0, "seconds": 0.0}


@pytest.fixture(autouse=True)
def _integrator_availability_per_test():
    """odin.integrate remembers whether its C integrator could be built; a test that runs with
    a fake or missing compiler ($CC) must not decide that for the tests after it."""
    from odin import integrate
    saved = list(integrate._AVAILABLE)
    yield
    integrate._AVAILABLE[:] = saved


def pytest_runtest_logreport(report):
    if report.when == "call" and "symbolic" in report.keywords:
        _symbolic["n"] += 1
        _symbolic["seconds"] += report.duration


def pytest_terminal_summary(terminalreporter):
    if _symbolic["n"]:
        terminalreporter.write_line(f"symbolic suite: {_symbolic['n']} proofs in "
                                    f"{_symbolic['seconds']:.1f} s")
