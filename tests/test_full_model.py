"""The controller on the full model (1) (current, wind, waves constant in the earth frame)
follows the same trajectory as on the reduced model (7) with tau_E = D v_Ec + tau_Ewind +
tau_Ewave, to integrator tolerance."""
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
