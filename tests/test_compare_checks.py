"""odin compare refuses before any run what would fail or run for days (exit 2, naming the
option, the value and the condition), and a run that fails is never silent: its reason on
screen, in comparison.csv and in metadata.json, exit 1 when every run failed. Each test takes
a second or two (--budget 0, short runs)."""
import csv
import io
import json
import math

import numpy as np
import pytest

from odin import cli, compare, params
from odin.baselines import loop

SMALL = ["--scenarios", "nominal", "--contenders", "pid-los", "--t-final", "2",
         "--sample-time", "0.05", "--no-plot"]


def _no_runs(monkeypatch):
    """Make any closed-loop run of the comparison fail the test: a refusal must come first."""
    def boom(*a, **kw):
        raise AssertionError("a run started before the settings were checked")
    monkeypatch.setattr(compare, "run_one", boom)
    monkeypatch.setattr(loop, "run", boom)


@pytest.mark.parametrize("extra, words", [
    # the reviewer's reproductions: the option given, its value, the condition
    (["--substeps", "1000"], ["--substeps 1000", "exceeds the generated step's maximum 256"]),
    (["--sample-time", "0"], ["--sample-time 0 s", "at least the time resolution 1e-09 s"]),
    (["--sample-time", "100"], ["--sample-time 100 s exceeds --t-final 60 s"]),
    (["--budget", "100000000"], ["--budget 100,000,000 tuning evaluations",
                                 "more than the cap of 86,400 s (a day)", "years",
                                 "at most --budget"]),
    (["-n", "100000000"], ["-n 100,000,000 Monte Carlo runs", "more than the cap of 86,400 s",
                           "at most -n"]),
    (["-n", str(10 ** 400)], ["-n about 1e400", "more than 1e300 s", "not even -n 1 fits"]),
    # the 1-ms sub-steps --sample-time implies, beyond the generated step's
    (["--sample-time", "0.5"], ["--sample-time 0.5 s", "controller.substeps = 500",
                                "--substeps 256 or fewer", "--sample-time 0.256 s or less"]),
    (["--budget", "2", "--sample-time", "45"], ["--sample-time 45 s exceeds the tuning's "
                                                "training run of 30 s"]),
    (["--t-final", "0"], ["--t-final 0 s", "time resolution"]),
    (["--rtol", "1"], ["--rtol 1:", "must lie in [1e-14, 0.01]"]),
    # a scenario the settings break: named with its contender
    (["--scenarios", "ts50", "--t-final", "0.04", "--sample-time", "0.02"],
     ["--scenarios ts50 (Ts = 50 ms): its sample time 0.05 s exceeds its duration 0.04 s "
      "(--t-final)"]),
])
def test_invalid_settings_are_refused_before_any_run(extra, words, tmp_path, capsys,
                                                     monkeypatch):
    if any(a == "--budget" for a in extra):
        pytest.importorskip("scipy", reason="the tuning needs SciPy (extra compare)")
    _no_runs(monkeypatch)
    out = tmp_path / "cmp"
    base = {"--budget": "0", "-n": "0", "--scenarios": "nominal", "--contenders": "paper"}
    base = {k: v for k, v in base.items() if k not in extra}   # an option is given once
    argv = ["compare", *[w for kv in base.items() for w in kv], "--no-plot", "--out", str(out)]
    assert cli.main(argv + extra) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("\n") == 1, err
    for w in words:
        assert w in err, (w, err)
    assert not out.exists()


def test_the_caps_name_every_contender_cost_and_the_default_run_fits():
    b = compare.base()
    est = compare.check(b, list(compare.CONTENDERS), list(compare.SCENARIOS), compare.BUDGET, 8,
                        boundaries=list(compare.BOUNDARIES))
    assert sum(p[2] for p in est.values()) < compare.MAX_WORK / 10
    with pytest.raises(params.ParameterError) as e:
        compare.check(b, list(compare.CONTENDERS), ["nominal"], 10 ** 6, 0)
    msg = str(e.value)
    assert all(f"ms ({c})" in msg for c in compare.CONTENDERS), msg
    # the largest budget it names fits, one more does not
    n_fit = int(msg.split("at most --budget ")[1].split()[0].replace(",", ""))
    compare.check(b, list(compare.CONTENDERS), ["nominal"], n_fit, 0)
    with pytest.raises(params.ParameterError, match="--budget"):
        compare.check(b, list(compare.CONTENDERS), ["nominal"], n_fit + 1, 0)


