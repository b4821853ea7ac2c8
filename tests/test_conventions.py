"""One convention for every command, checked by walking every subcommand's parser
(odin.cli.leaf_parsers): the shared options wherever they apply (or a stated reason why not),
--out and metadata.json for every command that computes, one-line errors, --gain NAME=VALUE
and --seed wherever gains or random draws exist, --feedback output|state (the old words
refused naming the new one), the same defaults for the same quantity across the CLI, the API
and the FMUs, and docs/commands.md generated from the parsers.

A command added later is held to the same rules: the rules are on the parsers, the table
below only states the exceptions and why."""
import argparse
import json
import pathlib
import subprocess
import sys

import pytest

from odin import cli, params
from odin.commands import sim as sim_cmd

ROOT = pathlib.Path(__file__).resolve().parent.parent
COMMANDS = {" ".join(w): p for w, p in cli.leaf_parsers()}

# Where a shared option does not apply, and why (checked: the option really is absent, and
# giving it is refused by name).
NOT_APPLICABLE = {
    ("odin lyapunov", "feedback"): "state feedback only: V4 is the Lyapunov function of (61)",
    ("odin certificate", "backend"): "the Hessian is CasADi's AD through the serialized "
                                     "functions, whatever the backend",
    ("odin gains tune", "backend"): "IPOPT's exact sensitivities are CasADi's AD through "
                                    "CVODES on the serialized functions",
    ("odin fmu", "feedback"): "the controller FMU is the output-feedback controller",
    ("odin fmu", "backend"): "the FMUs are built from the standalone C, no runtime backend",
    ("odin gains table", "gain"): "it compares presets and files given as arguments",
}
# the commands that draw random numbers (their draws must be reproducible by --seed)
RANDOM = {"odin sim": "the departures' sensor noise and sea",
          "odin montecarlo": "the initial states, loads, gains and departures of each run",
          "odin lyapunov": "the sampled error points"}


# the commands that can run longer than a few seconds, and how they show progress: a bar
# (odin.progress: tqdm on a terminal, a line per 10 % in a log; --no-progress) or lines of
# their own results as each is done
LONG = {"odin montecarlo": "bar", "odin lyapunov": "bar",
        "odin gains tune": "a line per IPOPT iteration",
        "odin gains table": "a table row per preset or file",
        "odin certificate": "a table row per segment as it is solved"}


def _dests(p):
    return {a.dest for a in p._actions}


def test_the_commands_walked():
    """The walk sees every command of odin --help (a nested group only through its leaves)."""
    assert {"odin sim", "odin gains check", "odin gains tune", "odin gains table",
            "odin montecarlo", "odin lyapunov", "odin certificate", "odin fmu"} <= set(COMMANDS)
    for name in cli.COMMANDS:
        assert any(c.split()[1] == name for c in COMMANDS), name


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_out_and_usage(command):
    """Every command computes something and writes it: it takes --out (default out/<name>),
    and its usage line is the one the user typed."""
    p = COMMANDS[command]
    assert "out" in _dests(p), command
    (out,) = [a for a in p._actions if a.dest == "out"]
    assert out.option_strings == ["--out"] and out.default is None
    assert p.prog == command


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_shared_options_where_they_apply(command):
    """A command that builds a scenario (--preset) takes --scenario, --saturation and --gain, and
    --feedback and --backend unless NOT_APPLICABLE says why; a command that draws random
    numbers takes --seed; one with --departure or --draw takes --seed too."""
    d = _dests(COMMANDS[command])
    if "preset" in d:
        need = {"scenario", "saturation", "gain", "feedback", "backend"}
        for name in sorted(need):
            if (command, name) in NOT_APPLICABLE:
                assert name not in d, f"{command} takes --{name}: drop the stated exception"
                continue
            assert name in d, f"{command} lacks --{name.replace('_', '-')}"
    if command in RANDOM or d & {"departure", "draw"}:
        assert "seed" in d, command
    for (cmd, name), why in NOT_APPLICABLE.items():
        assert why and cmd in COMMANDS, cmd


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_inapplicable_options_refused_by_name(command, capsys):
    for (cmd, name), _ in NOT_APPLICABLE.items():
        if cmd != command:
            continue
        flag = cli.SHARED[name][0][0]
        value = cli.SHARED[name][1].get("choices", ["1"])[0]
        rc = cli.main([*command.split()[1:], flag, value])
        err = capsys.readouterr().err
        assert rc == 2 and f"{flag} does not apply to {command}" in err, err


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_errors_are_one_line(command, capsys):
    """A bad option, and a bad value of a typed option, are one line on stderr and exit 2
    (no usage block, no traceback), naming the option."""
    words = command.split()[1:]
    extra = ["paper"] if command == "odin gains table" else []
    cases = [(["--no-such-option"], "--no-such-option")]
    d = _dests(COMMANDS[command])
    if "feedback" in d:
        cases += [(["--feedback", "sf"], "write --feedback state"),
                  (["--feedback", "of"], "write --feedback output")]
    if "gain" in d:
        cases += [(["--gain", "k99=1"], "--gain takes NAME=VALUE"),
                  (["--gain", "k4=fast"], "--gain k4: 'fast' is not a number")]
    if "seed" in d:
        cases.append((["--seed", "-1"], "must be >= 0"))
    for argv, says in cases:
        assert cli.main(words + extra + argv) == 2, (command, argv)
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("error: "), (command, argv, err)
        assert says in err and "usage:" not in err and "Traceback" not in err, (argv, err)


