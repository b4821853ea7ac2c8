"""Long commands: progress (a bar on a terminal, a plain line per 10 % elsewhere), `odin
montecarlo --resume DIR` continuing an interrupted set to exactly the numbers one whole run
gives, labels that tell convergence from the integrator's status, and the figures of `gains
check`, `gains tune` and `lyapunov` (their data checked against what the command reports)."""
import io
import json

import pytest

import numpy as np

from odin import cli, montecarlo, plots, progress
from odin.commands import montecarlo as montecarlo_cmd

MC = ["-n", "7", "--chunk", "2", "--t-final", "5", "--no-plot", "--no-progress", "--seed", "3"]


def _interrupt_after(monkeypatch, first_stopped):
    """run_chunk raises KeyboardInterrupt (as Ctrl-C does) from run ``first_stopped`` on."""
    real = montecarlo.run_chunk

    def stop(base, idx, *a, **k):
        if idx[0] >= first_stopped:
            raise KeyboardInterrupt
        return real(base, idx, *a, **k)
    monkeypatch.setattr(montecarlo, "run_chunk", stop)


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    out = tmp_path_factory.mktemp("mc") / "whole"
    assert montecarlo_cmd.main(MC + ["--out", str(out)]) == 0
    return (out / "summary.csv").read_bytes()


def test_resume_gives_the_numbers_of_one_run(tmp_path, monkeypatch, capsys, whole):
    out = tmp_path / "part"
    _interrupt_after(monkeypatch, 4)
    assert montecarlo_cmd.main(MC + ["--out", str(out)]) == 130
    monkeypatch.undo()
    meta = json.loads((out / "metadata.json").read_text())
    assert not meta["complete"] and meta["rows_written"] == 4
    assert montecarlo_cmd.main(["--resume", str(out)]) == 0
    assert (out / "summary.csv").read_bytes() == whole       # byte for byte
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["complete"] and meta["rows_written"] == 7
    assert meta["command"].endswith(f"--seed 3 --out {out}")  # the set's own command line
    text = capsys.readouterr().out
    assert f"7 runs (4 from {out}, 3 now)" in text


def test_resume_of_the_incomplete_copy_replaces_the_complete_previous(tmp_path, monkeypatch,
                                                                        capsys, whole):
    """With a complete set in --out, an interrupted sweep goes to --out.incomplete; resuming
    that folder completes the set into --out and removes the incomplete copy."""
    out = tmp_path / "mc"
    assert montecarlo_cmd.main(MC[:1] + ["3"] + MC[2:] + ["--out", str(out)]) == 0   # -n 3
    _interrupt_after(monkeypatch, 2)
    assert montecarlo_cmd.main(MC + ["--out", str(out)]) == 130
    monkeypatch.undo()
    inc = tmp_path / "mc.incomplete"
    assert json.loads((inc / "metadata.json").read_text())["rows_written"] == 2
    assert montecarlo_cmd.main(["--resume", str(inc), "--worst", "1"]) == 0
    assert (out / "summary.csv").read_bytes() == whole and not inc.exists()


