"""The vehicle model (7), the reference model (9), the tau_ud prefilter, and Definition 3.1.

All functions take mpmath numbers (or floats) and return lists of mpmath numbers; ``p`` is a
dict of parameters keyed by the manifest's element names (SI units: kg, kg m^2, kg/s, N, N m).
"""
from mpmath import mp


def sigma(name):
    """A smooth saturation function of Definition 3.1: 'tanh' (Section 6) or 'algebraic',
    sigma(s) = s / sqrt(1 + s^2). Both are odd, increasing, with limits +-1."""
    if name == "tanh":
        return mp.tanh
    if name == "algebraic":
        return lambda s: s / mp.sqrt(1 + s * s)
    raise ValueError(f"no reference for saturation {name!r}")


def mass(p):
    """m = m_RB + m_A (kg), J = J_RB + J_A (kg m^2), Eq. (7) and (21)."""
    return p["m_RB"] + p["m_A"], p["J_RB"] + p["J_A"]


def rot(psi, a, b):
    """J_l(psi) col(a, b) = col(a cos psi - b sin psi, a sin psi + b cos psi), Eq. (21)."""
    c, s = mp.cos(psi), mp.sin(psi)
    return [c * a - s * b, s * a + c * b]


def rot_T(psi, a, b):
    """J_l(psi)^T col(a, b), the earth-to-body rotation."""
    c, s = mp.cos(psi), mp.sin(psi)
    return [c * a + s * b, -s * a + c * b]


def plant(p, state, tau_u, tau_r, tau_E):
    """eta' = J(psi) nu; M nu' = -C(nu) nu - D nu + col(tau_u, 0, tau_r) + J^T(psi) tau_E, Eq. (7).

    state = (x, y, psi, u, v, r) with (x, y) m, psi rad earth-fixed, (u, v) m/s, r rad/s
    body-fixed. C(nu) = m [[0, 0, -v], [0, 0, u], [v, -u, 0]] with m = m_RB + m_A (C_RB + C_A of
    Section 2.1), so -C(nu) nu = col(m v r, -m u r, 0). tau_E = (tau_Eu N, tau_Ev N, tau_Er N m),
    earth-fixed and constant."""
    x, y, psi, u, v, r = state
    m, J = mass(p)
    ex, ey = rot(psi, u, v)
    bu, bv = rot_T(psi, tau_E[0], tau_E[1])
    du = (m * v * r - p["d_l"] * u + tau_u + bu) / m
    dv = (-m * u * r - p["d_l"] * v + bv) / m
    dr = (-p["d_r"] * r + tau_r + tau_E[2]) / J
    return [ex, ey, r, du, dv, dr]


def reference(p, ref, tau_ud, tau_rd):
    """Reference model (9): (7) with tau_d = col(tau_ud, 0, tau_rd) and no load.
    ref = (x_d, y_d, psi_d, u_d, v_d, r_d)."""
    return plant(p, ref, tau_ud, tau_rd, (0, 0, 0))


def prefilter(tau, dtau, ddtau, cmd, omega):
    """(d/dt + omega)^3 tau_ud = omega^3 tau_ud_cmd, written as a first-order system in
    (tau_ud N, dtau_ud N/s, ddtau_ud N/s^2): expanding the cube,
    tau''' = omega^3 (cmd - tau) - 3 omega^2 tau' - 3 omega tau''."""
    return [dtau, ddtau, omega**3 * (cmd - tau) - 3 * omega**2 * dtau - 3 * omega * ddtau]


def prefilter_step(t, tau0, cmd, omega):
    """Analytic response of the prefilter from rest at tau0 to a step of the command to cmd at
    t = 0. The error e = tau - cmd solves (d/dt + omega)^3 e = 0 with e(0) = tau0 - cmd,
    e'(0) = e''(0) = 0, so e = e(0) exp(-omega t) (1 + omega t + (omega t)^2 / 2), and
    e'  = -e(0) omega^3 t^2 exp(-omega t) / 2,
    e'' =  e(0) omega^3 t (omega t / 2 - 1) exp(-omega t).
    Returns (tau_ud, dtau_ud, ddtau_ud); t < 0 gives the resting state."""
    if t <= 0:
        return tau0, 0.0, 0.0
    e0, w = tau0 - cmd, omega
    ex = mp.exp(-w * t)
    return (cmd + e0 * ex * (1 + w * t + (w * t)**2 / 2),
            -e0 * w**3 * t**2 * ex / 2,
            e0 * w**3 * t * (w * t / 2 - 1) * ex)
