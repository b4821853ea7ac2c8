"""odin montecarlo --resume: the runs still to do run the scenario the set recorded (not the
--scenario file as it is now, nor wherever a relative path leads from here); a summary.csv
whose last row was cut short by an interrupted write has that row dropped and run again; a
damaged row is named by its line; and --vary-gains refuses a --gain for a gain it draws."""
import json

import pytest

from odin import montecarlo
from odin.commands import montecarlo as montecarlo_cmd

MC = ["-n", "7", "--chunk", "2", "--t-final", "5", "--no-plot", "--no-progress", "--seed", "3"]
SCENARIO = 'preset = "fast"\n[gains]\nk4 = 8.0\n'


def _stopped(monkeypatch, argv, out, first_stopped=4):
    """The sweep ``argv`` stopped as Ctrl-C stops it (run_chunk raising KeyboardInterrupt from
    run ``first_stopped`` on), its rows kept incomplete in ``out``."""
    real = montecarlo.run_chunk

    def stop(base, idx, *a, **k):
        if idx[0] >= first_stopped:
            raise KeyboardInterrupt
        return real(base, idx, *a, **k)
    with monkeypatch.context() as m:
        m.setattr(montecarlo, "run_chunk", stop)
        assert montecarlo_cmd.main(argv + ["--out", str(out)]) == 130
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["complete"] is False and meta["rows_written"] == first_stopped


def _column(path, name):
    lines = path.read_text().splitlines()
    i = lines[0].split(",").index(name)
    return [ln.split(",")[i] for ln in lines[1:]]


def _one_line(err):
    return [ln for ln in err.splitlines() if ln.startswith("error: ")]


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    """summary.csv of one uninterrupted run of the sweep, with and without SCENARIO."""
    d = tmp_path_factory.mktemp("whole")
    (d / "s.toml").write_text(SCENARIO)
    assert montecarlo_cmd.main(MC + ["--out", str(d / "plain")]) == 0
    assert montecarlo_cmd.main(MC + ["--scenario", str(d / "s.toml"),
                                     "--out", str(d / "file")]) == 0
    return {"plain": (d / "plain" / "summary.csv").read_bytes(),
            "file": (d / "file" / "summary.csv").read_bytes()}


def test_resume_runs_the_recorded_scenario_not_the_changed_file(tmp_path, monkeypatch,
                                                                 capsys, whole):
    scen, out = tmp_path / "s.toml", tmp_path / "part"
    scen.write_text(SCENARIO)
    _stopped(monkeypatch, MC + ["--scenario", str(scen)], out)
    scen.write_text(SCENARIO.replace("8.0", "20.0"))      # edited before the resume
    capsys.readouterr()
    assert montecarlo_cmd.main(["--resume", str(out)]) == 0
    err = capsys.readouterr().err
    assert (out / "summary.csv").read_bytes() == whole["file"]       # byte for byte
    assert set(_column(out / "summary.csv", "k4")) == {"8.0"}
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["complete"] is True and meta["scenario"]["gains"]["k4"] == 8.0
    assert f"the set's scenario file {scen} now gives another scenario" in err, err
    assert "the runs still to do run the scenario recorded in" in err, err


def test_resume_from_another_folder_with_a_relative_scenario(tmp_path, monkeypatch, capsys,
                                                             whole):
    (tmp_path / "sc").mkdir()
    (tmp_path / "sc" / "s.toml").write_text(SCENARIO)
    (tmp_path / "elsewhere").mkdir()
    out = tmp_path / "part"
    monkeypatch.chdir(tmp_path)
    _stopped(monkeypatch, MC + ["--scenario", "sc/s.toml"], out)
    monkeypatch.chdir(tmp_path / "elsewhere")
    capsys.readouterr()
    assert montecarlo_cmd.main(["--resume", str(out)]) == 0
    err = capsys.readouterr().err
    assert (out / "summary.csv").read_bytes() == whole["file"]
    assert "sc/s.toml cannot be read from here (no such file" in err, err
    assert "error" not in err, err
    # an unchanged file, read from where it was given, is not remarked on
    monkeypatch.chdir(tmp_path)
    out2 = tmp_path / "part2"
    _stopped(monkeypatch, MC + ["--scenario", "sc/s.toml"], out2)
    capsys.readouterr()
    assert montecarlo_cmd.main(["--resume", str(out2)]) == 0
    assert "warning" not in capsys.readouterr().err
    assert (out2 / "summary.csv").read_bytes() == whole["file"]