def test_resume_refuses_what_would_change_the_numbers(tmp_path, monkeypatch, capsys):
    out = tmp_path / "part"
    _interrupt_after(monkeypatch, 2)
    assert montecarlo_cmd.main(MC + ["--out", str(out)]) == 130
    monkeypatch.undo()
    capsys.readouterr()
    for argv, says in ((["-n", "9"], "not -n"), (["--seed", "4"], "not --seed"),
                       (["--t-final", "6"], "not --t-final")):
        assert montecarlo_cmd.main(["--resume", str(out)] + argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "--resume takes the set's own options" in err, err
        assert says in err, err
    assert montecarlo_cmd.main(["--resume", str(tmp_path / "nowhere")]) == 2
    assert "not a Monte Carlo set" in capsys.readouterr().err
    assert montecarlo_cmd.main(["--resume", str(out)]) == 0          # untouched by the refusals
    assert montecarlo_cmd.main(["--resume", str(out)]) == 2
    assert "the set is complete (7 runs); nothing to resume" in capsys.readouterr().err



def test_resume_names_the_damaged_file_and_the_way_out(tmp_path, monkeypatch, capsys):
    """A summary.csv that is not UTF-8 is named as such (metadata.json is intact); a row
    added or mangled by hand is named by its line, and the message says what to do."""
    out = tmp_path / "part"
    _interrupt_after(monkeypatch, 2)
    assert montecarlo_cmd.main(MC + ["--out", str(out)]) == 130
    monkeypatch.undo()
    capsys.readouterr()
    csv_path = out / "summary.csv"
    good = csv_path.read_bytes()
    csv_path.write_bytes(good + b"\xff\xff")
    assert montecarlo_cmd.main(["--resume", str(out)]) == 2
    err = capsys.readouterr().err
    assert "summary.csv: not UTF-8 text" in err and "metadata.json" not in err, err
    csv_path.write_bytes(good + b"garbage,row\n")
    assert montecarlo_cmd.main(["--resume", str(out)]) == 2
    err = capsys.readouterr().err
    assert "summary.csv has 3 rows, metadata.json says 2" in err, err
    assert "run the sweep again without --resume" in err, err
    lines = good.decode().splitlines(keepends=True)
    csv_path.write_text(lines[0] + lines[1] + "x" + lines[2][1:])     # run index mangled
    assert montecarlo_cmd.main(["--resume", str(out)]) == 2
    err = capsys.readouterr().err
    assert "summary.csv line 3 is not a row of the sweep" in err, err
    csv_path.write_bytes(good)
    assert montecarlo_cmd.main(["--resume", str(out)]) == 0

def test_worst_cases_tell_convergence_from_the_integrator(tmp_path, capsys):
    """A run that does not converge within 5 s is 'NOT converged', whatever the integrator's
    status (here ok), and the two are labelled apart."""
    assert montecarlo_cmd.main(MC + ["--out", str(tmp_path / "o")]) == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("  run ")]
    assert lines and all("NOT converged, final max error" in ln and "(integrator: ok)" in ln
                         for ln in lines)
    assert not any(", ok;" in ln for ln in lines)


def test_progress_in_a_log_is_a_line_per_ten_percent():
    log = io.StringIO()
    with progress.Progress(1000, "montecarlo", "run", file=log) as bar:
        for _ in range(1000):
            bar.update(1)
    lines = log.getvalue().splitlines()
    assert [ln.split(":")[1].split("%")[0].strip() for ln in lines] == \
        [str(p) for p in range(10, 101, 10)]
    assert "\r" not in log.getvalue() and lines[-1].startswith("montecarlo: 100 % (1000/1000")
    # uneven steps: each line at the last 10 % passed, 100 % once
    log = io.StringIO()
    bar = progress.Progress(7, "x", "run", file=log)
    for n in (2, 2, 2, 1):
        bar.update(n)
    assert [ln.split("%")[0] for ln in log.getvalue().splitlines()] == \
        ["x:  20 ", "x:  50 ", "x:  80 ", "x: 100 "]
    quiet = io.StringIO()
    bar = progress.Progress(10, "x", "run", enabled=False, file=quiet)
    bar.update(10)
    assert quiet.getvalue() == ""


def test_progress_on_a_terminal_is_tqdms_bar():
    class Terminal(io.StringIO):
        def isatty(self):
            return True
    term = Terminal()
    with progress.Progress(4, "lyapunov", "row", file=term) as bar:
        assert bar.bar is not None and type(bar.bar).__module__.startswith("tqdm")
        bar.update(4)
    assert "\r" in term.getvalue() and "4/4" in term.getvalue()


