"""Hostile input and failures, fourth round: what a review of a first-time user's session and
of the less exercised commands found (docs/reliability.md). Each test gives the input as a user
would and checks the exit code, the one-line message and what was (not) written."""
import json
import os
import pathlib
import re
import signal
import subprocess
import sys
import time

import pytest
from conftest import keep_interrupt_flag, one_line_error, staging_rows

from odin import app, errors, output
from odin.commands import app as app_cmd
from odin.commands import certificate as certificate_cmd
from odin.commands import compare as compare_cmd
from odin.commands import gains as gains_cmd
from odin.commands import montecarlo as montecarlo_cmd
from odin.commands import sim as sim_cmd

ROOT = pathlib.Path(__file__).resolve().parents[1]
MC = ["-n", "3", "--t-final", "2", "--no-plot", "--no-progress"]


# --- signals -------------------------------------------------------------------------------

SIGTERM_WITH_SIGINT_IGNORED = """
import os, signal, sys, time
from odin import errors
signal.signal(signal.SIGINT, signal.SIG_IGN)
seen = []
def main(argv):
    seen.append(signal.getsignal(signal.SIGINT) == signal.SIG_IGN)
    try:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)
    except KeyboardInterrupt:
        raise errors.Interrupted("2 of 9 rows kept in x.csv") from None
    print("SIGTERM did not stop the command")
rc = errors.run(main, [], prog="odin-test")
print(rc, seen, signal.getsignal(signal.SIGINT) == signal.SIG_IGN,
      signal.getsignal(signal.SIGTERM) == signal.SIG_DFL)
"""


def test_sigterm_is_handled_where_sigint_is_ignored():
    """A shell starts a background job (`cmd &`) with SIGINT ignored: SIGTERM must still end
    the command with exit 143 and its message, and SIGINT must stay ignored (in a process of
    its own: without the handler SIGTERM would end the test's process)."""
    p = subprocess.run([sys.executable, "-c", SIGTERM_WITH_SIGINT_IGNORED], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert p.stdout.strip() == "143 [True] True True", (p.returncode, p.stdout, p.stderr)
    assert p.stderr.strip() == "terminated: 2 of 9 rows kept in x.csv"


def test_sigterm_of_a_background_monte_carlo_keeps_its_rows(tmp_path):
    """`odin montecarlo ... &` then `kill -TERM`: exit 143, the message, the finished rows in
    --out marked incomplete, and the way to continue them."""
    out = tmp_path / "mc"
    cmd = [sys.executable, "-m", "odin", "montecarlo", "-n", "100000", "--chunk", "4",
           "--t-final", "20", "--dt", "0.5", "--no-progress", "--no-plot", "--out", str(out)]
    p = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, env=dict(os.environ, PYTHONUNBUFFERED="1"),
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        t_end = time.monotonic() + 180      # generous: a mutation run loads both cores
        while not staging_rows(tmp_path) and time.monotonic() < t_end and p.poll() is None:
            time.sleep(0.05)
        assert p.poll() is None, p.communicate()
        assert staging_rows(tmp_path), "no rows staged within 180 s"
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 143, err
    assert err.startswith("terminated: ") and "runs had finished" in err, err
    assert f"continue it with: odin montecarlo --resume {out}" in err
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["complete"] is False and meta["rows_written"] >= 8


# --- odin montecarlo -----------------------------------------------------------------------

@pytest.fixture(scope="module")
def stopped(tmp_path_factory):
    """An incomplete set (metadata.json complete false) to damage."""
    out = tmp_path_factory.mktemp("mc") / "set"
    assert montecarlo_cmd.main(MC + ["--out", str(out)]) == 0
    meta = json.loads((out / "metadata.json").read_text())
    meta["complete"] = False
    return out, meta


@pytest.mark.parametrize("damage, says", [
    (lambda m: {"complete": False}, "not a Monte Carlo set (metadata.json has no options"),
    (lambda m: [1, 2], "not a Monte Carlo set (metadata.json holds a list, not a table)"),
    (lambda m: dict(m, options={k: v for k, v in m["options"].items() if k != "gain"}),
     "not a Monte Carlo set (metadata.json has no gain)"),
    (lambda m: dict(m, options=dict(m["options"], n="many")),
     "metadata.json's options do not parse (odin montecarlo: argument -n: invalid int value"),
    (lambda m: dict(m, command=None), "metadata.json has no command"),
    (lambda m: dict(m, command="odin montecarlo 'x"),
     "metadata.json's options do not parse (No closing quotation)"),
    (lambda m: dict(m, options=dict(m["options"], vary_gains=None)),
     "metadata.json: vary_gains of the wrong type"),
    (lambda m: dict(m, complete="false"), "metadata.json: complete of the wrong type"),
    (lambda m: dict(m, rows_written="3"), "metadata.json: rows_written of the wrong type"),
    (lambda m: dict(m, options=dict(m["options"], n=2)), "3 rows are kept of a set of -n 2 runs"),
])
def test_resume_of_a_damaged_set_is_refused(damage, says, stopped, tmp_path, capsys):
    """Damaged or edited sets: a missing key, another shape, a command line that does not
    split, a switch stored as null or 2 (it would have turned --vary-gains on from the resumed
    rows on), a row count or completeness in text, more rows than runs."""
    src, meta = stopped
    d = tmp_path / "set"
    d.mkdir()
    (d / "summary.csv").write_bytes((src / "summary.csv").read_bytes())
    (d / "metadata.json").write_text(json.dumps(damage(meta)))
    assert montecarlo_cmd.main(["--resume", str(d)]) == 2
    err = one_line_error(capsys)
    assert f"--resume {d}: " in err and says in err, err


def test_a_scenario_named_like_an_option_reruns_and_resumes(tmp_path, capsys, monkeypatch):
    """A scenario file -s.toml: the printed re-run command and --resume pass it as
    --scenario=-s.toml, which parses back to the same file."""
    import shlex
    monkeypatch.chdir(tmp_path)
    (tmp_path / "-s.toml").write_text((ROOT / "scenarios" / "fast.toml").read_text())
    argv = ["-n", "3", "--scenario=-s.toml", "--t-final", "2", "--worst", "1", "--no-plot",
            "--no-progress", "--out", "mc"]
    assert montecarlo_cmd.main(argv) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if "re-run:" in ln)
    words = shlex.split(line.split("re-run:", 1)[1])
    assert "--scenario=-s.toml" in words
    assert montecarlo_cmd.main(words[2:]) == 0
    meta = json.loads((tmp_path / "mc" / "metadata.json").read_text())
    meta["complete"] = False
    (tmp_path / "mc" / "metadata.json").write_text(json.dumps(meta))
    assert montecarlo_cmd.main(["--resume", "mc"]) == 0


