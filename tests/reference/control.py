"""The control law of Section 4 (and of Section 5 with the estimates): alpha_1 (29), Omega (39),
tau_u* (40), alpha_psi (46), alpha_r (57) with the chain-rule correction of errata 12, its
partial derivatives, tau_r2 (64) and tau_r* (65).

Conventions (README, "Choices"): K2 = diag(k21, k22) is the gain applied in tau_u*
(K2 = beta_u1 K2bar); k4 is the gain before beta_r1, tau_r1* = beta_r1 tau_r1 = -beta_r1 k4 r_e.
"""
from mpmath import mp

from . import observers
from .model import mass, rot


def alpha1(p, X1e, X2d):
    """alpha_1 = -K1 X1e + X1d' with K1 = diag(k11, k12) and X1d' = X2d = J_l(psi_d) col(u_d,
    v_d) (m/s), Eq. (29)."""
    return [-p["k11"] * X1e[0] + X2d[0], -p["k12"] * X1e[1] + X2d[1]]


def omega(p, sig, X2e, tau_hat, psi_d, tau_ud):
    """col(Omega_1, Omega_2) = -K2 sigma(X2e) - tau_hat_El + J_l(psi_d) col(tau_ud, 0) (N),
    Eq. (39) (the hat-bar of the print is the estimate, errata 7)."""
    return [-p["k21"] * sig(X2e[0]) - tau_hat[0] + mp.cos(psi_d) * tau_ud,
            -p["k22"] * sig(X2e[1]) - tau_hat[1] + mp.sin(psi_d) * tau_ud]


def tau_u_star(Om, psi):
    """tau_u* = Omega_1 cos psi + Omega_2 sin psi (N), Eq. (40)."""
    return Om[0] * mp.cos(psi) + Om[1] * mp.sin(psi)


def alpha_psi_and_partials(Om, psi_d, tau_ud):
    """alpha_psi = psi_d + atan(N / D), N = -Omega_1 sin psi_d + Omega_2 cos psi_d,
    D = Omega_1 cos psi_d + Omega_2 sin psi_d, Eq. (46); and its partial derivatives in psi_d
    and tau_ud at fixed X2e and tau_hat_El, derived by hand:

    Omega = a + tau_ud col(cos psi_d, sin psi_d) with a = -K2 sigma(X2e) - tau_hat_El free of
    psi_d and tau_ud, so N = -a1 s + a2 c and D = a1 c + a2 s + tau_ud (c, s of psi_d);
    dN/dpsi_d = -(D - tau_ud), dD/dpsi_d = N, dN/dtau_ud = 0, dD/dtau_ud = 1. With Q = N^2 + D^2
    (= |Omega|^2), d atan(N/D) = (D dN - N dD)/Q gives

      A_p  = d alpha_psi/d psi_d = tau_ud D / Q,
      A_t  = d alpha_psi/d tau_ud = -N / Q,
      A_pp = tau_ud N (Q - 2 D tau_ud) / Q^2     (dQ/dpsi_d = 2 N tau_ud),
      A_pt = ((D + tau_ud) Q - 2 tau_ud D^2) / Q^2   (dQ/dtau_ud = 2 D),
      A_tt = 2 N D / Q^2.
    """
    c, s = mp.cos(psi_d), mp.sin(psi_d)
    N = -Om[0] * s + Om[1] * c
    D = Om[0] * c + Om[1] * s
    Q = N * N + D * D
    t = tau_ud
    return {"alpha_psi": psi_d + mp.atan(N / D),
            "A_p": t * D / Q, "A_t": -N / Q,
            "A_pp": t * N * (Q - 2 * D * t) / Q**2,
            "A_pt": ((D + t) * Q - 2 * t * D * D) / Q**2,
            "A_tt": 2 * N * D / Q**2}


def alpha_r_and_partials(p, a, psi_e, r_d, dtau_ud):
    """alpha_r = -k3 psi_e + (d alpha_psi/d psi_d) r_d + (d alpha_psi/d tau_ud) tau_ud' (rad/s),
    Eq. (57) with the chain rule of (53) (the print has r_ud and tau_ud, errata 12). As a
    function of (psi_d, r_d, tau_ud, tau_ud', tau_hat_El, X2e, psi_e):
      d alpha_r/d psi_d   = A_pp r_d + A_pt tau_ud',
      d alpha_r/d r_d     = A_p,
      d alpha_r/d tau_ud  = A_pt r_d + A_tt tau_ud',
      d alpha_r/d tau_ud' = A_t."""
    return {"alpha_r": -p["k3"] * psi_e + a["A_p"] * r_d + a["A_t"] * dtau_ud,
            "R_p": a["A_pp"] * r_d + a["A_pt"] * dtau_ud,
            "R_r": a["A_p"],
            "R_t": a["A_pt"] * r_d + a["A_tt"] * dtau_ud,
            "R_dt": a["A_t"]}