def test_monte_carlo_logs_plain_lines(tmp_path, capsys):
    """Without --no-progress, stderr that is not a terminal (pytest's capture, a log file)
    gets plain lines."""
    argv = [a for a in MC if a != "--no-progress"] + ["--out", str(tmp_path / "o")]
    assert montecarlo_cmd.main(argv) == 0
    err = capsys.readouterr().err
    assert "\r" not in err and err.count("montecarlo: 100 %") == 1


def test_gains_check_figure_draws_every_mode(tmp_path, capsys):
    assert cli.main(["gains", "check", "--preset", "fast", "--out", str(tmp_path)]) == 0
    meta = json.loads((tmp_path / "metadata.json").read_text())
    assert "gains_check.png" in meta["files"]
    modes = meta["report"]["modes"]
    lam = np.array([complex(*v) for v in modes["line"]["eigenvalues"]])
    # the slowest mode reported is the eigenvalue of largest real part, its time constant
    assert modes["line"]["time_constant"] == pytest.approx(-1 / lam.real.max(), rel=1e-12)
    mu = np.array([complex(*v) for v in modes["circle"]["multipliers"]])
    assert modes["circle"]["time_constant"] == pytest.approx(
        -modes["circle"]["period"] / np.log(np.abs(mu).max()), rel=1e-12)
    # the figure shows exactly those eigenvalues and multipliers
    report = {seg: dict(m, eigenvalues=lam) if seg == "line" else dict(m, multipliers=mu)
              for seg, m in modes.items()}
    for seg in report:
        for k in ("eigenvalue", "multiplier"):
            if k in report[seg]:
                report[seg][k] = complex(*report[seg][k])
    fig = plots.gains_check_figure(report, "t")
    xs = np.sort(fig.axes[0].get_lines()[0].get_xdata())
    np.testing.assert_array_equal(xs, np.sort(lam.real))
    tau = fig.axes[2].get_lines()[0].get_ydata()
    assert tau[0] == pytest.approx(modes["line"]["time_constant"], rel=1e-12)
    assert cli.main(["gains", "check", "--preset", "fast", "--no-plot", "--out",
                     str(tmp_path)]) == 0
    assert not (tmp_path / "gains_check.png").exists()      # the stale figure is removed


@pytest.mark.slow
def test_gains_tune_figure(tmp_path, capsys):
    out = tmp_path / "t"
    assert cli.main(["gains", "tune", "--max-iter", "6", "--t-final", "10", "--objective",
                     "ise", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "iteration   0 of at most 6: objective" in text
    meta = json.loads((out / "metadata.json").read_text())
    assert "gains_tune.png" in meta["files"] and (out / "gains_tune.png").stat().st_size > 0


def test_lyapunov_progress_and_figure(tmp_path, capsys):
    """One progress line per 10 % of the rows on a log, and a figure whose points are the
    samples: the fraction of points below the bound 0 in each label is the table's."""
    out = tmp_path / "l"
    assert cli.main(["lyapunov", "-n", "40", "--scales", "1,0.1", "--t-final", "5",
                     "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "\r" not in err and err.count("lyapunov: 100 %") == 1
    meta = json.loads((out / "metadata.json").read_text())
    assert "lyapunov.png" in meta["files"]
    from odin import loader, lyapunov, params
    s = params.paper(t_final=5.0, feedback="state")
    samples = []
    rows = lyapunov.evaluate(loader.library("tanh"), s, 40, 0, 10.0, 1.0, samples)
    assert [r["fraction_negative"] for r in rows] == [float((v < 0).mean())
                                                      for *_, v in samples]
    assert [r["fraction_negative"] for r in rows] == [
        r["fraction_negative"] for r in meta["rows"] if r["scale"] == 1.0]
    fig = plots.lyapunov_figure(samples, "t")
    for a in fig.axes:
        for ln in a.get_lines():
            if ln.get_label().startswith("scale"):
                assert np.all(ln.get_ydata() < 0)          # the colour points: below 0
            elif ln.get_color() == "r":
                assert np.all(ln.get_ydata() >= 0)         # red: above the bound
