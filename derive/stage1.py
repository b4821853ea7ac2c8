"""Stage 1 of Section 4.2: alpha_1 (29), tau_u* (39)-(40), alpha_psi (46).

alpha_psi is built as a function of independent coordinates (psi_d, tau_ud, tau_hat_El, X2e),
exactly as Stage 2 differentiates it, Eq. (53).
"""
import sympy as sp

from .model import rotation_l
from .saturation import vector


def alpha1(S, X1e, X2d):
    """alpha_1 = -K1 X1e + X1d' with X1d' = X2d, Eq. (29)."""
    p = S.p
    return -sp.diag(p["k11"], p["k12"]) * X1e + X2d


def Omega(S, sigma, X2e, tau_hat_El, psi_d, tau_ud):
    """col(Omega1, Omega2) = -K2 sigma(X2e) - tau_hat_El + J_l(psi_d) tau_dl, Eq. (39),
    with tau_dl = col(tau_ud, 0). (39) prints a hat-bar tau_El; it is the estimate tau_hat_El."""
    p = S.p
    K2 = sp.diag(p["k21"], p["k22"])
    return -K2 * vector(sigma, X2e) - tau_hat_El + rotation_l(psi_d) * sp.Matrix([tau_ud, 0])


def tau_u_star(Om, psi):
    """tau_u* = Omega1 cos(psi) + Omega2 sin(psi), Eq. (40)."""
    return Om[0] * sp.cos(psi) + Om[1] * sp.sin(psi)


def alpha_psi(Om, psi_d):
    """alpha_psi = psi_d + atan[(-Omega1 sin psi_d + Omega2 cos psi_d) /
    (Omega1 cos psi_d + Omega2 sin psi_d)], Eq. (46).

    It solves -sin(alpha_psi) Omega1 + cos(alpha_psi) Omega2 = 0 on the branch where
    col(Omega1, Omega2) points along alpha_psi; the denominator stays >= eps0 > 0 under (47),
    so alpha_psi is smooth and follows psi_d continuously (no 2 pi wrap)."""
    c, s = sp.cos(psi_d), sp.sin(psi_d)
    return psi_d + sp.atan((-Om[0] * s + Om[1] * c) / (Om[0] * c + Om[1] * s))


def design_symbols():
    """Independent coordinates in which alpha_psi and alpha_r are differentiated, Eq. (53), (60)."""
    names = ("X2e1", "X2e2", "psi_e", "tau_hat_Eu", "tau_hat_Ev", "tau_hat_Er")
    return dict(zip(names, sp.symbols(names, real=True)))