def test_the_work_estimate_by_hand():
    b = compare.base(t_final=2.0, Ts=0.05)          # 40 periods; training min(30, 2) s: 40
    est = compare.work(b, ["paper", "nmpc"], [b], 3, 2, tuned={"nmpc": {}},
                       boundaries=["noise"])
    cp, cn = compare.COST_PER_PERIOD, compare.COST_PER_RUN
    assert est["tuning"] == (3, 120, pytest.approx(3 * (cn["paper"] + 40 * cp["paper"])))
    assert est["scenarios"][:2] == (2, 80)
    assert est["montecarlo"] == (4, 160, pytest.approx(
        2 * (cn["paper"] + 40 * cp["paper"] + cn["nmpc"] + 40 * cp["nmpc"])))
    assert est["boundaries"][:2] == (9, 360)      # paper only: 5 grid values, 4 bisections


def test_paper_values_of_tuned_json_that_violate_47_are_refused(tmp_path, capsys,
                                                                monkeypatch):
    _no_runs(monkeypatch)
    f = tmp_path / "tuned.json"
    f.write_text(json.dumps({"paper": {"values": dict(compare.CONTENDERS["paper"].start,
                                                      k2=2000.0)}}))
    argv = ["compare", "--budget", "0", "-n", "0", "--tuned", str(f), "--scenarios", "nominal",
            "--contenders", "paper", "--no-plot", "--out", str(tmp_path / "cmp")]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert "paper with its values from --tuned: condition (47) fails" in err


def test_the_loop_refuses_more_substeps_than_the_generated_step_has():
    s = compare.base(t_final=0.1, Ts=0.05).replace(controller={"substeps": 257})
    with pytest.raises(params.ParameterError,
                       match="controller.substeps = 257 exceeds the generated step's maximum "
                             "256"):
        compare.run_one(compare.CONTENDERS["pid-los"], compare.CONTENDERS["pid-los"].start, s)


def _csv(path):
    return list(csv.DictReader(io.StringIO(path.read_text())))


def test_every_run_failed_exits_1_with_the_reasons(tmp_path, capsys, monkeypatch):
    # every run stops at t = 0 as diverged (the initial position error exceeds 1 nm)
    monkeypatch.setattr(loop, "DIVERGED", 1e-9)
    out = tmp_path / "cmp"
    assert cli.main(["compare", "--budget", "0", "-n", "1", *SMALL, "--out", str(out)]) == 1
    cap = capsys.readouterr()
    assert "nominal    pid-los  failed: diverged: position error above 1e-09 m at t = 0 s" \
        in cap.out
    assert "montecarlo pid-los start 0: failed: diverged" in cap.out
    assert "nan" not in cap.out
    assert "error: every run failed (1 scenario run, 1 Monte Carlo run)" in cap.err
    assert "diverged" in cap.err and "metadata.json" in cap.err
    row, = _csv(out / "comparison.csv")
    assert row["status"].startswith("failed: diverged: position error above 1e-09 m")
    meta = json.loads((out / "metadata.json").read_text())
    assert [f.get("scenario", f.get("montecarlo_run")) for f in meta["failures"]] == \
        ["nominal", 0]
    assert all(f["reason"].startswith("failed: diverged") for f in meta["failures"])


