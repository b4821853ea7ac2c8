"""One word for each idea: feedback is 'output' or 'state' and the saturation function of
Definition 3.1 is 'saturation' in the Python API, scenario files, output files and messages;
'sigma' (sigma_x, drift_sigma_psi, current_sigma, ...) is a standard deviation. The generated
functions keep their suffixes (ode_of, step_sf, the C symbols odin_controller_tanh_step_of):
params.SUFFIX is the one place that maps a feedback to them. Old spellings are refused with a
message naming the new one."""
import io
import json
import pathlib
import re
import tokenize

import pytest
from conftest import needs_extra

from odin import cli, params, scenario
from odin.commands import sim as sim_cmd

ROOT = pathlib.Path(__file__).resolve().parent.parent


def test_the_feedbacks_and_their_generated_suffixes():
    assert params.FEEDBACK == ("output", "state")
    assert params.SUFFIX == {"output": "of", "state": "sf"}
    assert params.Solver().feedback == "output" and params.Solver().saturation == "tanh"
    from odin import loader   # the generated library really names its functions so
    functions = loader.library(backend="serialized").entry["functions"]
    for word, suffix in params.SUFFIX.items():
        assert {f"ode_{suffix}", f"step_{suffix}", f"controller_{suffix}"} <= set(functions), word


@pytest.mark.parametrize("old, new", [("of", "output"), ("sf", "state")])
def test_old_feedback_refused_in_the_api(old, new):
    with pytest.raises(params.ParameterError,
                       match=f"solver.feedback '{old}' is the old spelling: write '{new}'"):
        params.validate(params.fast(feedback=old))


@pytest.mark.parametrize("build", [lambda: params.paper(sigma="tanh"),
                                   lambda: params.fast(sigma="algebraic"),
                                   lambda: params.paper().replace(solver={"sigma": "tanh"}),
                                   lambda: params.Solver(sigma="tanh")],
                         ids=["paper", "fast", "replace", "Solver"])
def test_old_saturation_field_refused_in_the_api(build):
    with pytest.raises(params.ParameterError, match="solver.sigma is now solver.saturation"):
        build()


@pytest.mark.parametrize("text, says", [
    ('[solver]\nfeedback = "sf"\n', "solver.feedback 'sf' is the old spelling: write 'state'"),
    ('[solver]\nfeedback = "of"\n', "solver.feedback 'of' is the old spelling: write 'output'"),
    ('[solver]\nsigma = "tanh"\n', "[solver] sigma is now saturation")])
def test_old_spellings_in_a_scenario_file_exit_2_naming_the_new_one(tmp_path, capsys, text, says):
    f = tmp_path / "old.toml"
    f.write_text(text)
    assert cli.main(["sim", "--scenario", str(f), "--no-plot", "--out",
                     str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert says in err and "Traceback" not in err, err
    assert not (tmp_path / "o").exists()


def test_the_new_words_in_a_scenario_file(tmp_path):
    f = tmp_path / "new.toml"
    f.write_text('preset = "fast"\n[solver]\nfeedback = "state"\nsaturation = "algebraic"\n')
    s = scenario.load(f)
    assert (s.solver.feedback, s.solver.saturation) == ("state", "algebraic")
    params.validate(s)
    text = scenario.to_toml(s, "fast")   # the export writes the words it reads
    assert 'feedback = "state"' in text and 'saturation = "algebraic"' in text
    assert not re.search(r"^sigma =", text, re.M)


def test_run_files_and_summary_speak_the_words(tmp_path, capsys):
    out = tmp_path / "run"
    assert sim_cmd.main(["--preset", "fast", "--feedback", "state", "--t-final", "0.5",
                         "--no-plot", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "feedback state, saturation tanh" in printed, printed
    meta = json.loads((out / "metadata.json").read_text())
    solver = meta["scenario"]["solver"]
    assert solver["feedback"] == "state" and solver["saturation"] == "tanh"
    assert "sigma" not in solver


def _string_literals(path):
    toks = tokenize.generate_tokens(io.StringIO(path.read_text()).readline)
    for t in toks:
        if t.type == tokenize.STRING and t.string.strip("\"'") in ("of", "sf"):
            yield t.start[0], t.string


# the places that may spell the generated suffixes or the old words as strings
ALLOWED = {"odin/params.py": "SUFFIX and OLD_FEEDBACK", "odin/cli.py": "--feedback's old words"}


def _suffixed_names(path):
    """String literals that spell a generated name with its suffix (step_of, cost_sf)."""
    toks = tokenize.generate_tokens(io.StringIO(path.read_text()).readline)
    for t in toks:
        one_line = not t.string.lstrip("rbfRBF").startswith(('"""', "'''"))
        if t.type == tokenize.STRING and one_line and re.search(r"[a-z]_(of|sf)\b", t.string):
            yield t.start[0], t.string


def test_no_module_speaks_of_or_sf():
    """No runtime module compares a feedback against, or passes, 'of' or 'sf', nor spells a
    generated name with its suffix: generated names are formed through params.SUFFIX."""
    found = []
    for p in sorted((ROOT / "odin").rglob("*.py")):
        rel = p.relative_to(ROOT).as_posix()
        if rel in ALLOWED:
            continue
        found += [f"{rel}:{line}: {s}" for line, s in _string_literals(p)]
        found += [f"{rel}:{line}: {s}" for line, s in _suffixed_names(p)]
    assert not found, found


@pytest.mark.parametrize("command", [["gains", "check"], ["lyapunov", "-n", "8"],
                                     pytest.param(["certificate"], marks=needs_extra(
                                         "sdp", "cvxpy", "clarabel")),
                                     ["montecarlo", "-n", "2"], ["sim"]])
@pytest.mark.parametrize("text, says", [
    ('[solver]\nfeedback = "sf"\n', "solver.feedback 'sf' is the old spelling: write 'state'"),
    ('[solver]\nfeedback = "xyz"\n', "solver.feedback must be one of ('output', 'state')"),
    ('[solver]\nsaturation = "erf"\n', "solver.saturation 'erf' is not generated")])
def test_every_command_refuses_a_bad_word_of_a_file(tmp_path, capsys, command, text, says):
    """A scenario file's feedback or saturation that is not one of the words: exit 2 with the
    message, never an internal error, whatever the command does with the scenario."""
    f = tmp_path / "bad.toml"
    f.write_text(text)
    rc = cli.main([*command, "--scenario", str(f), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and says in err and "internal error" not in err, (rc, err)


def test_shipped_scenarios_and_docs_use_the_words():
    bad = []
    texts = list((ROOT / "scenarios").glob("*.toml")) + list((ROOT / "docs").glob("*.md")) \
        + [ROOT / "README.md"] + list((ROOT / "examples").glob("*.py"))
    for p in texts:
        for n, line in enumerate(p.read_text().splitlines(), 1):
            if (re.search(r"""feedback\s*[=:]\s*["'](of|sf)["']""", line)
                    or re.search(r"\|\s*(fast|paper), (of|sf)\s*\|", line)
                    or re.search(r"\b(sf and of|of and sf)\b", line)
                    or re.match(r"\s*sigma\s*=\s*\"", line) or "solver.sigma" in line):
                bad.append(f"{p.relative_to(ROOT)}:{n}: {line.strip()}")
    assert not bad, bad
