"""Hostile input, fifth round: scenario files read through one reader wherever they are read,
and a bad value of a scenario file named with the file (docs/reliability.md). Each test gives
the input as a user would and checks the exit code and the one-line message."""
import os

import pytest
from conftest import one_line_error

from odin import cli, mission, scenario
from odin.commands import montecarlo as montecarlo_cmd
from odin.commands import sim as sim_cmd

NOT_UTF8 = b'preset = "fast"\n# caf\xe9\n[draws]\n"sensors.sigma_x" = [0.0, 0.1]\n'


@pytest.mark.parametrize("read", [scenario.load_draws, mission.file_table, scenario.load,
                                  mission.load_scenario])
@pytest.mark.parametrize("content, says", [
    (NOT_UTF8, "not UTF-8 text (byte 21)"),
    (b"x" * (scenario.MAX_FILE_BYTES + 1), f"larger than {scenario.MAX_FILE_BYTES} bytes"),
    (b'[gains]\nk21 = 1.0\nk21 = 2.0\n',
     "not valid TOML: key 'k21' in [gains] is given twice (lines 2 and 3)"),
    (b"a = " + b"[" * 2000 + b"]" * 2000 + b"\n", "nested more than 32 tables or arrays"),
    # dotted headers nest without brackets: tomllib reads it, every later repr recursed
    (b"[draws." + b".".join([b"a"] * 3000) + b"]\nx = 1\n",
     "nested more than 32 tables or arrays"),
    (b"[solver]\ntau_rd_steps = [\n  [0.0, 1.0],\n  [5.0, 2.0],\n]\nx = 1\nx = 2\n",
     "not valid TOML: key 'x' in [solver] is given twice (lines 6 and 7)"),
    # a '#' inside a string starts no comment: cut there, '"[' read as an open array and
    # hid the later key; a quoted key holding '#' was no key at all
    (b'[solver]\nlabel = "[#"\nx = 1\nx = 2\n',
     "not valid TOML: key 'x' in [solver] is given twice (lines 3 and 4)"),
    (b'[solver]\n"a#b" = 1 # a comment\n"a#b" = 2\n',
     "not valid TOML: key 'a#b' in [solver] is given twice (lines 2 and 3)"),
])
def test_every_reader_of_a_scenario_file_checks_it(read, content, says, tmp_path):
    """The [draws] and [mission] tables were read again without load's checks: a file that
    is not UTF-8 was a UnicodeDecodeError (an internal error), an oversized one was read
    whole. Every reader now refuses each fault with the same message, naming the file."""
    f = tmp_path / "s.toml"
    f.write_bytes(content)
    with pytest.raises(scenario.ScenarioFileError) as e:
        read(f)
    assert str(e.value).startswith(f"{f}: ") and says in str(e.value), e.value


@pytest.mark.parametrize("name, content, says", [
    ("m.toml", NOT_UTF8, "--mission {f}: not UTF-8 text (byte 21)"),
    ("m.toml", b"waypoints = [[0, 0], [10, 0]\n",
     "--mission {f}: not valid TOML: "),
    ("m.csv", b"x" * (scenario.MAX_FILE_BYTES + 1), "--mission {f}: larger than"),
    ("m.csv", b"x,y\n0,0\n# caf\xe9\n", "--mission {f}: not UTF-8 text (byte 13); save the "
     "mission file as UTF-8"),
    ("nothere.toml", None, "--mission {f}: no such mission file"),
    ("adir", "dir", "--mission {f}: is a directory, not a mission file"),
    # a multi-line array's rows are not table headers ("key 'speeds' in [50.0, 0.0],]")
    ("m.toml", b"waypoints = [\n  [0.0, 0.0],\n  [50.0, 0.0],\n]\nspeeds = [3.0]\n"
     b"speeds = [2.0]\n",
     "--mission {f}: not valid TOML: key 'speeds' is given twice (lines 5 and 6)"),
    # a row that reads like a header on its own line
    ("m.toml", b"waypoints = [\n  [0.0, 0.0],\n  [50.0]\n]\nspeeds = [3.0]\nspeeds = [2.0]\n",
     "--mission {f}: not valid TOML: key 'speeds' is given twice (lines 5 and 6)"),
])
def test_a_mission_file_is_checked_by_the_same_reader(name, content, says, tmp_path):
    """--mission FILE: the same reader, its messages naming the option; invalid TOML still
    says what a mission file is."""
    f = tmp_path / name
    if content == "dir":
        f.mkdir()
    elif content is not None:
        f.write_bytes(content)
    with pytest.raises(mission.MissionError) as e:
        mission.load(f)
    assert str(e.value).startswith(says.format(f=f)), e.value
    if "TOML" in says:
        assert str(e.value).endswith("; a mission file is TOML or CSV (.csv)")


