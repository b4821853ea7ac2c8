"""The exact SymPy partials of alpha_psi and alpha_r ((C1), (53), (60), (64)) agree with
CasADi's automatic differentiation of the same expressions."""
import casadi as ca
import numpy as np
import pytest
import sympy as sp

from conftest import RTOL_AD
from derive import casadi_emit, control, saturation
from derive.symbols import Symbols
from points import draw


def _setup(sigma_name):
    S = Symbols()
    ex, z = control.design(S, saturation.get(sigma_name))
    r, tr = S.ref, S.tauref
    coords = [z["X2e1"], z["X2e2"], z["psi_e"], z["tau_hat_Eu"], z["tau_hat_Ev"],
              r["psi_d"], r["r_d"], tr["tau_ud"], tr["dtau_ud"]]
    params = sorted({s for e in (ex["alpha_psi"], ex["alpha_r"]) for s in e.free_symbols}
                    - set(coords), key=str)
    return ex, coords, params


@pytest.mark.parametrize("sigma_name", sorted(saturation.SATURATIONS))
@pytest.mark.parametrize("which", ["alpha_psi", "alpha_r"])
def test_exact_partials_match_ad(which, sigma_name, rng):
    ex, coords, params = _setup(sigma_name)
    expr = ex[which]
    exact = [sp.diff(expr, c) for c in coords]
    syms = coords + params
    sx = ca.SX.sym("w", len(syms))
    env = dict(zip(syms, [sx[i] for i in range(len(syms))]))
    f_sx, *d_sx = casadi_emit.to_sx([expr] + exact, env)
    ad = ca.jacobian(f_sx, sx[:len(coords)])
    F = ca.Function("F", [sx], [ca.vertcat(*d_sx), ad.T])
    names = [str(s) for s in syms]
    names = [{"X2e1": "X2e", "X2e2": "X2e", "psi_e": "psi", "tau_hat_Eu": "tau_Eu",
              "tau_hat_Ev": "tau_Ev"}.get(n, n) for n in names]
    for _ in range(5):
        w = draw(rng, names)
        w[0:2] = rng.normal(0, 1, 2)                        # X2e
        w[3:5] = [rng.uniform(100, 250), rng.uniform(40, 140)]  # estimates inside bounds (8)
        a, b = (np.array(o).ravel() for o in F(w))
        assert np.all(np.abs(a - b) <= RTOL_AD * np.maximum(np.abs(b), np.abs(b).max()))
    # alpha_r is linear in psi_e with slope -k3 (57), and alpha_psi does not depend on psi_e
    if which == "alpha_psi":
        assert exact[2] == 0
    else:
        assert sp.simplify(exact[2] + Symbols().p["k3"]) == 0
