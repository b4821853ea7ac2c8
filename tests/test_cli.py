"""The `odin` command line: one vocabulary of options, one-line errors with exit 2, --help that
explains every option, metadata.json beside the outputs of every command; the figures and the
animation it writes."""
import argparse
import hashlib
import json
import pathlib
import tomllib

import numpy as np
import pytest
from conftest import one_line_error

from odin import animate, cli, core, errors, gains, loader, params, plots

ROOT = pathlib.Path(__file__).resolve().parent.parent


def _parsers(p=None, path=("odin",)):
    """Every (command path, parser) under the odin parser, nested subcommands included."""
    p = p or cli.build_parser()
    out = []
    for act in p._actions:
        if isinstance(act, argparse._SubParsersAction):
            for name, sp in act.choices.items():
                out.append((path + (name,), sp))
                out += _parsers(sp, path + (name,))
    return out


def _leaf_parsers():
    """The parsers that run something (not `odin gains`, which only dispatches)."""
    ps = _parsers()
    return [(c, p) for c, p in ps
            if not any(isinstance(a, argparse._SubParsersAction) for a in p._actions)]


def test_console_script_is_declared():
    """`odin` is odin.console:main, which hands every command to odin.cli.main."""
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert meta["project"]["scripts"]["odin"] == "odin.console:main"
    from odin import console
    assert console.main(["--version"]) == 0


def test_every_command_is_there():
    names = {c for c, _ in _parsers()}
    for want in [("odin", "sim"), ("odin", "gains"), ("odin", "gains", "check"),
                 ("odin", "gains", "tune"), ("odin", "gains", "table"),
                 ("odin", "montecarlo"), ("odin", "lyapunov")]:
        assert want in names


@pytest.mark.parametrize("argv", [["sim", "--help"], ["gains", "--help"],
                                  ["gains", "check", "--help"], ["gains", "tune", "--help"],
                                  ["gains", "table", "--help"], ["montecarlo", "--help"],
                                  ["lyapunov", "--help"]])
def test_help_of_each_command(argv, capsys):
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: odin " + " ".join(argv[:-1]))


