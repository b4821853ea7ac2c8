"""Shared fixtures: seeds and tolerances live here, once."""
import numpy as np
import pytest

SEED = 20261213
RTOL_CODEGEN = 1e-10      # generated C / serialized / SymPy, per evaluation
RTOL_BACKENDS = 1e-12     # compiled C against serialized CasADi, per evaluation
ATOL_TRAJECTORY = 1e-8    # compiled against serialized, along a simulated trajectory
RTOL_AD = 1e-10           # exact SymPy partials against CasADi AD
TRACKING_TOL = 1e-3       # "all tracking errors below 1e-3"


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


def pytest_runtest_logreport(report):
    if report.when == "call" and "symbolic" in report.keywords:
        _symbolic["n"] += 1
        _symbolic["seconds"] += report.duration


def pytest_terminal_summary(terminalreporter):
    if _symbolic["n"]:
        terminalreporter.write_line(f"symbolic suite: {_symbolic['n']} proofs in "
                                    f"{_symbolic['seconds']:.1f} s")
