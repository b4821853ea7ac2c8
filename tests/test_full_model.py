"""The controller on the full model (1) (current, wind, waves constant in the earth frame)
follows the same trajectory as on the reduced model (7) with tau_E = D v_Ec + tau_Ewind +
tau_Ewave, to integrator tolerance."""
import warnings

import numpy as np
import pytest

from odin import core, params, sim
from odin.commands import sim as sim_cmd

TOL = 1e-7   # integrator tolerance 1e-10 over a 60 s run, relative to each state's range


@pytest.mark.parametrize("feedback", ["state", "output"])
@pytest.mark.parametrize("env", [{}, {"v_Ecx": 0.3, "v_Ecy": 0.15, "tau_Ewind3": 4.0,
                                      "tau_Ewave1": 60.0}])
def test_full_equals_reduced(feedback, env, lib):
    s_full = params.fast(feedback=feedback).replace(solver={"plant": "full"}, environment=env)
    eq = s_full.environment.equivalent_loads(s_full.vehicle)
    s_red = params.fast(feedback=feedback).replace(loads=eq)
    a, b = core.simulate(s_full, lib), core.simulate(s_red, lib)
    scale = np.maximum(np.abs(b.x).max(axis=0), 1.0)
    assert np.max(np.abs(a.x - b.x) / scale) < TOL
    # the state-feedback observer's gain K_El m ~ 940 amplifies state differences; 1e-4 N is
    # still 1e-6 of the loads
    np.testing.assert_allclose(a.diag["tau_tilde"], b.diag["tau_tilde"], rtol=0, atol=1e-4)


def test_cli_full_plant(tmp_path, capsys):
    assert sim_cmd.main(["--plant", "full", "--t-final", "5", "--no-plot",
                     "--out", str(tmp_path)]) == 0
    assert "feedback output" in capsys.readouterr().out


def test_loads_the_full_plant_does_not_feel_are_said():
    """[loads] with solver.plant = 'full': the plant feels [environment]'s equivalent load
    (125, 62.5, 8 with the defaults), so a [loads] that differs is said, naming both (it was
    ignored silently: the estimate converged to 125 N where the file said 200 N). Equal ones,
    the defaults, say nothing."""
    s = params.paper().replace(solver={"plant": "full"})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        params.validate(s)
        params.validate(s.replace(loads={"tau_Eu": 200.0}))
    said = [str(w.message) for w in caught if w.category is params.UnusedSettingWarning]
    assert said == ["[loads] acts on the reduced model (7) only: with solver.plant = 'full' "
                    "the plant feels [environment]'s equivalent load (125 N, 62.5 N, 8 N m), "
                    "not [loads] (200 N, 62.5 N, 8 N m); set the loads in [environment] "
                    "(current, wind, waves)"], said
