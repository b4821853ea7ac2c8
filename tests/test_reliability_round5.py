"""Hostile input, fifth round: scenario files read through one reader wherever they are read,
and a bad value of a scenario file named with the file (docs/reliability.md). Each test gives
the input as a user would and checks the exit code and the one-line message."""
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
    (b"a = " + b"[" * 2000 + b"]" * 2000 + b"\n", "nested too deeply"),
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
    ("nothere.toml", None, "--mission {f}: no such mission file"),
    ("adir", "dir", "--mission {f}: is a directory, not a mission file"),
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
    assert err == f"error: gains.k4 must be finite: got nan (set by [gains] k4 in {nan_k4})\n"


@pytest.mark.parametrize("options, says", [
    (["--gain", "k4=-1"], "error: gains.k4 must be positive and finite: got -1.0\n"),
    (["--gain", "k4=2", "--dt", "0.05"],
     "error: solver.dt = 0.05 s exceeds solver.t_final = 0.01 s\n"),
])
def test_a_value_an_option_replaced_is_not_said_to_come_from_the_file(nan_k4, options, says,
                                                                       capsys):
    """The file sets k4 and dt; an option that replaces one of them owns the message."""
    assert sim_cmd.main(["--scenario", str(nan_k4), "--no-plot", *options]) == 2
    assert one_line_error(capsys) == says


def test_the_file_is_named_through_every_command(nan_k4, capsys):
    """The file is named at the boundary every command passes (odin.cli), here for odin
    montecarlo, whose validation is its own."""
    assert montecarlo_cmd.main(["--scenario", str(nan_k4), "-n", "2", "--no-progress",
                                "--no-plot"]) == 2
    assert f"(set by [gains] k4 in {nan_k4})" in one_line_error(capsys)


def test_a_message_on_a_key_the_file_does_not_set_is_left_as_it_is(nan_k4):
    """Only a key the file sets, and no option replaced, is attributed to it; a message that
    does not begin with a parameter (a condition of the design) is left alone."""
    class Args:
        _scenario_file = nan_k4
        _options_set = {("solver", "dt")}
    a = Args()
    assert cli._set_in_file(a, "gains.k4 must be finite: got nan") == f"[gains] k4 in {nan_k4}"
    assert cli._set_in_file(a, "gains.k3 must be finite: got nan") is None
    assert cli._set_in_file(a, "solver.dt = 0.1 s exceeds solver.t_final = 0.01 s") is None
    assert cli._set_in_file(a, "condition (47) fails: gains.k4 ...") is None


def test_the_certificate_library_refuses_what_its_command_refuses():
    """odin.certificate.family (every caller of certify passes it) checks the loads and the
    phases itself: a Python caller with a true load on its bound got H at a state that does
    not exist (every estimate at a true load the observers cannot hold), with only a warning,
    and --phases' bounds were the command's alone."""
    from odin import certificate, lyapunov, params
    s = params.paper()
    on_bound = s.replace(loads={"tau_Eu": s.bounds.tau_Eu_max})
    with pytest.raises(lyapunov.LoadOutsideBoundsError, match=r"loads.tau_Eu = .* lies on the "
                       r"upper end of its bounds"):
        certificate.family(certificate.Case(on_bound, "state", "line"))
    for n, says in ((3, "--phases must be a whole number >= 4: got 3"),
                    (True, "--phases must be a whole number >= 4: got True"),
                    (10_001, "--phases 10,001 exceeds the cap of 10,000")):
        with pytest.raises(params.ParameterError) as e:
            certificate.family(certificate.Case("paper", "state", "circle"), n_phases=n)
        assert str(e.value).startswith(says), e.value
