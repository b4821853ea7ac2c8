"""The runtime's loading: compile cache, fallback without a compiler, compiler failure."""
import subprocess
import sys

import numpy as np
import pytest

from odin import core, loader, params

ROOT = __import__("pathlib").Path(__file__).resolve().parent.parent


def test_no_compiler_falls_back_with_warning(monkeypatch):
    monkeypatch.setattr(loader, "find_compiler", lambda: None)
    with pytest.warns(loader.CompilerMissingWarning, match="no C compiler found"):
        lib = loader.Library("tanh", "auto")
    assert lib.backend == "serialized"
    r = core.simulate(params.paper(t_final=2.0), lib)
    assert r.complete


def test_failing_compiler_shows_its_output(monkeypatch, tmp_path):
    fake = tmp_path / "badcc"
    fake.write_text("#!/bin/sh\necho 'fatal: this compiler always fails' >&2\nexit 3\n")
    fake.chmod(0o755)
    monkeypatch.setenv("ODIN_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", str(fake))
    with pytest.raises(loader.CompileError, match=r"(?s)exited 3; check CC.*--backend serialized.*always fails") as e:
        loader.Library("tanh", "compiled")
    assert "odin_tanh.c" in str(e.value)


def test_missing_cc_named_in_error(monkeypatch):
    monkeypatch.setenv("CC", "no-such-compiler-xyz")
    with pytest.raises(loader.CompileError, match="CC='no-such-compiler-xyz' is set but not found"):
        loader.find_compiler()


def test_cache_is_keyed_by_content(monkeypatch, tmp_path):
    monkeypatch.setenv("ODIN_CACHE", str(tmp_path))
    a = loader.Library("tanh", "compiled").path
    b = loader.Library("tanh", "compiled").path
    assert a == b and a.is_file() and str(tmp_path) in str(a)
    assert not list(tmp_path.rglob("*.so.tmp*"))   # nothing half-written is left behind


def test_unknown_sigma():
    with pytest.raises(ValueError, match="saturation 'erf' is not generated"):
        loader.Library("erf")


def test_default_run_is_deterministic_across_processes(tmp_path):
    """Two separate `python -m odin.sim` runs give the same numbers to 1e-9."""
    outs = []
    for k in range(2):
        d = tmp_path / str(k)
        subprocess.run([sys.executable, "-m", "odin.sim", "--no-plot", "--out", str(d)],
                       cwd=ROOT, check=True, capture_output=True)
        outs.append(np.load(d / "timeseries.npz"))
    for name in ("state", "tau_u", "tau_r", "W"):
        np.testing.assert_allclose(outs[0][name], outs[1][name], rtol=1e-9, atol=1e-9)
