"""Every script in examples/ runs as a user would run it (a fresh interpreter, from a folder
outside the clone) and prints what its docstring promises."""
import json
import os
import pathlib
import re
import subprocess
import sys

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))


def _run(name, tmp_path, *args):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.run([sys.executable, str(ROOT / "examples" / name), *map(str, args)],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    return p.stdout


def test_every_example_has_a_test():
    tested = {"quickstart.py", "compare_gains.py", "custom_scenario.py"}
    assert {p.name for p in EXAMPLES} == tested


def test_quickstart(tmp_path):
    out = _run("quickstart.py", tmp_path, tmp_path / "q")
    # the fast preset converges (README): every error below 1e-3 within the 60 s
    t = float(re.search(r"< 1e-3 from t = ([\d.]+) s", out).group(1))
    assert 0 < t < 60
    # the estimates converge to the true loads of the Section 6 experiment (Lemma 3.2)
    est = dict(re.findall(r"(tau_hat_E[uvr]) = ([-\d.]+)", out))
    assert float(est["tau_hat_Eu"]) == pytest.approx(125.0, abs=1e-3)
    assert float(est["tau_hat_Ev"]) == pytest.approx(62.5, abs=1e-3)
    assert float(est["tau_hat_Er"]) == pytest.approx(8.0, abs=1e-3)
    for f in ("timeseries.npz", "timeseries.csv", "metadata.json", "fig2.png"):
        assert (tmp_path / "q" / f).is_file()
    # one output set: its metadata lists the figure with the time series
    listed = json.loads((tmp_path / "q" / "metadata.json").read_text())["files"]
    assert "fig2.png" in str(listed), listed


def test_compare_gains(tmp_path):
    out = _run("compare_gains.py", tmp_path)
    rows = {r[0]: r[1:] for r in re.findall(r"\| (paper|fast) \| ([\d.]+) \| ([\d.e+-]+) \| "
                                            r"([\d.e+-]+) \|", out)}
    # the per-axis slow root of lambda^2 + ((d_l + k2)/m) lambda + k1 k2 / m (README): with
    # m = 187.5 kg, d_l = 468 kg/s, k1 = 0.5; time constant -1/lambda
    m, dl, k1 = 187.5, 468.0, 0.5
    for name, k2 in (("paper", 1.0), ("fast", 600.0)):
        b, c = (dl + k2) / m, k1 * k2 / m
        slow = (-b + np.sqrt(b * b - 4 * c)) / 2
        assert float(rows[name][1]) == pytest.approx(-1 / slow, rel=2e-3)
    assert float(rows["paper"][2]) > 1.0 > 1e-6 > float(rows["fast"][2])


def test_custom_scenario(tmp_path):
    out = _run("custom_scenario.py", tmp_path, tmp_path / "c")
    toml = tmp_path / "c" / "heavy_surge_load.toml"
    assert toml.is_file() and 'feedback = "state"' in toml.read_text()
    final = float(re.search(r"([\d.]+) N at t = 80 s \(true 250 N\)", out).group(1))
    assert final == pytest.approx(250.0, abs=1e-3)
    # and the file runs from the command line as the script says
    p = subprocess.run([sys.executable, "-m", "odin", "sim", "--scenario", str(toml),
                        "--t-final", "1", "--no-plot", "--out", str(tmp_path / "o")],
                       cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
