"""odin compare: the scenario list, the tuning's equal budget and the paper's admissibility in
it, the metrics' definitions by hand, the far starts, and the command end to end on a reduced
set (two contenders, one scenario, a few seconds)."""
import json
import math

import numpy as np
import pytest

from odin import cli, compare, params


def test_each_scenario_changes_only_what_it_names():
    b = compare.base()
    groups = {"nominal": set(), "noise": {"sensors"}, "ts50": {"controller", "solver"},
              "limits": {"actuators"}, "loads_out": {"loads"},
              "model+20": {"model_error"}, "model-20": {"model_error"},
              "waves": {"solver", "sea"}}
    assert set(groups) == set(compare.SCENARIOS)
    for name, (_, make, _) in compare.SCENARIOS.items():
        s = make(b)
        changed = {g for g in ("sensors", "controller", "solver", "actuators", "loads",
                               "model_error", "sea", "gains", "reference", "initial")
                   if getattr(s, g) != getattr(b, g)}
        assert changed == groups[name], name
    s = compare.SCENARIOS["loads_out"][1](b)
    lo, hi = s.bounds.lo_hi()
    assert all(v > h for v, h in zip((s.loads.tau_Eu, s.loads.tau_Ev, s.loads.tau_Er), hi))
    assert compare.SCENARIOS["ts50"][1](b).controller.sample_time == 0.05


def test_settling_time_by_hand():
    t = np.arange(6.0)
    assert compare.settling_time(t, [5, 3, 0.2, 0.05, 0.01, 0.0], 0.1) == 3.0
    assert compare.settling_time(t, [5, 0.01, 0.2, 0.05, 0.01, 0.0], 0.1) == 3.0
    assert compare.settling_time(t, [0.0] * 6, 0.1) == 0.0
    assert math.isnan(compare.settling_time(t, [0, 0, 0, 0, 0, 0.5], 0.1))


def test_far_starts_lie_in_the_disc_and_repeat_per_seed():
    a = compare.far_starts(200, 7)
    assert np.all(np.hypot(a[:, 0], a[:, 1]) <= compare.MC_RADIUS)
    assert np.all(np.abs(a[:, 2]) <= math.pi)
    assert np.array_equal(a, compare.far_starts(200, 7))
    assert not np.array_equal(a, compare.far_starts(200, 8))
    # uniform in the disc: the fraction within half the radius is a quarter
    assert abs(np.mean(np.hypot(a[:, 0], a[:, 1]) < compare.MC_RADIUS / 2) - 0.25) < 0.1


def test_paper_gains_that_violate_47_are_infeasible_in_the_tuning():
    s = compare.training(compare.base(t_final=1.0))
    v = dict(compare.CONTENDERS["paper"].start, k2=2000.0)   # (47): |(2000 + 281, ...)| > 1875
    with pytest.raises(params.ParameterError, match="47"):
        params.validate(s.replace(gains={"k21": 2000.0, "k22": 2000.0}))
    assert compare.objective(compare.CONTENDERS["paper"], v, s)[0] == compare.INFEASIBLE


def test_every_contender_gets_the_same_budget_and_never_worse_than_its_start():
    pytest.importorskip("scipy", reason="the tuning needs SciPy (extra compare)")
    s = compare.training(compare.base(t_final=2.0, Ts=0.05))
    for name in ("paper", "pid-los"):
        values, best, start, used = compare.tune(compare.CONTENDERS[name], s, 4,
                                                 log=lambda *a: None)
        assert used == 4
        assert best <= start
        assert set(values) == set(compare.CONTENDERS[name].start)


def test_odin_compare_reduced_end_to_end(tmp_path, capsys):
    pytest.importorskip("scipy", reason="the tuning needs SciPy (extra compare)")
    out = tmp_path / "cmp"
    argv = ["compare", "--budget", "1", "-n", "1", "--scenarios", "nominal",
            "--contenders", "paper,pid-los", "--t-final", "3", "--sample-time", "0.05",
            "--out", str(out)]
    assert cli.main(argv) == 0
    rows = (out / "comparison.csv").read_text().splitlines()
    assert rows[0].split(",") == list(compare.COLUMNS)
    assert len(rows) == 3 and all(r.split(",")[2] == "ok" for r in rows[1:])
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["budget"] == 1 and meta["complete"]
    assert set(meta["files"]) >= {"comparison.csv", "montecarlo.csv", "tuned.json",
                                  "comparison_errors.png", "comparison_metrics.png"}
    assert len((out / "montecarlo.csv").read_text().splitlines()) == 3
    paper_row = dict(zip(compare.COLUMNS, rows[1].split(",")))
    assert paper_row["contender"] == "paper" and math.isfinite(float(paper_row["J_72"]))


@pytest.mark.parametrize("argv, words", [
    (["compare", "--scenarios", "bogus"], "--scenarios: unknown bogus"),
    (["compare", "--contenders", "lqr"], "--contenders: unknown lqr"),
    (["compare", "--budget", "-1"], "--budget and -n must be >= 0"),
])
def test_bad_input_is_one_line_exit_2(argv, words, capsys, tmp_path):
    assert cli.main(argv + ["--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err


def test_an_interrupt_keeps_what_was_computed(tmp_path, monkeypatch, capsys):
    """Ctrl-C during the Monte Carlo: exit 130, the scenario rows already computed are in
    comparison.csv and metadata.json says the set is incomplete."""
    def interrupted(*args, **kw):
        raise KeyboardInterrupt
    monkeypatch.setattr(compare, "montecarlo", interrupted)
    out = tmp_path / "cmp"
    argv = ["compare", "--budget", "0", "-n", "1", "--scenarios", "nominal",
            "--contenders", "pid-los", "--t-final", "2", "--sample-time", "0.05",
            "--no-plot", "--out", str(out)]
    assert cli.main(argv) == 130
    assert "kept in" in capsys.readouterr().err
    rows = (out / "comparison.csv").read_text().splitlines()
    assert len(rows) == 2 and rows[1].startswith("pid-los,nominal,ok")
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["complete"] is False and meta["completed"]["scenario_runs"] == 1