@pytest.mark.parametrize("cut", [50, 1])
def test_resume_reruns_a_last_row_cut_short(cut, tmp_path, monkeypatch, capsys, whole):
    """The last row without its end of line (50 bytes lost, or only the LF): what a write
    stopped by SIGKILL or a power cut leaves. It is dropped, said, and run again."""
    out = tmp_path / "part"
    _stopped(monkeypatch, MC, out)
    csv_path = out / "summary.csv"
    good = csv_path.read_bytes()
    csv_path.write_bytes(good[:-cut])
    capsys.readouterr()
    assert montecarlo_cmd.main(["--resume", str(out)]) == 0
    got = capsys.readouterr()
    assert csv_path.read_bytes() == whole["plain"]
    assert "summary.csv line 5, the last, is cut short" in got.err, got.err
    assert "it is dropped and its run 3 is run again, the 3 rows before it kept" in got.err
    assert f"7 runs (3 from {out}, 4 now)" in got.out, got.out


def test_resume_names_a_row_short_of_fields(tmp_path, monkeypatch, capsys):
    """A row that ends its line but lacks fields (csv fills them with None) is not a row of
    the sweep, wherever it is: named by its line, exit 2, the set untouched."""
    out = tmp_path / "part"
    _stopped(monkeypatch, MC, out)
    csv_path = out / "summary.csv"
    good = csv_path.read_text()
    lines = good.splitlines(keepends=True)
    for n in (3, 5):        # a middle row, the last row
        short = lines[:n - 1] + [lines[n - 1].rsplit(",", 3)[0] + "\n"] + lines[n:]
        csv_path.write_text("".join(short))
        capsys.readouterr()
        assert montecarlo_cmd.main(["--resume", str(out)]) == 2
        err = capsys.readouterr().err
        assert _one_line(err) == [f"error: --resume {out}: summary.csv line {n} is not a row "
                                  "of the sweep; the set was changed after it was written: "
                                  "run the sweep again without --resume"], err
        assert csv_path.read_text() == "".join(short)
    csv_path.write_text(good)
    assert montecarlo_cmd.main(["--resume", str(out)]) == 0


