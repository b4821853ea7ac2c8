"""The full model (1) with ocean current, wind and waves, Section 2.1 and Assumption 2.1.

M_RB nu' + C_RB(nu) nu + M_A nu_r' + C_A(nu_r) nu_r + D nu_r = tau + tau_wind + tau_wave,
nu_r = nu - nu_c, nu_c = J^-1(psi) v_Ec, tau_wind = J^-1(psi) tau_Ewind,
tau_wave = J^-1(psi) tau_Ewave, with v_Ec, tau_Ewind, tau_Ewave constant and earth-fixed (3).
The text of (1) is cut off in the paper; this is the standard form it stands for. The
reduction to (7) holds with tau_E = D v_Ec + tau_Ewind + tau_Ewave (docs/errata.md, (5)).
"""
import sympy as sp

from .model import coriolis, rotation


def plant_rhs(S, eta, nu, tau_u, tau_r, v_Ec, tau_Ewind, tau_Ewave):
    """eta' = J(psi) nu and nu' solved from (1). v_Ec = col(v_Ecx, v_Ecy, 0), earth-fixed."""
    p = S.p
    psi, r = eta[2], nu[2]
    M_RB = sp.diag(p["m_RB"], p["m_RB"], p["J_RB"])
    M_A = sp.diag(p["m_A"], p["m_A"], p["J_A"])
    D = sp.diag(p["d_l"], p["d_l"], p["d_r"])
    Jinv = rotation(psi).T
    nu_c = Jinv * v_Ec
    nu_c_dot = sp.diff(Jinv, psi) * v_Ec * r   # v_Ec constant, psi' = r
    nu_r = nu - nu_c
    tau = sp.Matrix([tau_u, 0, tau_r])
    rhs = (tau + Jinv * (tau_Ewind + tau_Ewave) - coriolis(p["m_RB"], nu) * nu
           + M_A * nu_c_dot - coriolis(p["m_A"], nu_r) * nu_r - D * nu_r)
    nu_dot = (M_RB + M_A).inv() * rhs
    return (rotation(psi) * nu).col_join(nu_dot)
