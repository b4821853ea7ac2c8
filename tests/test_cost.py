"""The cost integrand W of (72): an identity proved symbolically, then checked along runs."""
import numpy as np
import pytest
import sympy as sp

from derive import cost, saturation
from derive.symbols import Symbols
from odin import core, params


def test_W_is_minus_2beta_Vdot_symbolically():
    """With beta_u1 = beta_r1 = beta, W = l + u*^T R u* equals -2 beta dV/dt for any V, Vdot:
    the Hamilton-Jacobi-Bellman identity of Lemma 3.3 for the choice of derive/cost.py."""
    S = Symbols()
    X2e = sp.Matrix(sp.symbols("X2e1 X2e2", real=True))
    r_e, V, Vdot = sp.symbols("r_e V Vdot", real=True)
    c = cost.cost_terms(S, saturation.get("tanh"), X2e, r_e, V, Vdot)
    beta = S.p["beta_u1"]
    diff = (c["W"] + 2 * beta * Vdot).subs(S.p["beta_r1"], beta)
    assert sp.simplify(diff) == 0
    # and l is W minus u*^T R u*, both finite at X2e = 0 (sigma(x)/x appears only times x^2)
    assert c["q"].subs({X2e[0]: 0, X2e[1]: 0, r_e: 0}) == 0


def _cumulative_simpson(t, y):
    """Integral of y from t[0] to t[2k], composite Simpson on an even, uniform grid."""
    h = t[1] - t[0]
    pieces = h / 3 * (y[0:-2:2] + 4 * y[1:-1:2] + y[2::2])
    return np.concatenate([[0.0], np.cumsum(pieces)])


@pytest.mark.parametrize("preset,feedback", [("paper", "of"), ("fast", "of"), ("fast", "sf")])
def test_W_integrates_to_the_drop_of_V(preset, feedback, lib):
    """Along a run, the integral of W over [0, t] equals 2 beta (V_Sigma(0) - V_Sigma(t)):
    W (from the generated symbolic derivative) agrees with V sampled on the trajectory."""
    s = params.PRESETS[preset](feedback=feedback, t_final=2.0, dt=1e-4)
    r = core.simulate(s, lib)
    W, V = r.series("cost", "W"), r.series("cost", "V_Sigma")
    beta = s.gains.beta_u1
    integral = _cumulative_simpson(r.t, W)
    drop = 2 * beta * (V[0] - V[::2])
    assert np.max(np.abs(integral - drop)) <= 1e-6 * np.max(np.abs(drop))
