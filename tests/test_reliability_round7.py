"""Hostile input, seventh round: options that contradicted each other without a word, errors
that lost the file, a shipped name hidden by a folder, and the embedded scripts' tracebacks.
Each test gives the input as a user would and checks the exit code and the message."""
import pathlib
import sys

import pytest
from conftest import one_line_error

from odin import cli
from odin.commands import compare as compare_cmd
from odin.commands import sim as sim_cmd

ROOT = pathlib.Path(__file__).resolve().parent.parent
QUICK = ["--budget", "0", "-n", "0", "--t-final", "2", "--no-plot"]


@pytest.fixture(scope="module", autouse=True)
def _compiled_before_stderr_is_read(lib):
    """The compiled libraries built before any test reads stderr: with a cold cache the first
    build prints 'compiling generated C once' there, before the line the tests check."""
    from odin import guidance_c, integrate
    integrate.available()
    guidance_c.available()


@pytest.mark.parametrize("option, value", [("--scenarios", "nominal,,noise"),
                                           ("--contenders", "paper,"),
                                           ("--boundaries", ",sample_time")])
def test_an_empty_name_in_a_list_is_refused(option, value, capsys, tmp_path):
    """'nominal,,noise' ran nominal and noise, where ',' alone was refused: an empty name is
    a typo either way."""
    assert compare_cmd.main([option, value, *QUICK, "--out", str(tmp_path / "o")]) == 2
    assert one_line_error(capsys).startswith(f"error: {option} {value}: an empty name in the "
                                             "list; give the names separated by single commas")
    assert not (tmp_path / "o").exists()


def test_boundaries_for_no_contender_that_has_them_is_refused(capsys, tmp_path):
    """--boundaries sample_time --contenders nmpc ran, exit 0, and wrote a boundaries.csv of
    its header only: the boundaries are bisected for paper and pid-los."""
    assert compare_cmd.main(["--boundaries", "sample_time", "--contenders", "nmpc", *QUICK,
                             "--out", str(tmp_path / "o")]) == 2
    assert one_line_error(capsys) == (
        "error: --boundaries sample_time: the boundaries are bisected for paper and pid-los "
        "only, and --contenders nmpc names neither: add one of them, or leave --boundaries "
        "out\n")


@pytest.mark.parametrize("text, where, says", [
    ('preset = "fast"\n[mission.pattern]\ntype = "lawnmower"\nspacing = 0.0\n', "scenario",
     "{f}: [mission] pattern lawnmower: spacing must be a positive number of metres: got 0.0"),
    ('[pattern]\ntype = "circle"\npoints = 3.5\n', "mission",
     "{f} pattern circle: points must be a whole number >= 3: got 3.5")])
def test_a_pattern_value_names_the_file(text, where, says, capsys, tmp_path):
    """'pattern lawnmower: spacing must be ...' named neither the file nor [mission.pattern],
    where an unknown pattern key and a leg named the file."""
    f = tmp_path / "p.toml"
    f.write_text(text)
    assert sim_cmd.main([f"--{where}", str(f), "--no-plot", "--out", str(tmp_path / "o")]) == 2
    assert one_line_error(capsys) == f"error: {says.format(f=f)}\n"


