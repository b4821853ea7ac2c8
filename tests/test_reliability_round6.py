"""Hostile input, sixth round: errors that named the wrong thing. Each test gives the input
as a user would and checks the exit code and the one-line message (docs/reliability.md)."""
import pytest
from conftest import one_line_error

from odin.commands import montecarlo as montecarlo_cmd
from odin.commands import sim as sim_cmd


@pytest.mark.parametrize("main, name", [(sim_cmd.main, "sim"),
                                        (montecarlo_cmd.main, "montecarlo")])
def test_a_seed_too_large_names_the_option(main, name, capsys, tmp_path):
    """It was 'sensors.seed must be ...' (odin sim) and 'montecarlo.sweep: seed must be ...',
    after the command had started, for an option the user gave as --seed."""
    assert main(["--seed", "99999999999999999999999", "--no-plot",
                 "--out", str(tmp_path / "o")]) == 2
    err = one_line_error(capsys)
    assert err.startswith("error: ") and (
        f"{name}: argument --seed: must be at most 2^63 - 1: got 99999999999999999999999 "
        "(see ") in err, err


@pytest.mark.parametrize("content, says", [
    ("[reference]\ntau_ud_steps = [[0.0, 1875.0], [10.0, 100.0]]\n",
     "condition (10) fails: |tau_ud| = 100 N (the smallest of reference.tau_ud0 and "
     "reference.tau_ud_steps) is not > ||tau_El^max|| = 318.75 N of the bounds (8) (varpi0 "
     "must be > 0); set by [reference] tau_ud_steps in {f}"),
    ('[solver]\nsaturation = "sigmoid"\n',
     "solver.saturation 'sigmoid' is not generated; choose one of ['algebraic', 'tanh']; set "
     "by [solver] saturation in {f}"),
])
def test_a_value_the_file_set_names_the_file(content, says, capsys, tmp_path):
    """Condition (10) named neither the schedule nor the file; a saturation the file named
    was refused without the file."""
    f = tmp_path / "s.toml"
    f.write_text(content)
    assert sim_cmd.main(["--scenario", str(f), "--no-plot", "--out", str(tmp_path / "o")]) == 2
    assert one_line_error(capsys) == f"error: {says.format(f=f)}\n"