def test_a_fifo_as_a_mission_file_is_refused_at_once(tmp_path):
    """`--mission f.toml` where f.toml is a FIFO: open() blocked for ever. The call runs in a
    thread so that the test fails in seconds, not at the suite's time limit, if it blocks."""
    import threading
    f = tmp_path / "fifo.toml"
    os.mkfifo(f)
    said = []

    def load():
        try:
            mission.load(f)
        except mission.MissionError as e:
            said.append(str(e))
    t = threading.Thread(target=load, daemon=True)
    t.start()
    t.join(10)
    if t.is_alive():       # unblock the reader, then fail
        with open(f, "w"):
            pass
        pytest.fail("mission.load blocked on a FIFO")
    assert said == [f"--mission {f}: not a regular file (a device, a FIFO or a socket); give "
                    "the mission file itself"]


@pytest.mark.parametrize("text, line", [
    ("x,y\r0,0\r50,0\r", None),                 # classic Mac line ends: was a csv.Error
    ("x,y\r\n0,0\r\n50,0\r\n", None),
    ("x,y\n\n0,0\n\n50,abc\n", 5),            # the file's line, blank lines counted
])
def test_a_csv_mission_any_line_ends_and_the_files_line_numbers(text, line, tmp_path):
    f = tmp_path / "m.csv"
    f.write_bytes(text.encode())
    if line is None:
        assert mission.load(f).waypoints == ((0.0, 0.0), (50.0, 0.0))
    else:
        with pytest.raises(mission.MissionError, match=rf"--mission {f} line {line}: not "
                                                       r"numbers: 50,abc"):
            mission.load(f)


@pytest.mark.parametrize("table, says", [
    ('"sensors.sigma_x" = [1.0, 0.0]', "{f}: [draws] sensors.sigma_x needs finite lo <= hi: "
     "got [1.0, 0.0]"),
    ('"sensors.sigma_x" = [0.0, ' + ", ".join(["1.0"] * 5000) + "]",
     "{f}: [draws] sensors.sigma_x must be [lo, hi], got [0.0, 1.0, 1.0"),
    ('"sensors.foo" = [0.0, 1.0]', "{f}: [draws] 'sensors.foo=0.0:1.0': [sensors] has no "
     "numeric key 'foo'"),
])
def test_a_scenario_files_draws_are_named_as_the_files(table, says, tmp_path, capsys):
    """[draws] faults were labelled --draw (an option the user had not given), and a long
    value was echoed whole."""
    f = tmp_path / "d.toml"
    f.write_text(f"[draws]\n{table}\n")
    assert montecarlo_cmd.main(["--scenario", str(f), "-n", "2", "--no-progress",
                                "--no-plot"]) == 2
    err = one_line_error(capsys)
    assert err.startswith("error: " + says.format(f=f)) and len(err) < 300, err


