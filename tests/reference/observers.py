"""The disturbance observers (24) (state feedback) and the disturbance-and-state observers (69)
(output feedback), with the corrections of docs/errata.md (items 17-19), and the centre
initialization of the observer states (README, "Observer initialization").

Bounds (8): D = (max - min)/2 and delta = (max + min)/2 per component, below Eq. (24).
"""
from .model import mass, rot


def half_mid(p, comp):
    """(Delta, delta) of component 'Eu', 'Ev' or 'Er', below Eq. (24)."""
    lo, hi = p[f"tau_{comp}_min"], p[f"tau_{comp}_max"]
    return (hi - lo) / 2, (hi + lo) / 2


def sf_arguments(p, X2, r, xi):
    """Arguments of sigma in (24): xi_El + K_El M_l X2 and xi_r + k_Er J r, with
    K_El = diag(kEl1, kEl2), X2 earth-fixed (m/s), r (rad/s)."""
    m, J = mass(p)
    return [xi[0] + p["kEl1"] * m * X2[0], xi[1] + p["kEl2"] * m * X2[1],
            xi[2] + p["kEr"] * J * r]


def estimates(p, sig, args):
    """tau_hat = Delta sigma(argument) + delta for (Eu, Ev, Er), Eq. (24) and (69)."""
    out = []
    for comp, a in zip(("Eu", "Ev", "Er"), args):
        D, d = half_mid(p, comp)
        out.append(D * sig(a) + d)
    return out


def sf_xi_dot(p, X2, r, psi, tau_u, tau_r, tau_hat):
    """xi_El' = -K_El tau_hat_El - K_El [-D_l X2 + J_l(psi) col(tau_u, 0)],
    xi_r' = -k_Er tau_hat_Er - k_Er (-d_r r + tau_r), Eq. (24).

    With it the argument phi = xi_El + K_El M_l X2 has phi' = K_El tau_tilde_El along (22), so
    tau_tilde_El' = -K_El D_El sigma'(phi) tau_tilde_El, Eq. (25)."""
    f = rot(psi, tau_u, 0)
    return [-p["kEl1"] * tau_hat[0] - p["kEl1"] * (-p["d_l"] * X2[0] + f[0]),
            -p["kEl2"] * tau_hat[1] - p["kEl2"] * (-p["d_l"] * X2[1] + f[1]),
            -p["kEr"] * tau_hat[2] - p["kEr"] * (-p["d_r"] * r + tau_r)]


def of_arguments(p, X1, psi, X2_hat, r_hat, xi_El, xi_r):
    """Arguments of sigma in (69): xi_El + K_1El X1 + K_2El M_l Xhat2 ((69a) prints K_1 X_1EI in
    the xi' line; K_1El X1 is meant, errata 17) and xi_r + k_1Er psi + k_2Er J r_hat."""
    m, J = mass(p)
    return [xi_El[0] + p["k1El1"] * X1[0] + p["k2El1"] * m * X2_hat[0],
            xi_El[1] + p["k1El2"] * X1[1] + p["k2El2"] * m * X2_hat[1],
            xi_r + p["k1Er"] * psi + p["k2Er"] * J * r_hat]


def of_dynamics(p, psi, X2_hat, r_hat, tau_u, tau_r, tau_hat):
    """Eq. (69) corrected:
    M_l Xhat2' = -D_l Xhat2 + tau_hat_El + J_l(psi) col(tau_u, 0),
    xi_El' = -K_2El [tau_hat_El - D_l Xhat2 + J_l(psi) col(tau_u, 0)] - K_1El Xhat2,
    J r_hat' = +(-d_r r_hat + tau_hat_Er + tau_r)   ((69b) prints a leading minus, errata 18),
    xi_r' = -k_2Er [tau_hat_Er - d_r r_hat + tau_r] - k_1Er r_hat.

    Derivation: phi = xi_El + K_1El X1 + K_2El M_l Xhat2 has
    phi' = xi_El' + K_1El X2 + K_2El (-D_l Xhat2 + tau_hat_El + J_l tau_l) = K_1El (X2 - Xhat2),
    so tau_tilde_El' = -D_El sigma'(phi) K_1El X2_tilde (errata 19: K_1El, not K_2El).
    Returns (Xhat2' (2), r_hat', xi_El' (2), xi_r')."""
    m, J = mass(p)
    f = rot(psi, tau_u, 0)
    g = [tau_hat[i] - p["d_l"] * X2_hat[i] + f[i] for i in range(2)]
    X2_hat_dot = [g[0] / m, g[1] / m]
    gr = tau_hat[2] - p["d_r"] * r_hat + tau_r
    xi_El_dot = [-p["k2El1"] * g[0] - p["k1El1"] * X2_hat[0],
                 -p["k2El2"] * g[1] - p["k1El2"] * X2_hat[1]]
    return X2_hat_dot, gr / J, xi_El_dot, -p["k2Er"] * gr - p["k1Er"] * r_hat


def centre_sf(p, meas):
    """xi(0) with every argument of sigma in (24) zero: xi_Ei = -kEl_i m X2_i, xi_r = -kEr J r,
    so every estimate starts at the centre delta of its bounds. meas = (x, y, psi, u, v, r)."""
    m, J = mass(p)
    X2 = rot(meas[2], meas[3], meas[4])
    return [-p["kEl1"] * m * X2[0], -p["kEl2"] * m * X2[1], -p["kEr"] * J * meas[5]]


def centre_of(p, meas, xi):
    """xi(0) with every argument of sigma in (69) zero; Xhat2 and r_hat pass through.
    meas = (x, y, psi); xi = (xi_El1, xi_El2, Xhat21, Xhat22, xi_r, r_hat)."""
    m, J = mass(p)
    return [-p["k1El1"] * meas[0] - p["k2El1"] * m * xi[2],
            -p["k1El2"] * meas[1] - p["k2El2"] * m * xi[3],
            xi[2], xi[3],
            -p["k1Er"] * meas[2] - p["k2Er"] * J * xi[5],
            xi[5]]