def tau_r2(p, a, ar, r_d, tauref, tau_hat_Er):
    """tau_r2 = d_r (A_p r_d + A_t tau_ud') - tau_hat_Er + J (d alpha_r/d psi_d) r_d
    + (d alpha_r/d r_d)(-d_r r_d + tau_rd) + J (d alpha_r/d tau_ud) tau_ud'
    + J (d alpha_r/d tau_ud') tau_ud'' (N m), Eq. (64): it cancels the known terms of
    J r_e' in (60), where -d_r r = -d_r r_e - d_r alpha_r."""
    _, J = mass(p)
    tau_ud, dtau, ddtau, tau_rd = tauref
    return (p["d_r"] * (a["A_p"] * r_d + a["A_t"] * dtau) - tau_hat_Er
            + J * ar["R_p"] * r_d + ar["R_r"] * (-p["d_r"] * r_d + tau_rd)
            + J * ar["R_t"] * dtau + J * ar["R_dt"] * ddtau)


def law(p, sig, X1, psi, X2, r, tau_hat, ref, tauref):
    """tau_u* (40) and tau_r* = -beta_r1 k4 r_e + tau_r2 (65) with every intermediate, from
    X1 (m), psi (rad), X2 earth-fixed (m/s) or its estimate, r (rad/s) or its estimate, the
    estimates tau_hat = (Eu N, Ev N, Er N m), ref = (x_d, y_d, psi_d, u_d, v_d, r_d) and
    tauref = (tau_ud, tau_ud', tau_ud'', tau_rd)."""
    x_d, y_d, psi_d, u_d, v_d, r_d = ref
    tau_ud, dtau = tauref[0], tauref[1]
    X1e = [X1[0] - x_d, X1[1] - y_d]                      # (26)
    X2d = rot(psi_d, u_d, v_d)                            # (21)
    a1 = alpha1(p, X1e, X2d)
    X2e = [X2[0] - a1[0], X2[1] - a1[1]]                  # (26)
    Om = omega(p, sig, X2e, tau_hat, psi_d, tau_ud)
    a = alpha_psi_and_partials(Om, psi_d, tau_ud)
    psi_e = psi - a["alpha_psi"]                          # (26)
    ar = alpha_r_and_partials(p, a, psi_e, r_d, dtau)
    r_e = r - ar["alpha_r"]                               # (52)
    t_u = tau_u_star(Om, psi)
    t_r = -p["beta_r1"] * p["k4"] * r_e + tau_r2(p, a, ar, r_d, tauref, tau_hat[2])
    return {"X1e": X1e, "X2e": X2e, "alpha1": a1, "Omega": Om, "alpha_psi": a["alpha_psi"],
            "psi_e": psi_e, "alpha_r": ar["alpha_r"], "r_e": r_e, "tau_u": t_u, "tau_r": t_r,
            "partials": {**a, **ar}}


def controller_sf(p, sig, meas, xi, ref, tauref):
    """State feedback (Section 4): estimates of (24) from the measured state, the law, and xi'.
    meas = (x, y, psi, u, v, r), xi = (xi_El1, xi_El2, xi_r). Returns (tau_u, tau_r),
    xi' (3), tau_hat (3), the sigma arguments and the law's intermediates."""
    x, y, psi, u, v, r = meas
    X2 = rot(psi, u, v)
    args = observers.sf_arguments(p, X2, r, xi)
    th = observers.estimates(p, sig, args)
    L = law(p, sig, (x, y), psi, X2, r, th, ref, tauref)
    xi_dot = observers.sf_xi_dot(p, X2, r, psi, L["tau_u"], L["tau_r"], th)
    return {"tau": [L["tau_u"], L["tau_r"]], "xi_dot": xi_dot, "tau_hat": th, "args": args,
            "law": L, "X2_used": X2, "r_used": r}


def controller_of(p, sig, meas, xi, ref, tauref):
    """Output feedback (Section 5): observers (69) from eta alone and the Section 4 law with
    Xhat2, r_hat in place of X2, r (71). meas = (x, y, psi),
    xi = (xi_El1, xi_El2, Xhat21, Xhat22, xi_r, r_hat); xi' in the same order."""
    x, y, psi = meas
    X2h, rh = [xi[2], xi[3]], xi[5]
    args = observers.of_arguments(p, (x, y), psi, X2h, rh, (xi[0], xi[1]), xi[4])
    th = observers.estimates(p, sig, args)
    L = law(p, sig, (x, y), psi, X2h, rh, th, ref, tauref)
    X2h_dot, rh_dot, xiEl_dot, xir_dot = observers.of_dynamics(
        p, psi, X2h, rh, L["tau_u"], L["tau_r"], th)
    xi_dot = [xiEl_dot[0], xiEl_dot[1], X2h_dot[0], X2h_dot[1], xir_dot, rh_dot]
    return {"tau": [L["tau_u"], L["tau_r"]], "xi_dot": xi_dot, "tau_hat": th, "args": args,
            "law": L, "X2_used": X2h, "r_used": rh}