def test_a_failed_run_among_others_is_a_warning_and_in_the_metadata(tmp_path, capsys,
                                                                    monkeypatch):
    monkeypatch.setattr(compare, "far_starts", lambda n, seed: np.array([[math.nan, 0.0, 0.0]]))
    out = tmp_path / "cmp"
    assert cli.main(["compare", "--budget", "0", "-n", "1", *SMALL, "--out", str(out)]) == 0
    cap = capsys.readouterr()
    assert "montecarlo pid-los start 0: refused: initial.eta0[0] must be finite: got nan" \
        in cap.out
    assert "warning: 1 of 2 runs failed" in cap.err
    meta = json.loads((out / "metadata.json").read_text())
    f, = meta["failures"]
    assert f["contender"] == "pid-los" and f["montecarlo_run"] == 0
    assert f["reason"].startswith("refused: initial.eta0")
    assert _csv(out / "comparison.csv")[0]["status"] == "ok"


def test_budget_0_says_not_tuned_instead_of_nan(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert cli.main(["compare", "--budget", "0", "-n", "0", *SMALL, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "pid-los: not tuned (--budget 0): the hand design, kp_u = " in text
    assert "nan" not in text and "objective" not in text
    tuned = json.loads((out / "tuned.json").read_text())["pid-los"]
    assert tuned["objective"] is None and tuned["evaluations"] == 0
    assert json.loads((out / "metadata.json").read_text())["failures"] == []


def test_a_tuning_whose_every_evaluation_fails_says_why(monkeypatch):
    pytest.importorskip("scipy", reason="the tuning needs SciPy (extra compare)")
    monkeypatch.setattr(loop, "DIVERGED", 1e-9)
    lines = []
    b = compare.base(t_final=1.0, Ts=0.05)
    rows, mc, tuned, *_ = compare.compare(b, ["pid-los"], ["nominal"], 2, 0, 0,
                                          log=lines.append)
    assert sum("objective 1e+09 (failed: diverged" in x for x in lines) == 2, lines
    t = tuned["pid-los"]
    assert t["failed_evaluations"] == 2
    assert t["reason"].startswith("every one of the 2 tuning evaluations failed (the first: "
                                  "failed: diverged")
    assert any(x.startswith("pid-los: every one of the 2") for x in lines)
    kinds = [f.get("tuning", False) for f in compare.failures(rows, mc, tuned)]
    assert kinds == [False, True]


def test_a_mission_the_settings_cannot_fly_is_refused_before_any_run(tmp_path, capsys,
                                                                     monkeypatch):
    from odin import mission
    _no_runs(monkeypatch)
    # the reference turns too wide for a 12-m second leg: it misses waypoint 2 by 6 m
    monkeypatch.setattr(compare, "survey", lambda: mission.Mission(
        waypoints=((0.0, 0.0), (15.0, 0.0), (15.0, 12.0))))
    argv = ["compare", "--budget", "0", "-n", "0", "--scenarios", "nominal,lawnmower",
            "--contenders", "pid-los", "--sample-time", "0.05", "--no-plot",
            "--out", str(tmp_path / "cmp")]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert "--scenarios lawnmower (lawnmower survey" in err
    assert "mission: the reference did not reach waypoint 2" in err


def test_the_help_states_the_defaults_the_comparison_runs():
    """`odin compare --help` gives, for each option whose default is the comparison's own
    base and not the scenario's, the value the nominal scenario really has."""
    import re
    from odin.commands import compare as compare_cmd
    p = cli.command_parser("odin compare", "compare", "")
    compare_cmd.configure(p)
    helps = {a.dest: a.help for a in p._actions}
    stated = {k: float(re.search(r"default: (?:Ts / 1 ms \()?([0-9.e+-]+)", helps[k]).group(1))
              for k in ("t_final", "sample_time", "substeps", "rtol", "atol")}
    s = compare.base()
    assert stated == {"t_final": s.solver.t_final, "sample_time": s.controller.sample_time,
                      "substeps": s.controller.substeps, "rtol": s.solver.rtol,
                      "atol": s.solver.atol}
    assert (stated["t_final"], stated["sample_time"], stated["substeps"]) == (60, 0.02, 20)
    # compare takes no --scenario: its feedback default is its base's, not "the scenario's"
    assert helps["feedback"].endswith(f"default: {s.solver.feedback}"), helps["feedback"]