def test_a_folder_does_not_hide_a_shipped_scenario(tmp_path, monkeypatch):
    """`odin sim --scenario survey --out survey` once, and the next `--scenario survey` in that
    folder was 'is a folder, not a scenario file': a folder is no scenario, so the bare name
    is the shipped one; a folder of another name is still refused."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "survey").mkdir()
    assert cli.scenario_path("survey") == ROOT / "scenarios" / "survey.toml"
    (tmp_path / "mine").mkdir()
    with pytest.raises(Exception, match=r"--scenario mine: is a folder, not a scenario file"):
        cli.scenario_path("mine")


def test_a_coarse_guidance_period_is_named_in_the_advice(capsys, tmp_path):
    """guidance_period = 10 s steps over the acceptance circle; the advice named the radius,
    the lookahead and the leg but not the period."""
    f = tmp_path / "gp.toml"
    f.write_text('preset = "fast"\n[mission]\nwaypoints = [[0.0, 0.0], [60.0, 0.0], '
                 '[60.0, 60.0]]\nguidance_period = 10.0\n')
    assert sim_cmd.main(["--scenario", str(f), "--no-plot", "--out", str(tmp_path / "o")]) == 2
    err = one_line_error(capsys)
    assert "the reference did not reach waypoint 1 (60, 0)" in err
    assert err.endswith("or lengthen the leg, or shorten guidance_period = 10 s: the reference "
                        "moves 40.06 m between two guidance samples)\n"), err


# --- the embedded scripts (embedded/run.py, embedded/drift.py) --------------------------------

sys.path.insert(0, str(ROOT / "embedded"))
import drift  # noqa: E402
import run as emb  # noqa: E402


@pytest.mark.parametrize("args, says", [
    (["--out", "{file}"], "embedded: --out {file}: exists and is not a folder; choose a folder"),
    (["--out", "{file}/sub"], "embedded: --out {file}/sub: {file} is a file, not a folder"),
    (["--json", "{tmp}"], "embedded: --json {tmp}: is a folder; give a file name")])
def test_embedded_run_refuses_an_output_it_cannot_write_before_building(args, says, capsys,
                                                                        tmp_path, monkeypatch):
    """A file as --out, or a folder as --json, gave a traceback (the --json one after the
    whole cross-compile and QEMU run). Refused before any tool is looked for."""
    def no_tools():
        raise AssertionError("the tools were looked for before the output was checked")
    monkeypatch.setattr(emb, "tools", no_tools)
    afile = tmp_path / "afile"
    afile.write_text("")
    fill = {"file": str(afile), "tmp": str(tmp_path)}
    assert emb.main([a.format(**fill) for a in args]) == 2
    assert capsys.readouterr().err.startswith(says.format(**fill))


@pytest.mark.parametrize("args, says", [
    (["--hours", "0.01"], "drift: --hours = 0.01 is out of range: the tracking error is "
                          "compared after the first 60 s"),
    (["--hours", "inf"], "drift: --hours = inf is out of range"),
    (["--hours", "1e9"], "drift: --hours = 1e+09 at --ts = 0.01 s is 3.6e+14 controller "
                         "periods, more than 10,000,000"),
    (["--commands", "{missing}"], "drift: --commands {missing}: cannot be read"),
    (["--commands", "{header}"], "drift: --commands {header}: every row must be four numbers "
                                 "t, tau_ud_cmd, omega_ud, tau_rd (a header line starts with #)"),
    (["--commands", "{nan}"], "drift: --commands {nan}: row 2 holds a value that is not "
                              "finite: 10, 1875, 1, nan"),
    (["--commands", "{back}"], "drift: --commands {back}: the times must start at 0 or later "
                               "and increase: got 0, 0")])
def test_drift_refuses_what_gave_a_traceback(args, says, capsys, tmp_path):
    """A run of a minute or less (an empty reduction), a missing or headed --commands file, a
    NaN in it and --hours 1e9 (2.6 PiB asked of numpy) were tracebacks."""
    files = {"missing": tmp_path / "none.csv", "header": tmp_path / "h.csv",
             "nan": tmp_path / "n.csv", "back": tmp_path / "b.csv"}
    files["header"].write_text("t,tau_ud_cmd,omega_ud,tau_rd\n0,1875,1,0\n")
    files["nan"].write_text("# t, tau_ud_cmd, omega_ud, tau_rd\n0,1875,1,0\n10,1875,1,nan\n")
    files["back"].write_text("0,1875,1,0\n0,1875,1,5\n")
    fill = {k: str(v) for k, v in files.items()}
    assert drift.main([a.format(**fill) for a in args]) == 2
    assert capsys.readouterr().err.startswith(says.format(**fill))


# --- the robustness tool, the page, lyapunov, certificate -------------------------------------

def test_robustness_replot_of_a_damaged_maps_file_is_named(capsys, tmp_path):
    """'{bad' and '{"a": 1}' as maps.json were internal errors (JSONDecodeError, KeyError)."""
    from odin.commands import robustness as rb_cmd
    for text, why in (("{bad", "JSONDecodeError"), ('{"a": 1}', "KeyError: 'maps'")):
        (tmp_path / "maps.json").write_text(text)
        assert rb_cmd.main(["--replot", "--out", str(tmp_path), "--figures",
                            str(tmp_path / "f")]) == 2
        err = one_line_error(capsys)
        assert err.startswith(f"error: --replot: {tmp_path / 'maps.json'} is not a maps.json "
                              f"of this tool ({why}") and err.endswith("run the maps again\n")


def test_robustness_replot_refuses_what_it_would_drop(capsys, tmp_path):
    """--replot --cost --quick redrew the figures and dropped --cost and --quick unsaid."""
    from odin.commands import robustness as rb_cmd
    assert rb_cmd.main(["--replot", "--cost", "--quick", "--out", str(tmp_path)]) == 2
    assert one_line_error(capsys) == (
        "error: --replot with --quick and --cost: --replot only redraws the figures of --out's "
        "maps.json and runs nothing; leave --quick and --cost out\n")


def test_robustness_interrupt_keeps_the_finished_rows(capsys, tmp_path, monkeypatch):
    """Ctrl-C said 'the samples before are kept in this error's result' (a library message
    about one run) and wrote nothing; the grid rows finished are kept now."""
    import json

    from odin import robustness
    from odin.commands import robustness as rb_cmd
    calls = []

    def median(make, seeds):
        calls.append(1)
        if len(calls) > 3:
            raise KeyboardInterrupt
        return 0.5 * len(calls), 0.01, False, {}
    monkeypatch.setattr(robustness, "_median_over_seeds", median)
    assert rb_cmd.main(["--quick", "--out", str(tmp_path / "o"), "--figures",
                        str(tmp_path / "f")]) == 130
    kept = tmp_path / "o" / "maps.incomplete.json"
    assert capsys.readouterr().err.endswith(
        f"interrupted: the 3 grid rows finished are in {kept}; the maps, their boundaries and "
        "the figures need the whole grid: run again\n")
    js = json.loads(kept.read_text())
    assert js["complete"] is False
    (name, per), = js["maps"].items()
    (base, rows), = per.items()
    assert [r[1] for r in rows] == [0.5, 1.0, 1.5]          # the three rows, in order
    assert not (tmp_path / "o" / "maps.json").exists()


def test_an_export_name_of_64_characters_is_taken():
    """The field takes 64 characters and the message said at most 64, but the check counted
    '.toml' too: 60 to 64 were refused."""
    import tempfile

    from odin import app
    with tempfile.TemporaryDirectory() as d:
        assert app.inside(d, "a" * 64 + ".toml").name == "a" * 64 + ".toml"
        for bad in ("a" * 65 + ".toml", "x.txt", "x", "../x.toml"):
            with pytest.raises(app.AppError, match="a name of letters, digits and _ . - "
                               r"\(at most 64\) and .toml or .png"):
                app.inside(d, bad)


def test_condition_47_is_not_judged_on_a_refused_gain():
    """k21 = 1e20 showed the magnitude refusal and a (47) line whose verdict fell out of its
    box; NaN gave 'FAILS by nan N'."""
    from odin import app, params
    for bad in (1e20, float("nan")):
        c = app.gain_conditions(params.fast().replace(gains={"k21": bad}))
        assert not c["k21"][0][0]
        assert c["k21"][1] == c["k22"][1] == (False, "(47): not evaluated while k21 is refused")


@pytest.mark.parametrize("args, says", [
    (["-n", "0"], "-n must be >= 1 (points per segment and case): got 0"),
    (["--radius", "0"], "--radius must be > 0 and finite: got 0"),
    (["--scales", "1,0,0.1"], "--scales must be > 0 and finite: got 0 in 1,0,0.1"),
    (["--scales", "1,1"], "--scales 1,1: 1 is given 2 times; give each scale once (a scale "
                          "given again would only repeat its rows)")])
def test_lyapunov_names_the_one_option_that_fails(args, says, capsys, tmp_path):
    """One message named -n, --radius and --scales for any of them; a scale given twice ran
    twice."""
    from odin.commands import lyapunov as lyapunov_cmd
    assert lyapunov_cmd.main([*args, "--no-plot", "--out", str(tmp_path / "o")]) == 2
    assert one_line_error(capsys) == f"error: {says}\n"


def test_certificate_phases_with_the_line_alone_is_refused(capsys, tmp_path):
    """--segment line --phases 5 ran (and --phases 3 was refused) though the line has no
    phases."""
    from odin.commands import certificate as certificate_cmd
    assert certificate_cmd.main(["--segment", "line", "--phases", "5", "--out",
                                 str(tmp_path / "o")]) == 2
    assert one_line_error(capsys) == (
        "error: --phases 5 sets the phases sampled on the circle, and --segment line has none: "
        "leave --phases out, or give --segment circle or both\n")


def test_certificate_says_it_does_not_certify_a_mission(capsys, tmp_path):
    """--scenario survey certified the line and circle with the survey's [mission] applied to
    the reference, without a word."""
    pytest.importorskip("cvxpy")
    from odin.commands import certificate as certificate_cmd
    certificate_cmd.main(["--scenario", "survey", "--segment", "line", "--out",
                          str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert "survey.toml: its [mission] is not certified: odin certificate takes the steady " \
           "states of the scenario's [reference] (the line and the circle)" in err, err
    assert "Traceback" not in err
