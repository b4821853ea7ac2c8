"""The ODIN model: Eq. (7), its cascade form (22), the reference model (9)/(23).

Frames: ``nu`` = col(u, v, r) is body-fixed, ``eta`` = col(x, y, psi) and ``tau_E`` are
earth-fixed.
"""
import sympy as sp


def rotation(psi):
    """J(psi), the body-to-earth rotation of Section 2.1."""
    return sp.Matrix([[sp.cos(psi), -sp.sin(psi), 0], [sp.sin(psi), sp.cos(psi), 0], [0, 0, 1]])


def rotation_l(psi):
    """J_l(psi), the planar block of J(psi), Eq. (21)."""
    return sp.Matrix([[sp.cos(psi), -sp.sin(psi)], [sp.sin(psi), sp.cos(psi)]])


def coriolis(mass, nu):
    """C(nu) for a body of planar mass ``mass``: mass*[[0,0,-v],[0,0,u],[v,-u,0]], Section 2.1."""
    u, v, _ = nu
    return mass * sp.Matrix([[0, 0, -v], [0, 0, u], [v, -u, 0]])


def matrices(S):
    """M = M_RB + M_A, D of Eq. (7), from the vehicle symbols."""
    p = S.p
    M = sp.diag(S.m, S.m, S.J)
    D = sp.diag(p["d_l"], p["d_l"], p["d_r"])
    return M, D


def plant_rhs(S, eta, nu, tau_u, tau_r, tau_E):
    """eta' = J(psi) nu, nu' = M^-1 [-C(nu) nu - D nu + tau + J^-1(psi) tau_E], Eq. (7).

    tau = col(tau_u, 0, tau_r): the ODIN has no sway thruster. tau_E is earth-fixed and constant
    (Assumption 2.1).
    """
    M, D = matrices(S)
    psi = eta[2]
    tau = sp.Matrix([tau_u, 0, tau_r])
    C = coriolis(S.m, nu)
    eta_dot = rotation(psi) * nu
    nu_dot = M.inv() * (-C * nu - D * nu + tau + rotation(psi).T * tau_E)
    return eta_dot.col_join(nu_dot)


def reference_rhs(S, eta_d, nu_d, tau_ud, tau_rd):
    """Reference model (9): Eq. (7) with tau_d = col(tau_ud, 0, tau_rd) and no load."""
    return plant_rhs(S, eta_d, nu_d, tau_ud, tau_rd, sp.zeros(3, 1))


def cascade_rhs(S, X2, r, psi, tau_u, tau_r, tau_El, tau_Er):
    """Cascade form (22): X1' = X2, M_l X2' = -D_l X2 + tau_El + J_l(psi) tau_l;
    J r' = -d_r r + tau_Er + tau_r (the print has "r' - 1/J(...)"; '=' is meant, see
    docs/errata.md). Returns (X2', r')."""
    p = S.p
    tau_l = sp.Matrix([tau_u, 0])
    X2_dot = (-p["d_l"] * X2 + tau_El + rotation_l(psi) * tau_l) / S.m
    r_dot = (-p["d_r"] * r + tau_Er + tau_r) / S.J
    return X2_dot, r_dot


def ud_prefilter_rhs(tau_ud, dtau_ud, ddtau_ud, tau_ud_cmd, omega):
    """Third-order prefilter (s + omega)^3 tau_ud = omega^3 tau_ud_cmd.

    Not in the paper: it makes a commanded change of surge force twice differentiable, as
    Control Objective 2.1 requires, and its step response is monotone, so tau_ud stays between
    its initial value and the command. A constant tau_ud = tau_ud_cmd is an equilibrium.
    """
    dddtau = omega**3 * (tau_ud_cmd - tau_ud) - 3 * omega**2 * dtau_ud - 3 * omega * ddtau_ud
    return sp.Matrix([dtau_ud, ddtau_ud, dddtau])