def test_long_commands_show_progress():
    for command, how in LONG.items():
        assert ("no_progress" in _dests(COMMANDS[command])) == (how == "bar"), command
    for command, p in COMMANDS.items():   # --no-progress only where there is a bar
        if "no_progress" in _dests(p):
            assert LONG.get(command) == "bar", command


def test_feedback_words_everywhere():
    for command, p in COMMANDS.items():
        for a in p._actions:
            if a.dest == "feedback":
                assert tuple(a.choices) == ("output", "state"), command
                assert a.default is None   # the scenario's


def test_gain_changes_the_scenario_everywhere():
    """--gain reaches the scenario of every command that takes it, by the one cli.scenario."""
    for command, p in COMMANDS.items():
        if "gain" not in _dests(p):
            continue
        args = p.parse_args(["--gain", "k4=17", "--gain", "k21=333"])
        s = cli.scenario(args)
        assert (s.gains.k4, s.gains.k21) == (17.0, 333.0), command
        base = params.PRESETS[args._base]().gains
        assert s.gains.k3 == base.k3, command          # the others are the preset's


def test_sim_seed_seeds_the_departures(tmp_path, capsys):
    """odin sim --seed S draws the same noise as --departure sensors.seed=S, another S other
    noise, and a --departure seed wins over --seed."""
    import numpy as np
    from odin import sim
    base = ["--preset", "fast", "--t-final", "2", "--sample-time", "0.05", "--no-plot",
            "--departure", "sensors.sigma_x=0.5"]

    def x(name, *more):
        assert sim_cmd.main(base + list(more) + ["--out", str(tmp_path / name)]) == 0
        return np.load(tmp_path / name / "timeseries.npz")["x"]

    a, b = x("a", "--seed", "3"), x("b", "--departure", "sensors.seed=3")
    c, d = x("c", "--seed", "4"), x("d", "--seed", "4", "--departure", "sensors.seed=3")
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(b, d)
    assert np.abs(a - c).max() > 1e-3
    meta = json.loads((tmp_path / "c" / "metadata.json").read_text())
    assert meta["scenario"]["sensors"]["seed"] == meta["scenario"]["sea"]["seed"] == 4


def test_same_defaults_for_the_same_quantity():
    """substeps: odin sim without --substeps, odin.params and the controller FMU's start value
    are one number; the seeds: 0 for the draws of every command and for a scenario's sensors
    and sea; Ts: the FMU's start value is the scenario's sample_time, and only where the
    scenario is continuous (the CLI's and the API's default, which an FMU cannot be) the
    stated TS_START."""
    from odin import fmu
    api = params.Controller().substeps
    sim_args = COMMANDS["odin sim"].parse_args([])
    assert cli.scenario(sim_args).controller.substeps == api
    assert fmu.SUBSTEPS == api
    var = {v["name"]: v for v in fmu.controller_variables()[0]}
    assert var["substeps"]["start"] == api
    assert params.Controller().sample_time is None and var["Ts"]["start"] == fmu.TS_START
    s = params.paper().replace(controller={"sample_time": 0.1, "substeps": 3})
    var = {v["name"]: v for v in fmu.controller_variables(scenario=s)[0]}
    assert (var["Ts"]["start"], var["substeps"]["start"]) == (0.1, 3)
    import inspect
    for f in (fmu.run_fmpy, fmu.run_osp, fmu.osp_system_structure):
        assert inspect.signature(f).parameters["substeps"].default == api, f.__name__
    # the seeds
    assert cli.SHARED["seed"][1]["default"] == 0 == params.Sensors().seed == params.Sea().seed
    for command, p in COMMANDS.items():
        for a in p._actions:
            if a.dest == "seed":
                assert a.default == 0 or (a.default is None and a.help == cli.SEED_DEPARTURES)


