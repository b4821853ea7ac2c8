"""The control law of Section 4 assembled: tau_u* (40) and tau_r* (65) from the measured
(or, Section 5, estimated) state, the reference and the disturbance estimates.

alpha_psi, alpha_r and tau_r2 are first built in the independent design coordinates (X2e,
psi_e, tau_hat) where their partials are taken, then evaluated at the actual X2e = X2 - alpha_1,
psi_e = psi - alpha_psi and the observers' estimates.
"""
import sympy as sp

from . import stage1, stage2
from .model import rotation_l


def design(S, sigma):
    """alpha_psi, alpha_r, tau_r2 and Omega as expressions in the design coordinates.

    Returns (dict of expressions, dict of design symbols)."""
    z = stage1.design_symbols()
    ref, tr = S.ref, S.tauref
    X2e = sp.Matrix([z["X2e1"], z["X2e2"]])
    that_El = sp.Matrix([z["tau_hat_Eu"], z["tau_hat_Ev"]])
    Om = stage1.Omega(S, sigma, X2e, that_El, ref["psi_d"], tr["tau_ud"])
    a_psi = stage1.alpha_psi(Om, ref["psi_d"])
    a_r = stage2.alpha_r(S, a_psi, z["psi_e"], ref["psi_d"], ref["r_d"], tr["tau_ud"],
                         tr["dtau_ud"])
    t_r2 = stage2.tau_r2(S, a_psi, a_r, ref["psi_d"], ref["r_d"], tr["tau_ud"], tr["dtau_ud"],
                         tr["ddtau_ud"], tr["tau_rd"], z["tau_hat_Er"])
    return {"Omega": Om, "alpha_psi": a_psi, "alpha_r": a_r, "tau_r2": t_r2}, z


def law(S, sigma, X1, psi, X2, r, tau_hat):
    """tau_u* (40), tau_r* (65) and every intermediate, from X1 = col(x, y), psi, X2 (earth-fixed
    velocity J_l(psi) col(u, v), or its estimate), r (or its estimate), tau_hat = col(tau_hat_Eu,
    tau_hat_Ev, tau_hat_Er), with the reference S.ref and tau_ud, its derivatives, tau_rd in
    S.tauref. Returns a dict of expressions."""
    ref = S.ref
    X1d = sp.Matrix([ref["x_d"], ref["y_d"]])
    X2d = rotation_l(ref["psi_d"]) * sp.Matrix([ref["u_d"], ref["v_d"]])
    X1e = X1 - X1d                                  # (26)
    a1 = stage1.alpha1(S, X1e, X2d)                 # (29)
    X2e = X2 - a1                                   # (26)
    ex, z = design(S, sigma)
    at = {z["X2e1"]: X2e[0], z["X2e2"]: X2e[1], z["tau_hat_Eu"]: tau_hat[0],
          z["tau_hat_Ev"]: tau_hat[1], z["tau_hat_Er"]: tau_hat[2]}
    a_psi = ex["alpha_psi"].xreplace(at)
    psi_e = psi - a_psi                             # (26)
    at[z["psi_e"]] = psi_e
    Om = ex["Omega"].xreplace(at)
    a_r = ex["alpha_r"].xreplace(at)
    r_e = r - a_r                                   # (52)
    t_u = stage1.tau_u_star(Om, psi)                # (40)
    t_r = stage2.tau_r_star(S, r_e, ex["tau_r2"].xreplace(at))  # (65)
    return {"X1e": X1e, "X2e": X2e, "alpha1": a1, "alpha_psi": a_psi, "psi_e": psi_e,
            "alpha_r": a_r, "r_e": r_e, "Omega": Om, "tau_u": t_u, "tau_r": t_r}
