"""Scenario files: the shipped Section 6 file equals the built-in default; bad files fail
with an error naming the key and the file."""
import numpy as np
import pytest

from odin import core, params, scenario, sim
from odin.commands import sim as sim_cmd

ROOT = __import__("pathlib").Path(__file__).resolve().parent.parent


def test_section6_file_equals_default(lib):
    s_file = scenario.load(ROOT / "scenarios" / "section6.toml")
    assert s_file == params.paper()
    a = core.simulate(s_file, lib)
    b = core.simulate(params.paper(), lib)
    np.testing.assert_array_equal(a.x, b.x)


def test_fast_file_equals_preset():
    assert scenario.load(ROOT / "scenarios" / "fast.toml") == params.fast()


def test_round_trip(tmp_path):
    s = params.fast().replace(solver={"t_final": 90.0}, reference={"tau_ud_steps": ((5.0, 2000.0),)})
    f = tmp_path / "s.toml"
    f.write_text(scenario.to_toml(s, "fast"))
    assert scenario.load(f) == s


@pytest.mark.parametrize("text,pattern", [
    ("[gains]\nk99 = 1.0\n", r"unknown key 'k99' in \[gains\]"),
    ("[gainz]\nk21 = 1.0\n", r"unknown key 'gainz'"),
    ("[gains]\nk21 = 'big'\n", r"\[gains\] k21 must be a number, got 'big'"),
    ("[gains]\nk21 = true\n", r"\[gains\] k21 must be a number, got true"),  # as TOML spells it
    ("[initial]\neta0 = [1.0, 2.0]\n", r"\[initial\] eta0 must be a list of 3 numbers"),
    ("[reference]\ntau_rd_steps = [[0.0]]\n", r"tau_rd_steps must be a list of \[time, value\]"),
    ("[solver]\nfeedback = 3\n", r"\[solver\] feedback must be a string"),
    ("preset = 'slow'\n", r"preset must be one of"),
    ("[gains\n", r"not valid TOML"),
])
def test_bad_files(tmp_path, text, pattern):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(scenario.ScenarioFileError, match=pattern) as e:
        scenario.load(f)
    assert "bad.toml" in str(e.value)


def test_cli_reports_bad_file(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text("[gains]\nk99 = 1.0\n")
    assert sim_cmd.main(["--scenario", str(f), "--out", str(tmp_path / "o"), "--no-plot"]) == 2
    err = capsys.readouterr().err
    assert "k99" in err and "bad.toml" in err


def test_cli_reports_violated_condition(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text("[gains]\nk21 = 1600.0\nk22 = 1600.0\n")
    assert sim_cmd.main(["--scenario", str(f), "--out", str(tmp_path / "o"), "--no-plot"]) == 2
    assert "condition (47) fails" in capsys.readouterr().err


def test_missing_file():
    with pytest.raises(scenario.ScenarioFileError, match="no such scenario file"):
        scenario.load("does-not-exist.toml")