def test_shared_defaults_in_the_help_are_the_apis():
    """Each shared option whose default is the scenario's names the API's value in its help."""
    so = params.Solver()
    for dest in ("t_final", "dt", "rtol", "atol", "saturation", "integrator", "plant"):
        v = getattr(so, dest)
        text = f"({v:g})" if isinstance(v, float) else f"({v})"
        assert text in cli.SHARED[dest][1]["help"], dest
    assert f"({params.Controller().substeps})" in cli.SHARED["substeps"][1]["help"]


def test_command_reference_is_generated_from_the_parsers():
    text = (ROOT / cli.REFERENCE).read_text()
    want = cli.reference() + "\n"
    assert text == want, (f"{cli.REFERENCE} differs from the parsers: regenerate it with "
                          f"`{cli.REGENERATE}`")
    for command in COMMANDS:
        assert f"\n## {command}\n" in text


def test_reference_regenerates_from_the_command_line():
    out = subprocess.run([sys.executable, "-m", "odin.cli", "--reference"], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout
    assert out == cli.reference() + "\n"


@pytest.mark.slow
@pytest.mark.parametrize("command,argv,files", [
    ("sim", ["--t-final", "1"], ["timeseries.csv"]),
    ("gains check", ["--preset", "fast"], []),
    ("gains table", ["fast"], []),
    ("montecarlo", ["-n", "2", "--t-final", "1", "--no-progress"], ["summary.csv"]),
    ("lyapunov", ["-n", "20", "--scales", "1"], ["lyapunov.csv"]),
])
def test_every_command_writes_metadata(tmp_path, capsys, command, argv, files):
    """metadata.json beside every command's files (certificate and fmu: their own tests, as
    they need the sdp and fmi extras), with the command line that made them."""
    out = tmp_path / "o"
    quiet = ["--no-plot"] if "no_plot" in _dests(COMMANDS["odin " + command]) else []
    rc = cli.main(command.split() + argv + quiet + ["--out", str(out)])
    assert rc in (0, 1), capsys.readouterr().err     # gains check exits 1 for the paper's K2
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["command"].startswith("odin " + command)
    for f in files:
        assert f in meta["files"]


def test_parsers_have_no_duplicate_options():
    for command, p in COMMANDS.items():
        seen = {}
        for a in p._actions:
            if a.help == argparse.SUPPRESS:
                continue
            for f in a.option_strings:
                assert f not in seen, (command, f)
                seen[f] = a.dest



def test_one_name_for_each_preset_in_the_cli_and_the_api():
    """--preset NAME is odin.params.NAME(); the old API name is refused naming the new one."""
    from odin import params
    (preset,) = [a for a in COMMANDS["odin sim"]._actions if a.dest == "preset"]
    assert set(preset.choices) == set(params.PRESETS)
    for name, fn in params.PRESETS.items():
        assert getattr(params, name) is fn
    with pytest.raises(AttributeError, match=r"odin\.params\.section6 is now odin\.params\.paper"):
        params.section6


@pytest.mark.parametrize("argv, says", [
    (["sim", "--preset", "fast", "--preset", "paper"],
     "error: odin sim: --preset is given twice (--preset fast, --preset paper); give it once"),
    (["sim", "--t-final", "0.5", "--t-final", "1"],
     "error: odin sim: --t-final is given twice (--t-final 0.5, --t-final 1.0); give it once"),
    (["montecarlo", "-n", "5", "-n", "6"],
     "error: odin montecarlo: -n is given twice (-n 5, -n 6); give it once"),
    (["gains", "check", "--out", "a", "--out", "b"],
     "error: odin gains check: --out is given twice (--out a, --out b); give it once"),
    # a prefix of an option is not the option: it would change meaning when one is added
    (["sim", "--t-fin", "1"], "error: odin sim: unrecognized argument '--t-fin' (see odin sim "
                              "--help)"),
    (["montecarlo", "--rad", "5"], "error: odin montecarlo: unrecognized argument '--rad' (see "
                                   "odin montecarlo --help)"),
])
def test_an_option_given_twice_or_shortened_is_refused(argv, says, tmp_path, capsys):
    """argparse kept the last of two values (--preset fast --preset paper ran the paper's) and
    took any unambiguous prefix (--t-fin for --t-final)."""
    assert cli.main(argv) == 2
    assert capsys.readouterr().err == says + "\n"


def test_a_standalone_module_refuses_an_option_given_twice(capsys):
    from odin.commands import robustness
    assert robustness.main(["--out", "a", "--out", "b"]) == 2
    assert "--out is given twice (--out a, --out b); give it once" in capsys.readouterr().err
