"""Lyapunov functions of the backstepping stages: (27), (33), (54), (61)."""
import sympy as sp


def V_all(S, X1e, X2e, psi_e, r_e):
    """V1 = |X1e|^2/2 (27); V2 = rho1 V1 + m|X2e|^2/2 (33); V3 = V2 + rho2 psi_e^2/2 (54);
    V4 = V3 + rho3 J r_e^2/2 (61). Returns col(V1, V2, V3, V4)."""
    p = S.p
    V1 = (X1e.T * X1e)[0] / 2
    V2 = p["rho1"] * V1 + S.m * (X2e.T * X2e)[0] / 2
    V3 = V2 + p["rho2"] * psi_e**2 / 2
    V4 = V3 + p["rho3"] * S.J * r_e**2 / 2
    return sp.Matrix([V1, V2, V3, V4])
