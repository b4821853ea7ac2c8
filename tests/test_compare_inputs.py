"""odin compare's inputs: a --contenders, --scenarios or --boundaries name given twice is
refused before any run (exit 2, one line naming the option and the name); a run whose
duration is not a whole number of controller periods ends at its last whole period, as
odin sim ends it, and counts as finished there (a warning names --t-final, --sample-time,
the runs and where they end), in the scenario runs, the Monte Carlo, the tuning's 30-s
training run and the sample-time boundary's bisection. Each test takes a second or two."""
import csv
import io
import json

import pytest

from odin import cli, compare
from odin.baselines import loop


def _no_runs(monkeypatch):
    def boom(*a, **kw):
        raise AssertionError("a run started before the options were checked")
    monkeypatch.setattr(compare, "run_one", boom)
    monkeypatch.setattr(loop, "run", boom)


def _csv(path):
    return list(csv.DictReader(io.StringIO(path.read_text())))


@pytest.mark.parametrize("option, value, words", [
    ("--contenders", "paper,paper", ["--contenders paper,paper: paper is given 2 times",
                                     "give each name once"]),
    ("--contenders", "paper, pid-los,paper ", ["--contenders paper,pid-los,paper: paper is "
                                               "given 2 times"]),
    ("--scenarios", "nominal,noise,nominal,noise,nominal",
     ["--scenarios nominal,noise,nominal,noise,nominal: nominal is given 3 times, noise is "
      "given 2 times"]),
    ("--boundaries", "noise,noise", ["--boundaries noise,noise: noise is given 2 times"]),
])
def test_a_name_given_twice_is_refused_before_any_run(option, value, words, tmp_path, capsys,
                                                      monkeypatch):
    _no_runs(monkeypatch)
    out = tmp_path / "cmp"
    opts = {"--contenders": "paper", "--scenarios": "nominal", option: value}
    argv = ["compare", "--budget", "0", "-n", "0", "--t-final", "5", "--no-plot",
            "--out", str(out)] + [x for kv in opts.items() for x in kv]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("\n") == 1, err
    for w in words:
        assert w in err, (w, err)
    assert not out.exists()


def test_a_run_that_is_not_whole_periods_finishes_at_its_last_period(tmp_path, capsys):
    # 1 s at Ts = 0.0201 s: 49 whole periods, the runs end at 49 x 0.0201 = 0.9849 s
    out = tmp_path / "cmp"
    argv = ["compare", "--budget", "0", "-n", "1", "--contenders", "pid-los", "--scenarios",
            "nominal", "--sample-time", "0.0201", "--t-final", "1", "--no-plot",
            "--out", str(out)]
    assert cli.main(argv) == 0
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("\n") == 1, err
    assert err.startswith("warning: not a whole number of controller periods"), err
    assert ("--t-final 1 s at --sample-time 0.0201 s (the Monte Carlo, --scenarios nominal) "
            "ends at 0.9849 s") in err, err
    assert "as odin sim ends a run" in err
    assert _csv(out / "comparison.csv")[0]["status"] == "ok"
    assert _csv(out / "montecarlo.csv")[0]["completed"] == "True"
    assert json.loads((out / "metadata.json").read_text())["failures"] == []


def test_whole_periods_give_no_warning(tmp_path, capsys):
    argv = ["compare", "--budget", "0", "-n", "0", "--contenders", "pid-los", "--scenarios",
            "nominal,ts50", "--sample-time", "0.025", "--t-final", "1", "--no-plot",
            "--out", str(tmp_path / "cmp")]
    assert cli.main(argv) == 0
    assert "warning" not in capsys.readouterr().err


def test_a_sample_time_that_only_fails_to_divide_the_training_run_still_tunes(tmp_path,
                                                                               capsys):
    pytest.importorskip("scipy", reason="the tuning needs SciPy (extra compare)")
    # 35 s is 500 periods of 0.07 s; the 30-s training run is 428 of them, 29.96 s
    out = tmp_path / "cmp"
    argv = ["compare", "--budget", "2", "-n", "0", "--contenders", "pid-los", "--scenarios",
            "nominal", "--sample-time", "0.07", "--t-final", "35", "--no-plot",
            "--out", str(out)]
    assert cli.main(argv) == 0
    cap = capsys.readouterr()
    assert "1e+09" not in cap.out and "failed" not in cap.out, cap.out
    assert "the tuning's training run (--budget 2) of 30 s at --sample-time 0.07 s ends at "\
        "29.96 s" in cap.err, cap.err
    assert "--t-final 35" not in cap.err and "divides the training run's 30 s" in cap.err
    t = json.loads((out / "tuned.json").read_text())["pid-los"]
    assert t["evaluations"] == 2 and t["failed_evaluations"] == 0 and "reason" not in t
    assert t["objective"] < compare.INFEASIBLE


def test_the_sample_time_boundary_does_not_lose_a_period_that_is_not_whole():
    # the bisection between grid values tries sample times that do not divide 60 s; 0.35 s
    # is 171 whole periods (59.85 s), tracked by the hand-designed PID-LOS
    spec = compare.CONTENDERS["pid-los"]
    s = compare._ts(compare.base(), 0.35)
    r, s_run, _ = compare.run_one(spec, spec.start, s)
    assert len(r.t) == 172 and r.t[-1] == pytest.approx(59.85, abs=1e-9)
    assert compare.finished(r, s_run.solver.t_final)
    assert compare.lost(spec, spec.start, s, False) is False


@pytest.mark.parametrize("contender, key, value", [("pid-los", "kp_u", 1e300),
                                                   ("pid-los", "kp_u", -1.0)])
def test_a_tuned_value_beyond_the_parameter_cap_is_refused(contender, key, value, tmp_path,
                                                           capsys):
    """A tuned.json with kp_u = 1e300 ran (only negative and NaN values were refused), where
    every other parameter is capped at 1e15 in magnitude."""
    values = dict(compare.CONTENDERS[contender].start, **{key: value})
    tuned = tmp_path / "tuned.json"
    tuned.write_text(json.dumps({contender: {"values": values}}))
    out = tmp_path / "cmp"
    assert cli.main(["compare", "--tuned", str(tuned), "--budget", "0", "-n", "0",
                     "--scenarios", "nominal", "--contenders", contender, "--t-final", "2",
                     "--no-plot", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert (f"pid-los gain {key} must be finite, >= 0 and at most 1e+15 (delta > 0): got "
            f"{value!r}") in err and not out.exists()
