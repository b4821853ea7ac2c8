"""The cost integrand W of (72): an identity proved symbolically with l, R, u* written from
docs/cost.md (tests/symbolic.py, Paper.cost), derive/cost.py pinned to them, then checked along
runs."""
import numpy as np
import pytest
import sympy as sp

from derive import cost, saturation
from derive.symbols import Symbols
from odin import core, params
from symbolic import Paper, is_zero, real

sigma = sp.Function("sigma")
SIGMAS = [("undefined", sigma)] + sorted(saturation.SATURATIONS.items())


def _error_space():
    """x = col(tau~_El, tau~_Er, X1e, X2e, psi_e, r_e), V_Sigma = V4 + |tau~|^2/2 (C6) from
    the paper's V4 (61), its gradient, and abstract closed-loop rates x'."""
    P = Paper()
    x = sp.Matrix(real("tt_u tt_v tt_r e1 e2 X2e1 X2e2 psi_e r_e"))
    V4 = P.V(x[3:5, 0], x[5:7, 0], x[7], x[8])[3]
    V_S = V4 + (x[0]**2 + x[1]**2 + x[2]**2) / 2
    dVdx = sp.Matrix([[sp.diff(V_S, xi) for xi in x]])
    x_dot = sp.Matrix(real("f1:10"))
    return P, x, V_S, dVdx, x_dot


@pytest.mark.symbolic
@pytest.mark.parametrize("name,sig", SIGMAS, ids=[n for n, _ in SIGMAS])
def test_W_is_minus_2beta_Vdot_symbolically(name, sig):
    """With l, R, u = -R^-1 (L_G V)^T, u* written from docs/cost.md and (17)-(20), and
    beta_u1 = beta_r1 = beta: L_G V = col(X2e, rho3 r_e), u reproduces v = -K2bar sigma(X2e) and
    tau_r1 = -k4 r_e (64), and W = l + u*^T R u* = -2 beta dV_Sigma/dt along any closed loop
    x' (the Hamilton-Jacobi-Bellman identity of Lemma 3.3 for this choice)."""
    P, x, V_S, dVdx, x_dot = _error_space()
    X2e, r_e = x[5:7, 0], x[8]
    c = P.cost(sig, X2e, r_e, dVdx, x_dot)
    assert is_zero(c["LGV"] - sp.Matrix([[X2e[0], X2e[1], P.rho3 * r_e]]))
    K2bar = P.K2 / P.beta_u1
    assert is_zero(c["u"] - sp.Matrix([-K2bar[0, 0] * sig(X2e[0]), -K2bar[1, 1] * sig(X2e[1]),
                                       -P.k4 * r_e]))
    Vdot = (dVdx * x_dot)[0]
    assert is_zero((c["W"] + 2 * P.beta_u1 * Vdot).subs(P.beta_r1, P.beta_u1))


@pytest.mark.symbolic
@pytest.mark.parametrize("name,sig", SIGMAS, ids=[n for n, _ in SIGMAS])
def test_cost_terms_pinned(name, sig):
    """derive/cost.py's q, u*^T R u* (for beta_u1 != beta_r1 too), l and W (beta_u1 = beta_r1,
    as (72) requires) equal the expressions written from docs/cost.md, with V_Sigma' the
    derivative along the closed-loop rates x'. A cost with K2bar = K2 (no division by
    beta_u1) fails here (V4 itself is pinned in tests/test_symbolic_pinned.py)."""
    P, x, V_S, dVdx, x_dot = _error_space()
    S = Symbols()
    X2e, r_e = x[5:7, 0], x[8]
    Vdot = (dVdx * x_dot)[0]
    got = cost.cost_terms(S, sig, X2e, r_e, V_S, Vdot)
    want = P.cost(sig, X2e, r_e, dVdx, x_dot)
    assert is_zero(got["q"] - want["q"])
    assert is_zero(got["uRu"] - want["uRu"])
    same_beta = {P.beta_r1: P.beta_u1}
    for key in ("ell", "W"):
        assert is_zero((got[key] - want[key]).subs(same_beta)), key
    # q is regular at X2e = 0 (sigma(x)/x appears only times x^2)
    assert got["q"].subs({X2e[0]: 0, X2e[1]: 0, r_e: 0}) == 0


def _cumulative_simpson(t, y):
    """Integral of y from t[0] to t[2k], composite Simpson on an even, uniform grid."""
    h = t[1] - t[0]
    pieces = h / 3 * (y[0:-2:2] + 4 * y[1:-1:2] + y[2::2])
    return np.concatenate([[0.0], np.cumsum(pieces)])


@pytest.mark.parametrize("preset,feedback",
                         [("paper", "output"), ("fast", "output"), ("fast", "state")])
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