def test_certificate_is_a_command_like_the_others(capsys):
    """odin certificate parses with the shared vocabulary (it once had a parser of its own)."""
    assert cli.main(["certificate", "--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: odin certificate") and "--scenario FILE" in out
    assert cli.main(["certificate", "--no-such-option"]) == 2
    assert "--no-such-option" in capsys.readouterr().err


def test_every_option_is_explained_and_lists_its_choices():
    for cmd, p in _parsers():
        text = p.format_help()
        for act in p._actions:
            if isinstance(act, argparse._SubParsersAction) or act.help == argparse.SUPPRESS:
                continue
            assert act.help, f"{' '.join(cmd)}: {act.option_strings or act.dest} has no help"
            for choice in act.choices or ():
                assert f"'{choice}'" in act.help or choice in text, (cmd, act.dest, choice)
    # the shared option that used to hide its choices
    sim = dict(_parsers())[("odin", "sim")]
    (sigma,) = [a for a in sim._actions if a.dest == "saturation"]
    assert set(sigma.choices) == set(loader.manifest()["saturations"])
    for name in sigma.choices:
        assert name in sigma.help


OWN_DEFAULTS = ("t_final", "sample_time", "substeps", "rtol", "atol", "feedback")


def test_shared_options_have_one_definition():
    """Wherever a shared option appears it has the same flags, default, type and choices as
    cli.SHARED says, and the same help (only --preset's base may be annotated)."""
    seen = {}
    for cmd, p in _leaf_parsers():
        for act in p._actions:
            if act.dest not in cli.SHARED:
                continue
            if act.help == argparse.SUPPRESS:    # --horizon, the deprecated spelling
                continue
            flags, kw = cli.SHARED[act.dest]
            assert tuple(act.option_strings) == flags, (cmd, act.dest)
            if act.dest == "seed" and act.help == cli.SEED_DEPARTURES:
                # a single run's seeds: the scenario's unless given (tests/test_conventions.py)
                assert act.default is None, cmd
                kw = dict(kw, default=None, help=act.help)
            assert act.default == kw.get("default"), (cmd, act.dest)
            assert act.type == kw.get("type"), (cmd, act.dest)
            assert tuple(act.choices or ()) == tuple(kw.get("choices") or ()), (cmd, act.dest)
            seen.setdefault(act.dest, set()).add(cmd)
            if act.dest not in ("preset", "out"):
                if cmd[-1] == "compare" and act.dest in OWN_DEFAULTS:
                    # its own base's defaults (tests/test_compare_checks.py): the same text
                    # before them
                    assert act.help.split("; default:")[0] == kw["help"].split("; default:")[0]
                else:
                    assert act.help == kw["help"], (cmd, act.dest)
    # the vocabulary the issue asks for is really shared
    for name, n in (("scenario", 5), ("preset", 5), ("t_final", 3), ("dt", 3), ("rtol", 3),
                    ("atol", 3), ("seed", 2), ("out", 6), ("feedback", 3), ("saturation", 4),
                    ("no_plot", 2), ("backend", 4), ("plant", 2)):
        assert len(seen[name]) >= n, (name, seen[name])


def test_numeric_defaults_are_the_scenarios():
    """--t-final, --dt, --rtol, --atol default to the scenario's values everywhere, so a
    command without them runs exactly the preset: the same numbers as params.Solver."""
    s = params.Solver()
    assert (s.t_final, s.dt, s.rtol, s.atol) == (60.0, 0.05, 1e-10, 1e-10)
    for dest, v in (("t_final", "60"), ("dt", "0.05"), ("rtol", "1e-10"), ("atol", "1e-10")):
        assert f"({v})" in cli.SHARED[dest][1]["help"]
    for cmd, p in _leaf_parsers():
        args = p.parse_args([] if cmd[-1] != "table" else ["paper"])
        if hasattr(args, "t_final") and cmd[-1] != "table":
            sc = cli.scenario(args)
            assert sc.solver == params.PRESETS[args._base]().solver, cmd


def test_base_presets():
    """The paper's preset everywhere, except where --help says why not."""
    bases = {}
    for cmd, p in _leaf_parsers():
        if "_base" in vars(p.parse_args([] if cmd[-1] != "table" else ["paper"])):
            bases[cmd] = p.get_default("_base")
    assert bases[("odin", "sim")] == bases[("odin", "lyapunov")] == \
        bases[("odin", "gains", "check")] == "paper"
    for cmd in (("odin", "montecarlo"), ("odin", "gains", "tune")):
        assert bases[cmd] == "fast"
        p = dict(_parsers())[cmd]
        (preset,) = [a for a in p._actions if a.dest == "preset"]
        assert "default fast (" in preset.help and "paper" in preset.help


def test_feedback_words():
    """output and state; the old aliases of and sf are refused, naming the new word."""
    p = dict(_parsers())[("odin", "sim")]
    for word in ("output", "state"):
        assert cli.scenario(p.parse_args(["--feedback", word])).solver.feedback == word
    for old, new in (("of", "output"), ("sf", "state")):
        with pytest.raises(errors.InputError, match=f"'{old}' is no longer accepted: write "
                                                    f"--feedback {new}"):
            p.parse_args(["--feedback", old])


def test_version(capsys):
    assert cli.main(["--version"]) == 0
    import odin
    assert capsys.readouterr().out.startswith(f"odin {odin.__version__} (CasADi ")


def test_alone_prints_help(capsys):
    assert cli.main([]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: odin")
    for name in cli.COMMANDS:
        assert name in out


@pytest.mark.parametrize("argv,names", [
    (["simulate"], ["'simulate'", "choose from"]),
    (["sim", "--preset", "fast", "--scenario", "fast"], ["--scenario", "--preset"]),
    (["lyapunov", "--feedback", "state"], ["--feedback does not apply to odin lyapunov"]),
    (["gains", "table", "fast", "--no-plot"], ["--no-plot does not apply to odin gains table"]),
    (["gains", "check", "--seed", "3"], ["--seed does not apply to odin gains check"]),
    (["sim", "--feedback", "sf"], ["--feedback", "'sf' is no longer accepted", "state"]),
    (["sim", "--frobnicate"], ["unrecognized argument '--frobnicate'"]),
    (["sim", "--saturation", "relu"], ["--saturation", "'relu'", "algebraic", "tanh"]),
    (["sim", "--sigma", "tanh"], ["--sigma is now --saturation", "standard deviations"]),
    (["montecarlo", "--sigma=algebraic"], ["--sigma is now --saturation"]),
    (["sim", "--t-final", "soon"], ["--t-final", "'soon'"]),
    (["sim", "--scenario", "no-such-scenario"], ["no-such-scenario", "fast", "tuned"]),
    (["gains"], ["choose a subcommand"]),
])
def test_bad_input_is_one_line_and_exit_2(argv, names, capsys, tmp_path):
    assert cli.main(argv + (["--out", str(tmp_path)] if argv[0] == "sim" else [])) == 2
    err = one_line_error(capsys)
    for n in names:
        assert n in err, err


def _signature(parser):
    return sorted((a.dest, tuple(a.option_strings), repr(a.default), tuple(a.choices or ()),
                   a.help) for a in parser._actions if a.dest not in ("help", "version"))


def test_module_entry_points_share_the_parser(capsys):
    """`python -m odin.commands.X` (and `python -m odin.sim`) takes exactly the options of
    `odin X`, with the same defaults."""
    from odin.commands import gains, lyapunov, montecarlo, sim
    for mod, name in ((sim, "sim"), (montecarlo, "montecarlo"), (lyapunov, "lyapunov"),
                      (gains, "gains")):
        prog = "python -m odin.sim" if name == "sim" else f"python -m odin.commands.{name}"
        assert mod.main(["--help"]) == 0
        assert capsys.readouterr().out.startswith(f"usage: {prog}")
        alone = cli.command_parser(prog, name, "")
        mod.configure(alone)
        assert _signature(alone) == _signature(dict(_parsers())[("odin", name)])


def _generated_sha256():
    """SHA-256 over generated/, written from the README's description, not loader's code."""
    root = loader.generated_dir()
    h = hashlib.sha256()
    for f in sorted(root.rglob("*")):
        if f.is_file():
            h.update(f.relative_to(root).as_posix().encode() + f.read_bytes())
    return h.hexdigest()


@pytest.mark.slow
def test_every_command_writes_metadata(tmp_path, capsys):
    runs = {
        "sim": ["sim", "--preset", "fast", "--t-final", "2", "--no-plot"],
        "check": ["gains", "check", "--preset", "fast"],
        "montecarlo": ["montecarlo", "-n", "3", "--t-final", "2", "--no-plot",
                       "--no-progress"],
        "lyapunov": ["lyapunov", "-n", "5", "--scales", "1", "--t-final", "2"],
        "table": ["gains", "table", "fast"],
    }
    sha = _generated_sha256()
    for key, argv in runs.items():
        out = tmp_path / key
        assert cli.main(argv + ["--out", str(out)]) == 0, capsys.readouterr().err
        meta = json.loads((out / "metadata.json").read_text())
        assert meta["command"] == "odin " + " ".join(argv + ["--out", str(out)])
        assert meta["generated_sha256"] == sha
        assert meta["odin"] and meta["casadi"] and meta["numpy"] and meta["python"]
        assert meta["options"]["out"] == str(out)
        if "t_final" in meta["options"]:
            assert meta["options"]["t_final"] == 2.0
            assert meta["scenario"]["solver"]["t_final"] == 2.0
    capsys.readouterr()


def test_tune_refuses_a_worse_result(tmp_path, capsys, lib):
    """One IPOPT iteration from the fast preset moves to a worse point (the first trial step of
    limited-memory BFGS): the command exits 1, prints both objective values and writes no
    scenario. The start value is checked against a plain simulation (another method)."""
    out = tmp_path / "tune"
    rc = cli.main(["gains", "tune", "--max-iter", "1", "--t-final", "20", "--out", str(out)])
    stdout, err = capsys.readouterr()
    assert rc == 1, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert "did not improve" in err and "nothing written" in err
    start = gains.objective_value(lib, params.fast(t_final=20.0))
    j0 = float(err.split(": ")[2].split(" at the start")[0])
    j1 = float(err.split("at the start, ")[1].split(" at the result")[0])
    assert j0 == pytest.approx(start, rel=1e-3)
    assert j1 > j0
    assert "iteration   0 of at most 1: objective" in stdout and \
        "iteration   1 of at most 1: objective" in stdout
    assert "Ipopt" not in stdout + err and "******" not in stdout   # no banner
    assert not (out / "tuned.toml").exists()
    assert (ROOT / "scenarios" / "tuned.toml").read_text().startswith("# Gains tuned by")


def test_tune_never_writes_over_a_file_it_was_not_given():
    """Its output is a folder under out/ by default; the tracked scenario only with --save."""
    tune = dict(_parsers())[("odin", "gains", "tune")]
    args = tune.parse_args([])
    assert cli.outdir(args) == pathlib.Path("out/gains-tune")
    assert args.save is None


# ------------------------------------------------------------------- figures and animation

@pytest.fixture(scope="module")
def short_run():
    return core.simulate(params.fast(t_final=8.0, dt=0.1))


def test_fig2_controls_on_their_own_axes_and_readable_W(short_run):
    fig = plots.fig2(short_run, plots.title(short_run.scenario, "preset fast"))
    labels = {a.get_ylabel(): a for a in fig.axes}
    tu, tr = labels["τᵤ* (N)"], labels["τᵣ* (N m)"]
    assert tu is not tr
    np.testing.assert_array_equal(tu.lines[0].get_ydata(), short_run.series("tau", "tau_u"))
    np.testing.assert_array_equal(tr.lines[0].get_ydata(), short_run.series("tau", "tau_r"))
    W = short_run.series("cost", "W")
    iw, ii = labels["|W| (log)"], labels["∫₀ᵗ W dt"]
    assert iw.get_yscale() == "log"
    neg = [ln for ln in iw.lines if "W < 0" in ln.get_label()]
    assert W.min() < 0 and len(neg) == 1     # W < 0 early in this run (README), and marked
    np.testing.assert_allclose(np.nan_to_num(neg[0].get_ydata()), np.where(W < 0, -W, 0))
    # the integral by the trapezoid rule equals 2 beta (V_Sigma(0) - V_Sigma(t)) (docs/cost.md)
    V = short_run.series("cost", "V_Sigma")
    beta = short_run.scenario.gains.beta_u1
    np.testing.assert_allclose(ii.lines[0].get_ydata(), 2 * beta * (V[0] - V),
                               atol=1e-2 * np.abs(V[0]) * beta)
    title = fig._suptitle.get_text()
    for word in ("preset fast", "output feedback", "reduced plant", "σ = tanh", "600"):
        assert word in title
    assert all(a.xaxis._major_tick_kw.get("gridOn") for a in fig.axes)


def test_north_east_swaps_the_path_axes(short_run):
    fig = plots.fig2(short_run, north_east=True)
    a = fig.axes[0]
    np.testing.assert_array_equal(a.lines[0].get_xdata(), short_run.state("y"))
    np.testing.assert_array_equal(a.lines[0].get_ydata(), short_run.state("x"))
    assert "north" in a.get_ylabel() and "east" in a.get_xlabel()


def test_hull_points_along_the_heading():
    for psi, nose in ((0.0, (0.6, 0.0)), (np.pi / 2, (0.0, 0.6)), (np.pi, (-0.6, 0.0))):
        hx, hy = animate.hull(10.0, -5.0, psi, 1.0)
        np.testing.assert_allclose((hx[0] - 10.0, hy[0] + 5.0), nose, atol=1e-12)


def test_animation_gif(short_run, tmp_path):
    from PIL import Image
    path = animate.save(short_run, tmp_path / "path", fmt="gif")
    assert path.endswith(".gif")
    im = Image.open(path)
    assert im.n_frames == min(animate.MAX_FRAMES, len(short_run.t))
    im.seek(0)
    first = np.asarray(im.convert("RGB"))
    im.seek(im.n_frames - 1)
    last = np.asarray(im.convert("RGB"))
    assert (first != last).any()     # the vehicle and the stamp moved
    assert animate.writer_for("mp4")[0] == "mp4"
    with pytest.raises(ValueError, match="'gif' or 'mp4'"):
        animate.writer_for("avi")


def test_gains_table_names_an_empty_item_as_its_own_argument(capsys):
    """`odin gains table ''` said 'as a file: --scenario: an empty name', naming an option
    that was not given."""
    from odin.commands import gains as gains_cmd
    assert gains_cmd.main(["table", ""]) == 2
    assert capsys.readouterr().err.startswith(
        "error: PRESET_OR_FILE '': not a preset (fast, paper), and as a file: an empty name: "
        "give a .toml file or a shipped scenario (")