@pytest.fixture
def nan_k4(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('preset = "fast"\n[gains]\nk4 = nan\n[solver]\nt_final = 0.01\ndt = 0.1\n')
    return f


def test_a_bad_value_of_a_scenario_file_names_the_file(nan_k4, capsys):
    """Validation runs on the merged scenario (file, then options), so its message named only
    the parameter: the user had to find which file set it."""
    assert sim_cmd.main(["--scenario", str(nan_k4), "--no-plot"]) == 2
    err = one_line_error(capsys)
    assert err == f"error: gains.k4 must be finite: got nan; set by [gains] k4 in {nan_k4}\n"


@pytest.mark.parametrize("options, says", [
    (["--gain", "k4=-1"], "error: gains.k4 must be positive and finite: got -1.0\n"),
    (["--gain", "k4=2", "--dt", "0.05"],
     "error: solver.dt = 0.05 s exceeds solver.t_final = 0.01 s\n"),
    # the file sets dt, the option the other side of the condition
    (["--gain", "k4=2", "--t-final", "0.02"],
     "error: solver.dt = 0.1 s exceeds solver.t_final = 0.02 s\n"),
])
def test_a_value_an_option_replaced_is_not_said_to_come_from_the_file(nan_k4, options, says,
                                                                       capsys):
    """The file sets k4, t_final and dt; a message that names a value an option set is the
    option's, even when the file set the other value it names."""
    assert sim_cmd.main(["--scenario", str(nan_k4), "--no-plot", *options]) == 2
    assert one_line_error(capsys) == says


def test_every_key_of_the_file_that_the_message_names_is_named(nan_k4, capsys):
    assert sim_cmd.main(["--scenario", str(nan_k4), "--no-plot", "--gain", "k4=2"]) == 2
    assert one_line_error(capsys) == ("error: solver.dt = 0.1 s exceeds solver.t_final = "
                                      f"0.01 s; set by [solver] dt, [solver] t_final in "
                                      f"{nan_k4}\n")


def test_a_message_that_names_an_option_given_is_the_options(tmp_path, capsys):
    """The wave-work cap names the file's sea.components and the options --t-final and
    --sample-time: with --t-final given the file is not blamed; without, it is."""
    f = tmp_path / "sea.toml"
    f.write_text('[solver]\nplant = "full"\n[controller]\nsample_time = 0.01\n'
                 "[sea]\nHs = 1.0\ncomponents = 10000\n")
    assert sim_cmd.main(["--scenario", str(f), "--no-plot", "--t-final", "100"]) == 2
    err = one_line_error(capsys)
    assert err.startswith("error: sea.components x controller periods") and "set by" not in err
    assert sim_cmd.main(["--scenario", str(f), "--no-plot"]) == 2
    assert one_line_error(capsys).endswith(f"; set by [sea] components in {f}\n")


def test_an_option_of_a_command_itself_is_not_the_files(tmp_path, capsys):
    """odin lyapunov's --rho1 sets weights.rho1 after the scenario is read; --rho1 0 was
    taken for 'not given' and ignored."""
    from odin.commands import lyapunov as lyapunov_cmd
    f = tmp_path / "w.toml"
    f.write_text("[weights]\nrho1 = 2.0\n")
    base = ["--scenario", str(f), "-n", "2", "--no-plot", "--no-progress"]
    assert lyapunov_cmd.main(base + ["--rho1", "1e13"]) == 2
    err = one_line_error(capsys)
    assert err.startswith("error: weights.rho1 must lie in") and "set by" not in err, err
    assert lyapunov_cmd.main(["-n", "2", "--no-plot", "--no-progress", "--rho1", "0"]) == 2
    assert one_line_error(capsys).startswith("error: weights.rho1 must lie in [1e-12, 1e+12]")


def test_a_mission_owns_only_the_fields_it_sets(tmp_path, capsys):
    """A [mission] sets the reference's inputs and start and the duration, not every
    [reference] key: the file's omega_ud = nan is the file's. mission.APPLIED lists the
    fields mission.apply changes (checked against what it changes)."""
    f = tmp_path / "m.toml"
    f.write_text('preset = "fast"\n[reference]\nomega_ud = nan\n[mission]\n'
                 "waypoints = [[0.0, 0.0], [50.0, 0.0]]\nspeeds = [3.0]\n")
    assert sim_cmd.main(["--scenario", str(f), "--no-plot"]) == 2
    assert one_line_error(capsys) == (f"error: reference.omega_ud must be finite: got nan; set "
                                      f"by [reference] omega_ud in {f}\n")
    import dataclasses
    from odin import params
    s = params.fast()
    s2, _ = mission.apply(s, mission.Mission(waypoints=((0.0, 0.0), (60.0, 20.0),
                                                        (0.0, 40.0)), speeds=(3.0, 3.5)))
    changed = {(g.name, k.name) for g in dataclasses.fields(s)
               for k in dataclasses.fields(getattr(s, g.name))
               if getattr(getattr(s, g.name), k.name) != getattr(getattr(s2, g.name), k.name)}
    declared = {(g, k) for g, keys in mission.APPLIED.items() for k in keys}
    assert changed <= declared and len(changed) >= 5, (changed, declared)


def test_the_file_is_named_through_every_command(nan_k4, capsys):
    """The file is named at the boundary every command passes (odin.cli), here for odin
    montecarlo, whose validation is its own."""
    assert montecarlo_cmd.main(["--scenario", str(nan_k4), "-n", "2", "--no-progress",
                                "--no-plot"]) == 2
    assert one_line_error(capsys).endswith(f"; set by [gains] k4 in {nan_k4}\n")


def test_a_message_on_a_key_the_file_does_not_set_is_left_as_it_is(tmp_path):
    """Only a key the file set, as read when the scenario was loaded (the file is not read
    again: it may have changed, or become a FIFO), and no option replaced, is attributed
    to it; a message that names none (a condition of the design) is left alone."""
    class Args:
        _scenario_file = tmp_path / "gone.toml"        # does not exist any more
        _scenario_tables = {"gains": {"k4": float("nan")}, "solver": {"dt": 0.1}}
        _options_set = {("solver", "t_final")}
        _argv = ["odin", "sim"]
    a = Args()
    f = a._scenario_file
    assert cli._set_in_file(a, "gains.k4 must be finite: got nan") == f"[gains] k4 in {f}"
    assert cli._set_in_file(a, "gains.k3 must be finite: got nan") is None
    assert cli._set_in_file(a, "solver.dt = 0.1 s exceeds solver.t_final = 0.01 s") is None
    assert cli._set_in_file(a, "condition (47) fails: ||(k21 + 1, k22 + 2)|| = 3") is None


def test_a_bad_draws_range_of_the_file_is_named_as_the_files(tmp_path, capsys):
    """A range of the file's [draws] that gives invalid runs named '--draw' (not given) and
    blamed the valid [sensors] key of the file."""
    f = tmp_path / "d.toml"
    f.write_text('[solver]\nt_final = 2.0\n[controller]\nsample_time = 0.05\n[sensors]\n'
                 'sigma_x = 0.1\n[draws]\n"sensors.sigma_x" = [-1.0, 0.5]\n')
    assert montecarlo_cmd.main(["--scenario", str(f), "-n", "2", "--no-progress",
                                "--no-plot"]) == 2
    err = one_line_error(capsys)
    assert err.startswith(f"error: {f}: [draws] sensors.sigma_x = [-1, 0.5]: the draw "
                          "sensors.sigma_x = ") and "--draw" not in err and "set by" not in err


def test_brackets_inside_strings_do_not_nest(tmp_path):
    f = tmp_path / "m.toml"
    f.write_text('name = "leg [a"\nwaypoints = [[0.0, 0.0], [50.0, 0.0]]\nspeeds = [3.0]\n'
                 "speeds = [2.0]\n")
    with pytest.raises(mission.MissionError, match="key 'speeds' is given twice "
                                                   r"\(lines 3 and 4\)"):
        mission.load(f)


def test_a_value_just_beyond_a_cap_is_not_printed_as_the_cap(capsys):
    """--t-final 1000001 read '= 1e+06 s exceeds the cap of 1e+06 s'; lyapunov -n 1000001
    '1.2e+07 sampled points, more than the cap of 1.2e+07'. By hand: 4 rows x 3 scales x
    1,000,001 = 12,000,012."""
    from odin import params
    assert [params.format_exact(x) for x in (1000001.0, 1e9, 0.1, 1000000.5, 60.0)] == \
        ["1000001", "1e+09", "0.1", "1000000.5", "60"]
    assert sim_cmd.main(["--t-final", "1000001", "--dt", "100", "--no-plot"]) == 2
    assert one_line_error(capsys).startswith("error: solver.t_final (--t-final) = 1000001 s "
                                             "exceeds the cap of 1e+06 s")
    from odin.commands import lyapunov as lyapunov_cmd
    assert lyapunov_cmd.main(["-n", "1000001", "--no-plot"]) == 2
    assert "= 12,000,012 sampled points, more than the cap of 12,000,000:" in \
        one_line_error(capsys)


def test_an_unknown_table_names_every_table_a_scenario_file_takes(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text("[gainz]\nk4 = 1.0\n")
    with pytest.raises(scenario.ScenarioFileError) as e:
        scenario.load(f)
    assert "'draws'" in str(e.value) and "'mission'" in str(e.value) and \
        "unknown key 'gainz'" in str(e.value)


def test_an_interrupt_while_a_chunk_is_written_keeps_file_and_count_equal(tmp_path,
                                                                          monkeypatch):
    """SIGTERM in a Monte Carlo once left 33 rows in summary.csv and rows_written 32 (a run of
    .ci/run): it landed between writing a chunk's rows and counting them. Here the signal is
    sent from inside the writing of the second chunk's second row; the whole chunk is then in
    the file and in the count, and the interrupt follows."""
    import csv
    import signal
    from odin import montecarlo, params
    sent = []

    class Writer(csv.DictWriter):
        def writerow(self, row):
            if row.get("run") == 5 and not sent:
                sent.append(True)
                os.kill(os.getpid(), signal.SIGINT)
            return super().writerow(row)
    monkeypatch.setattr(montecarlo.csv, "DictWriter", Writer)
    out, kept = tmp_path / "summary.csv", []
    with pytest.raises(KeyboardInterrupt):
        montecarlo.sweep(params.fast(t_final=1.0, dt=0.5), 8, 0, chunk=4, out_csv=out,
                         progress=False, into=kept)
    rows = list(csv.DictReader(open(out)))
    assert sent and len(rows) == len(kept) == 8, (len(rows), len(kept))


@pytest.mark.parametrize("missing", ["sympy", "casadi"])
def test_make_derive_without_its_packages_says_what_to_install(tmp_path, missing):
    """python -m derive (what make derive runs) where SymPy or CasADi is not installed: one
    line naming the package and the install command, exit 1, no traceback, nothing written."""
    import pathlib
    import subprocess
    import sys
    root = pathlib.Path(__file__).resolve().parent.parent
    out = tmp_path / "generated"
    code = (f"import sys, runpy; sys.modules[{missing!r}] = None; "
            f"sys.argv = ['derive', {str(out)!r}]; runpy.run_module('derive', run_name='__main__')")
    p = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 1, p.stderr
    assert "Traceback" not in p.stderr
    assert f"package {missing!r}" in p.stderr and "pip install -e '.[derive]'" in p.stderr
    assert not out.exists()
