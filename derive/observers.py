"""Bounded disturbance observers: Lemma 3.1 (13) -> Eq. (24), Lemma 3.2 (15) -> Eq. (69).

Every observer is built from the lemma's generic form, so the estimates of Section 4 and 5 are
the lemma applied to the cascade (22), not copies of the printed (24) and (69).
"""
import sympy as sp


def centre_halfwidth(lo, hi):
    """Delta = (max - min)/2 and delta = (max + min)/2 of the bounds, below Eq. (24)."""
    return (hi - lo) / 2, (hi + lo) / 2


def bounds(S):
    """D_El, delta_El, Delta_Er, delta_Er of Eq. (24) from the bounds (8), as lists."""
    p = S.p
    Du, du = centre_halfwidth(p["tau_Eu_min"], p["tau_Eu_max"])
    Dv, dv = centre_halfwidth(p["tau_Ev_min"], p["tau_Ev_max"])
    Dr, dr = centre_halfwidth(p["tau_Er_min"], p["tau_Er_max"])
    return (Du, Dv), (du, dv), Dr, dr


def lemma31(sigma, lo_half, mid, k, x2, f, xi):
    """Lemma 3.1, Eq. (13), for x2' = f + theta:
    theta_hat = Delta sigma(xi + k x2) + delta,  xi' = -k theta_hat - k f.
    Returns (theta_hat, xi_dot, argument of sigma)."""
    arg = xi + k * x2
    theta_hat = lo_half * sigma(arg) + mid
    return theta_hat, -k * theta_hat - k * f, arg


def lemma32(sigma, half, mid, k1, k2, a, x1, x2_hat, f, xi):
    """Lemma 3.2, Eq. (15), for x1' = x2, x2' = -a x2 + f + theta:
    theta_hat = Delta sigma(xi + k1 x1 + k2 x2_hat) + delta,
    x2_hat'   = -a x2_hat + f + theta_hat,
    xi'       = -k2 theta_hat - k2 (-a x2_hat + f) - k1 x2_hat.
    Returns (theta_hat, x2_hat_dot, xi_dot, argument of sigma)."""
    arg = xi + k1 * x1 + k2 * x2_hat
    theta_hat = half * sigma(arg) + mid
    x2_hat_dot = -a * x2_hat + f + theta_hat
    xi_dot = -k2 * theta_hat - k2 * (-a * x2_hat + f) - k1 * x2_hat
    return theta_hat, x2_hat_dot, xi_dot, arg


def state_feedback(S, sigma, X2, r, psi, tau_u, tau_r, xi):
    """Eq. (24): Lemma 3.1 on the momenta m X2_i and J r of (22).

    tau_hat_El = D_El sigma(xi_El + K_El M_l X2) + delta_El,
    xi_El' = -K_El tau_hat_El - K_El [-D_l X2 + J_l(psi) tau_l],
    tau_hat_Er = Delta_Er sigma(xi_r + k_Er J r) + delta_Er,
    xi_r' = -k_Er tau_hat_Er - k_Er (-d_r r + tau_r).
    Returns (tau_hat[3], xi_dot[3], sigma arguments[3])."""
    from .model import rotation_l
    p = S.p
    (Du, Dv), (du, dv), Dr, dr = bounds(S)
    f_l = -p["d_l"] * X2 + rotation_l(psi) * sp.Matrix([tau_u, 0])
    hat_u, dxi_u, a_u = lemma31(sigma, Du, du, p["kEl1"], S.m * X2[0], f_l[0], xi[0])
    hat_v, dxi_v, a_v = lemma31(sigma, Dv, dv, p["kEl2"], S.m * X2[1], f_l[1], xi[1])
    hat_r, dxi_r, a_r = lemma31(sigma, Dr, dr, p["kEr"], S.J * r, -p["d_r"] * r + tau_r, xi[2])
    return (sp.Matrix([hat_u, hat_v, hat_r]), sp.Matrix([dxi_u, dxi_v, dxi_r]),
            sp.Matrix([a_u, a_v, a_r]))


def output_feedback(S, sigma, X1, psi, X2_hat, r_hat, tau_u, tau_r, xi_El, xi_r):
    """Eq. (69) derived from Lemma 3.2 on (22), only eta measured.

    Position, per axis i, with x1 = X1_i, x2 = m X2_i (momentum), a = d_l/m, f = (J_l tau_l)_i:
      tau_hat_Ei = D_i sigma(xi_Ei + k1El_i X1_i + k2El_i m Xhat2_i) + delta_i,
      m Xhat2_i' = -d_l Xhat2_i + tau_hat_Ei + (J_l tau_l)_i,
      xi_Ei'     = -k2El_i [tau_hat_Ei - d_l Xhat2_i + (J_l tau_l)_i] - k1El_i Xhat2_i.
    Lemma 3.2's x1 is the momentum's integral m X1_i; (69) puts k1El on X1_i itself, which is
    the lemma with k1 = k1El_i/m: the term -k1 x2_hat of the lemma becomes -k1El_i Xhat2_i.
    (69a) prints K_1 X_1EI inside xi_El'; it is K_1El X1. Heading likewise with x2 = J r:
      r_hat' = +(1/J)(-d_r r_hat + tau_hat_Er + tau_r)  ((69b) prints a leading minus).
    Returns (tau_hat[3], Xhat2_dot[2], r_hat_dot, xi_El_dot[2], xi_r_dot, sigma arguments[3])."""
    from .model import rotation_l
    p = S.p
    (Du, Dv), (du, dv), Dr, dr = bounds(S)
    m, J = S.m, S.J
    f_l = rotation_l(psi) * sp.Matrix([tau_u, 0])
    out = []
    for i, (D, d, k1, k2) in enumerate(((Du, du, p["k1El1"], p["k2El1"]),
                                         (Dv, dv, p["k1El2"], p["k2El2"]))):
        # lemma in momentum coordinates: x1 = m X1_i, x2_hat = m Xhat2_i, a = d_l/m
        out.append(lemma32(sigma, D, d, k1 / m, k2, p["d_l"] / m,
                           m * X1[i], m * X2_hat[i], f_l[i], xi_El[i]))
    hat_r, pr_dot, dxi_r, a_r = lemma32(sigma, Dr, dr, p["k1Er"] / J, p["k2Er"], p["d_r"] / J,
                                        J * psi, J * r_hat, tau_r, xi_r)
    tau_hat = sp.Matrix([out[0][0], out[1][0], hat_r])
    X2_hat_dot = sp.Matrix([out[0][1] / m, out[1][1] / m])
    xi_El_dot = sp.Matrix([out[0][2], out[1][2]])
    args = sp.Matrix([out[0][3], out[1][3], a_r])
    return tau_hat, X2_hat_dot, pr_dot / J, xi_El_dot, dxi_r, args