@pytest.mark.parametrize("damage, says", [
    (lambda m: {k: v for k, v in m.items() if k != "scenario"},
     "not a Monte Carlo set (metadata.json has no scenario)"),
    (lambda m: {k: v for k, v in m.items() if k != "draws"},
     "not a Monte Carlo set (metadata.json has no draws)"),
    (lambda m: dict(m, scenario=dict(m["scenario"], gains={"k99": 1.0})),
     "metadata.json's scenario is not one the sweep can run (scenario: unknown key 'k99'"),
    (lambda m: dict(m, scenario=dict(m["scenario"], gains=dict(m["scenario"]["gains"],
                                                               k4=-1.0))),
     "metadata.json's scenario is not one the sweep can run (gains.k4"),
    (lambda m: dict(m, draws=[["sensors", "sigma_x", 0.0]]),
     "metadata.json's scenario is not one the sweep can run (draws: "),
    (lambda m: dict(m, draws=[["sensors", "sigma_x", 0.0, 0.5]]),
     "summary.csv line 1 is not the header of the sweep"),
    # the options the re-run lines repeat against the scenario the set ran: a NaN resumed,
    # wrote NaN into metadata.json and printed re-run lines with --t-final nan; another
    # number printed lines that run other runs than the rows'
    (lambda m: dict(m, options=dict(m["options"], t_final=float("nan"))),
     "metadata.json's options and its scenario disagree (--t-final nan against "
     "solver.t_final = 5.0)"),
    (lambda m: dict(m, options=dict(m["options"], t_final=6.0)),
     "metadata.json's options and its scenario disagree (--t-final 6.0 against "
     "solver.t_final = 5.0)"),
    (lambda m: dict(m, options=dict(m["options"], gain=[["k4", 9.0]])),
     "metadata.json's options and its scenario disagree (--gain k4=9.0 against gains.k4 = "),
])
def test_resume_checks_the_recorded_scenario(damage, says, tmp_path, monkeypatch, capsys):
    out = tmp_path / "part"
    _stopped(monkeypatch, MC, out)
    meta = json.loads((out / "metadata.json").read_text())
    (out / "metadata.json").write_text(json.dumps(damage(meta)))
    capsys.readouterr()
    assert montecarlo_cmd.main(["--resume", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(_one_line(err)) == 1 and f"--resume {out}: {says}" in err, err


@pytest.mark.parametrize("gain", ["k11", "k12", "k21", "k22", "k3", "k4"])
def test_vary_gains_refuses_a_gain_it_draws(gain, tmp_path, capsys):
    out = tmp_path / "mc"
    for extra in ([], ["--rerun", "1"]):
        assert montecarlo_cmd.main(MC + ["--vary-gains", "--gain", f"{gain}=3",
                                         "--out", str(out)] + extra) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1, err
        assert err.startswith(f"error: --gain {gain}=3 cannot act with --vary-gains, which "
                              "draws k11, k12, k21, k22, k3, k4 in every run"), err
        assert not out.exists()


def test_vary_gains_takes_a_gain_it_does_not_draw(tmp_path):
    out = tmp_path / "mc"
    assert montecarlo_cmd.main(MC + ["--vary-gains", "--gain", "kEl1=6", "--out",
                                     str(out)]) == 0
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["scenario"]["gains"]["kEl1"] == 6.0
    assert len(set(_column(out / "summary.csv", "k4"))) == 7      # drawn, one per run


def test_resume_of_a_set_with_a_gain_vary_gains_overrode(tmp_path, monkeypatch, capsys):
    """A set started before the refusal with --vary-gains --gain k4=3: resuming it is
    refused, naming both and the gain (its re-run commands would now be refused)."""
    out = tmp_path / "part"
    _stopped(monkeypatch, MC + ["--vary-gains"], out)
    meta = json.loads((out / "metadata.json").read_text())
    meta["options"]["gain"] = [["k4", 3.0]]
    (out / "metadata.json").write_text(json.dumps(meta))
    capsys.readouterr()
    assert montecarlo_cmd.main(["--resume", str(out)]) == 2
    err = capsys.readouterr().err
    assert _one_line(err) and err.startswith(f"error: --resume {out}: the set was started with "
                                             "--vary-gains and --gain k4=3"), err


def test_resume_of_a_folder_it_cannot_write_says_what_to_do(tmp_path, monkeypatch, capsys):
    """It said '--out DIR: the folder is not writable; choose another one', but --out cannot
    be given with --resume (the tests may run as root: the permission is taken away here)."""
    import os
    from odin import output
    out = tmp_path / "part"
    _stopped(monkeypatch, MC, out)
    real = os.access
    monkeypatch.setattr(output.os, "access",
                        lambda p, mode: False if str(p) == str(out) else real(p, mode))
    capsys.readouterr()
    assert montecarlo_cmd.main(["--resume", str(out)]) == 2
    assert _one_line(capsys.readouterr().err) == [
        f"error: --resume {out}: the folder is not writable; make it writable, or copy the set "
        "to a writable place and resume the copy"]
