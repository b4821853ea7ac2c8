"""odin.summary: the line of the slowest closed-loop time constant says why it is missing when
a true load lies on or beyond its bounds (8), and no NumPy warning leaks."""
import numpy as np
import pytest

from odin import core, lyapunov, params, summary
from odin.commands import sim as sim_cmd

PAPER_EU = "[93.75, 281.25]"   # bounds.tau_Eu_min, tau_Eu_max of Section 6


@pytest.mark.filterwarnings("default::odin.params.LoadOutsideBoundsWarning")
def test_sim_says_why_there_is_no_time_constant(tmp_path, capsys):
    f = tmp_path / "o8b.toml"
    f.write_text("[loads]\ntau_Eu=400\n")
    assert sim_cmd.main(["--scenario", str(f), "--no-plot", "--out", str(tmp_path / "s")]) == 0
    cap = capsys.readouterr()
    assert "arctanh" not in cap.err and "invalid value" not in cap.err
    assert cap.err.strip() == ("warning: true load tau_Eu = 400 lies outside the bounds (8) "
                               "(93.75, 281.25): the observers' guarantees do not apply")
    (line,) = [ln for ln in cap.out.splitlines() if ln.startswith("slowest closed-loop")]
    assert line.startswith("slowest closed-loop time constant on the line (odin gains check): "
                           f"not defined: loads.tau_Eu = 400 lies outside its bounds {PAPER_EU}")
    assert "no equilibrium" in line


def test_the_reason_holds_in_simulation():
    """The reason, checked on the run itself: with state feedback the argument of tau_hat_Eu's
    sigma is arg = xi + kEl1 m X2_1, so arg' = kEl1 (tau_Eu - tau_hat_Eu) (Lemma 3.1). tau_hat_Eu
    < 281.25 < 400 = tau_Eu, so arg' > kEl1 (400 - 281.25) = 5 x 118.75 = 593.75 at every state:
    no equilibrium, arg grows without end."""
    s = params.paper(feedback="state").replace(loads={"tau_Eu": 400.0})
    with pytest.warns(params.LoadOutsideBoundsWarning):
        r = core.simulate(s)
    arg = r.series("sigma_args", "arg_Eu")
    slope = np.diff(arg) / np.diff(r.t)
    assert np.all(slope > 593.75 * (1 - 1e-6))        # (a difference quotient of a sample)
    assert arg[-1] > 593.75 * 59                        # still growing at t = 60 s
    # (in floating point tanh(arg) rounds to 1 once arg > 19: tau_hat_Eu shows 281.25)
    assert np.all(r.series("tau_hat", "tau_hat_Eu") <= 281.25)
    assert summary.time_constant(None, s) is None   # and nothing computed (no library needed)


@pytest.mark.parametrize("loads, text", [
    ({"tau_Eu": 400.0}, f"loads.tau_Eu = 400 lies outside its bounds {PAPER_EU}"),
    ({"tau_Eu": 281.25}, f"loads.tau_Eu = 281.25 lies on the upper end of its bounds {PAPER_EU}"),
    ({"tau_Er": 6.0}, "loads.tau_Er = 6 lies on the lower end of its bounds [6, 18]"),
])
def test_each_load_not_strictly_inside_is_named(loads, text):
    s = params.paper().replace(loads=loads)
    (got,) = lyapunov.loads_outside_bounds(s)
    assert got.startswith(text)
    note = summary.slow_mode_note(None, 60.0, lyapunov.why_undefined(s))
    assert note == [f"slowest closed-loop time constant on the line (odin gains check): "
                    f"not defined: {lyapunov.why_undefined(s)}"]


def test_loads_inside_keep_the_time_constant():
    s = params.paper()
    assert lyapunov.loads_outside_bounds(s) == [] and lyapunov.why_undefined(s) is None
    assert summary.slow_mode_note(None, 60.0) == []     # not computed (montecarlo --rerun)


def test_the_full_plant_names_its_equivalent_load():
    """With the full model the load of (7) is D v_Ec + wind + wave: d_l v_Ecx alone is
    100 m/s x d_l, far above 281.25."""
    s = params.paper().replace(solver={"plant": "full"}, environment={"v_Ecx": 100.0})
    (got,) = lyapunov.loads_outside_bounds(s)
    assert got.startswith("tau_Eu of [environment] (the load (7) the full model amounts to) = ")
    assert f"lies outside its bounds {PAPER_EU}" in got