def test_a_count_of_runs_beyond_a_float_is_refused_by_the_cap(tmp_path, capsys):
    assert montecarlo_cmd.main(["-n", "3" + "0" * 320, "--out", str(tmp_path / "mc")]) == 2
    err = one_line_error(capsys)
    assert "-n 3e320 runs exceed the cap of 10,000,000" in err and "3e305 EB" in err


def test_worst_0_prints_no_empty_heading(tmp_path, capsys):
    assert montecarlo_cmd.main(MC + ["--worst", "0", "--out", str(tmp_path / "mc")]) == 0
    assert "worst cases" not in capsys.readouterr().out


# --- paths ---------------------------------------------------------------------------------

@pytest.mark.parametrize("argv, says", [
    (["--out", ""], "argument --out: an empty path: give a file or folder name"),
    (["--scenario", ""], "--scenario: an empty name: give a .toml file or a shipped scenario"),
    (["--scenario", os.devnull], f"--scenario {os.devnull}: not a regular file"),
    (["--mission", ""], "argument --mission: an empty path"),
])
def test_empty_and_special_paths_are_refused(argv, says, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert sim_cmd.main(argv + ["--no-plot"]) == 2
    assert says in one_line_error(capsys)
    assert list(tmp_path.iterdir()) == []         # nothing written into the current folder


def test_an_output_folder_below_a_file_names_the_file(tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    assert sim_cmd.main(["--no-plot", "--out", str(tmp_path / "afile" / "sim")]) == 2
    assert f"{tmp_path / 'afile'} is a file, not a folder" in one_line_error(capsys)
    with pytest.raises(errors.InputError, match="is a file, not a folder"):
        output.check_file_writable(tmp_path / "afile" / "x" / "saved.toml", "--save")


@pytest.mark.parametrize("out, says", [
    ("afile/../realdir/x", "afile is a file, not a folder"),
    ("broken/x", "broken is a broken link (to "),
    ("broken", "broken is a broken link (to "),
])
def test_the_way_to_an_output_folder_is_walked_as_written(out, says, tmp_path, capsys,
                                                         monkeypatch):
    """'afile/../realdir' passes through the file afile (the system does not normalize it
    away); a link to nothing is said to be one."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("x")
    (tmp_path / "realdir").mkdir()
    (tmp_path / "broken").symlink_to(tmp_path / "nowhere" / "dir")
    assert sim_cmd.main(["--no-plot", "--out", out]) == 2
    assert says in one_line_error(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "broken", "realdir"]


def test_the_table_says_no_such_segment_without_a_circle(tmp_path, capsys):
    f = tmp_path / "line.toml"
    f.write_text("[reference]\ntau_rd_steps = [[0.0, 0.0]]\n")
    assert gains_cmd.main(["table", str(f), "--out", str(tmp_path / "t")]) == 0
    (row,) = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith(f"| {f} |")]
    assert row.split(" | ")[2] == "no such segment" and "nan" not in row


# --- odin gains ----------------------------------------------------------------------------

@pytest.mark.parametrize("value", ["2147483648", "4294967297", "99999999999999999999"])
def test_max_iter_beyond_ipopts_integer_is_refused(value, tmp_path, capsys):
    assert gains_cmd.main(["tune", "--max-iter", value, "--out", str(tmp_path / "t")]) == 2
    err = one_line_error(capsys)
    assert f"--max-iter must be 1 .. 2147483647" in err and f"got {value}" in err


def test_gains_table_says_what_it_wrote(tmp_path, capsys):
    out = tmp_path / "gt"
    assert gains_cmd.main(["table", "fast", "--out", str(out)]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == f"wrote {out / 'metadata.json'}"


# --- the extras ----------------------------------------------------------------------------

def _hide(monkeypatch, *modules):
    import importlib.util
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name.split(".")[0] in modules
                        else real(name, *a))
    for m in modules:
        monkeypatch.setitem(sys.modules, m, None)


@pytest.mark.parametrize("main, argv, hidden, extra", [
    (certificate_cmd.main, [], ("cvxpy",), "sdp"),
    (compare_cmd.main, ["--budget", "1"], ("scipy",), "compare"),
    (montecarlo_cmd.main, MC + ["--scheduler", "tcp://127.0.0.1:1"], ("dask",), "dask"),
    (sim_cmd.main, ["--no-plot", "--format", "netcdf"], ("xarray",), "netcdf"),
    (app_cmd.main, [], ("bokeh",), "app"),
])
def test_a_missing_extra_is_named_with_its_install_command(main, argv, hidden, extra,
                                                           tmp_path, capsys, monkeypatch):
    """The command that installs the extra works for a wheel user, not only in a clone; and
    nothing is written (odin app made its folder first)."""
    _hide(monkeypatch, *hidden)
    out = tmp_path / "o"
    assert main(argv + ["--out", str(out)]) == 2
    err = one_line_error(capsys)
    assert f"pip install 'odin-navigator[{extra}]' (in a clone: pip install -e '.[{extra}]')" \
        in err, err
    assert not out.exists()


def test_the_fmu_headers_name_the_extra(monkeypatch):
    from odin import fmu
    monkeypatch.setitem(sys.modules, "fmpy", None)
    with pytest.raises(errors.InputError, match=r"pip install 'odin-navigator\[fmi\]'"):
        fmu.fmi_headers()


# --- the design page -----------------------------------------------------------------------

def test_the_page_writes_counts_not_300_digits():
    from odin import params
    s = params.paper().replace(controller={"sample_time": 1e-300})
    with pytest.raises(app.AppError) as e:
        app.work_cap(s)
    assert "gives 6e+301 controller samples" in str(e.value)
    assert len(str(e.value)) < 300


def test_the_page_names_its_departure_field_not_an_option():
    with pytest.raises(errors.InputError) as e:
        app.build_run({}, ["sensors.no_such_key=1"])
    assert str(e.value).startswith("departure: unknown key 'no_such_key' in [sensors]")


def test_a_stopped_tuning_says_its_last_iterate(tmp_path, monkeypatch, capsys):
    """Ctrl-C during `gains tune`: nothing is written (the result is not a tuned one), but the
    iterations already computed are not lost: the message gives the last iterate at full
    precision, as options that run it."""
    from odin import gains

    def stopped_tune(s, *a, progress=None, **k):
        progress(0, 366.5, [0.5, 1.0, 4.0, 8.0])
        progress(1, 318.46, [0.61234567891, 1.5, 4.25, 8.125])
        errors._INTERRUPT.set()          # what the SIGINT handler does; IPOPT then returns
        return s, {"status": "User_Requested_Stop", "iterations": 1, "objective": 0.0,
                   "objective_start": 366.5}
    monkeypatch.setattr(gains, "tune", stopped_tune)
    monkeypatch.setattr(errors, "watching_sigint", keep_interrupt_flag)
    out = tmp_path / "o"
    try:
        rc = gains_cmd.main(["tune", "--out", str(out), "--no-plot"])
    finally:
        errors._INTERRUPT.clear()
    err = capsys.readouterr().err
    assert rc == 130 and err.count("\n") == 1, err
    assert "after 1 iterations (objective 366.5 -> 318.46) the last iterate" in err
    assert ("--gain k11=0.61234567891 --gain k12=0.61234567891 --gain k21=1.5 --gain k22=1.5 "
            "--gain k3=4.25 --gain k4=8.125") in err
    assert not out.exists()


def test_an_interrupt_inside_a_finalizer_prints_no_traceback(monkeypatch):
    """Ctrl-C whose KeyboardInterrupt the handler raises inside a __del__ or a weak-reference
    callback: Python can only report it (sys.unraisablehook: "Exception ignored in ...", a
    traceback) and drops it. While a command watches, it is not reported but raised again in
    the main thread once the finalizer has returned (a server's loop would run on otherwise).
    Other exceptions there still reach the hook."""
    reported = []
    monkeypatch.setattr(sys, "unraisablehook", lambda u: reported.append(type(u.exc_value)))
    monkeypatch.setattr(signal, "getsignal", signal.getsignal)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)   # even under nohup

    class Stops:
        def __del__(self):
            raise KeyboardInterrupt

    class Fails:
        def __del__(self):
            raise ValueError("a real error in a finalizer")
    try:
        with errors.watching_sigint():
            errors._INTERRUPT.set()
            try:
                with pytest.raises(KeyboardInterrupt):
                    Stops()
                    for _ in range(400):       # the interrupt comes back here
                        time.sleep(0.005)
                assert reported == []
                Fails()
                assert reported == [ValueError]
            finally:
                errors._INTERRUPT.clear()
        Stops()           # outside a watch: reported as Python reports it
        assert reported == [ValueError, KeyboardInterrupt]
    finally:
        signal.signal(signal.SIGINT, previous)


def test_tuned_gains_that_diverge_on_the_circle_are_not_written(tmp_path, monkeypatch, capsys):
    """A tuning result that satisfies (47) but whose loop diverges near the circle (k3 =
    1e-4: Floquet multiplier 1.016, tests/test_gains.py) is refused: exit 1, nothing
    written."""
    from odin import gains

    def tune_to_small_k3(s, *a, **k):
        return s.replace(gains={"k3": 1e-4}), {"status": "Solve_Succeeded", "iterations": 5,
                                               "objective": 1.0, "objective_start": 2.0}
    monkeypatch.setattr(gains, "tune", tune_to_small_k3)
    out, saved = tmp_path / "o", tmp_path / "tuned.toml"
    assert gains_cmd.main(["tune", "--out", str(out), "--no-plot", "--save", str(saved)]) == 1
    err = capsys.readouterr().err
    assert "the tuned gains satisfy (47) but the loop linearized on the circle diverges" in err
    assert not out.exists() and not saved.exists()


@pytest.mark.parametrize("cc, says", [("/", "not an executable file"),
                                      ("/nonexistent/cc", "not an executable file"),
                                      ("no-such-compiler-xyz", "not found on PATH")])
def test_a_cc_that_is_no_compiler_is_named_as_such(cc, says, monkeypatch):
    from odin import loader
    monkeypatch.setenv("CC", cc)
    with pytest.raises(loader.CompileError, match=f"CC={cc!r} is set but {says}; unset CC"):
        loader.find_compiler()


def test_a_cc_with_arguments_is_named_as_such(monkeypatch):
    """CC='gcc -m64' was 'not found on PATH', which misstates why."""
    from odin import loader
    monkeypatch.setenv("CC", "sh -c true")      # sh is on every PATH the tests run on
    with pytest.raises(loader.CompilerSettingError, match=re.escape(
            "CC='sh -c true' is a command with arguments: odin runs $CC alone, with its own "
            "options; set CC to the compiler alone (e.g. CC=sh) or unset it")):
        loader.find_compiler()


def test_a_cc_that_is_no_compiler_is_bad_input_exit_2(tmp_path, monkeypatch, capsys):
    """A set $CC that names nothing is the user's setting, so exit 2 (bad input), not 1; and
    no fallback to another compiler or the serialized functions."""
    from odin import cli
    monkeypatch.setenv("CC", str(tmp_path / "no-cc"))
    monkeypatch.setenv("ODIN_CACHE", str(tmp_path / "cache"))   # nothing compiled yet
    from odin import loader
    loader.library.cache_clear()          # nor loaded in this process
    assert cli.main(["sim", "--t-final", "1", "--no-plot", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert f"error: CC='{tmp_path / 'no-cc'}' is set but not an executable file; unset CC" in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("argv, says", [
    (["lyapunov", "-n", "1" + "0" * 400],
     "= 1e401 sampled points, more than the cap of 12,000,000: they would take about "
     "more than 1e300 s"),
    (["certificate", "--phases", "1" + "0" * 400],
     "--phases 1e400 exceeds the cap of 10,000: the SDPs and the exact check of the circle "
     "would take about more than 1e300 B of memory"),
])
def test_work_caps_take_an_integer_beyond_a_float(argv, says, tmp_path, capsys):
    """A count of 401 digits was an OverflowError (an internal error) in the estimate."""
    from odin import cli
    assert cli.main(argv + ["--out", str(tmp_path / "o")]) == 2
    assert says in one_line_error(capsys)
