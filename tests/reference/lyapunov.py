"""Lyapunov functions V1 (27), V2 (33), V3 (54), V4 (61), V_Sigma (C6), the closed loop, and
the cost terms l (20), u*^T R u* and W (72) as docs/cost.md defines them.

Closed-loop states and parameters are dicts keyed by the manifest's element names:
plant (x, y, psi, u, v, r), reference (x_d .. r_d), (tau_ud, dtau_ud, ddtau_ud), the observer
states of the mode; parameters p plus the true loads (tau_Eu, tau_Ev, tau_Er) and the reference
commands (tau_ud_cmd, omega_ud, tau_rd).
"""
from mpmath import mp

from . import control
from .model import mass, plant, prefilter, reference, rot

PLANT = ("x", "y", "psi", "u", "v", "r")
REF = ("x_d", "y_d", "psi_d", "u_d", "v_d", "r_d")
TAU = ("tau_ud", "dtau_ud", "ddtau_ud")
OBS = {"sf": ("xi_El1", "xi_El2", "xi_r"),
       "of": ("xi_El1", "xi_El2", "Xhat21", "Xhat22", "xi_r", "r_hat")}


def state_names(mode):
    return PLANT + REF + TAU + OBS[mode]


def V_all(p, X1e, X2e, psi_e, r_e):
    """V1 = |X1e|^2/2 (27); V2 = rho1 V1 + (m/2)|X2e|^2 (33); V3 = V2 + (rho2/2) psi_e^2 (54);
    V4 = V3 + (rho3/2) J r_e^2 (61)."""
    m, J = mass(p)
    V1 = (X1e[0]**2 + X1e[1]**2) / 2
    V2 = p["rho1"] * V1 + m * (X2e[0]**2 + X2e[1]**2) / 2
    V3 = V2 + p["rho2"] * psi_e**2 / 2
    V4 = V3 + p["rho3"] * J * r_e**2 / 2
    return [V1, V2, V3, V4]


def controller(mode, p, sig, s):
    """The controller of ``mode`` at closed-loop state s."""
    ref = [s[n] for n in REF]
    tauref = [s["tau_ud"], s["dtau_ud"], s["ddtau_ud"], p["tau_rd"]]
    xi = [s[n] for n in OBS[mode]]
    if mode == "sf":
        return control.controller_sf(p, sig, [s[n] for n in PLANT], xi, ref, tauref)
    return control.controller_of(p, sig, [s[n] for n in PLANT[:3]], xi, ref, tauref)


def closed_loop(mode, p, sig, s):
    """x' of the closed loop: plant (7) with the true loads, reference (9), prefilter, observers.
    Returns a dict keyed like s."""
    c = controller(mode, p, sig, s)
    f = plant(p, [s[n] for n in PLANT], c["tau"][0], c["tau"][1],
              (p["tau_Eu"], p["tau_Ev"], p["tau_Er"]))
    f += reference(p, [s[n] for n in REF], s["tau_ud"], p["tau_rd"])
    f += prefilter(s["tau_ud"], s["dtau_ud"], s["ddtau_ud"], p["tau_ud_cmd"], p["omega_ud"])
    f += c["xi_dot"]
    return dict(zip(state_names(mode), f))


def diagnostics(mode, p, sig, s):
    """The diagnostics of a closed-loop state: errors (26), (52), alphas, V1..V4, controls,
    estimates, tau_tilde = tau_E - tau_hat, state errors X2 - X2_used, r - r_used, sigma
    arguments; and V_Sigma (C6) = V4 + |tau_tilde_El|^2/2 + tau_tilde_Er^2/2."""
    c = controller(mode, p, sig, s)
    L = c["law"]
    V = V_all(p, L["X1e"], L["X2e"], L["psi_e"], L["r_e"])
    th = c["tau_hat"]
    tt = [p["tau_Eu"] - th[0], p["tau_Ev"] - th[1], p["tau_Er"] - th[2]]
    X2 = rot(s["psi"], s["u"], s["v"])
    return {"errors": [*L["X1e"], *L["X2e"], L["psi_e"], L["r_e"]],
            "alphas": [*L["alpha1"], L["alpha_psi"], L["alpha_r"]],
            "V": V, "tau": c["tau"], "tau_hat": th, "tau_tilde": tt,
            "state_tilde": [X2[0] - c["X2_used"][0], X2[1] - c["X2_used"][1],
                            s["r"] - c["r_used"]],
            "sigma_args": c["args"],
            "V_Sigma": V[3] + (tt[0]**2 + tt[1]**2 + tt[2]**2) / 2,
            "_law": L}


def rate_along_loop(fun, mode, p, sig, s):
    """d/dt fun(s) along the closed loop, dfun(s + h f(s))/dh at h = 0, by mpmath's
    high-precision numerical differentiation (a different method from the chain rule the
    implementation applies symbolically)."""
    f = closed_loop(mode, p, sig, s)
    return mp.diff(lambda h: fun({**s, **{n: s[n] + h * f[n] for n in f}}), 0)


def cost(mode, p, sig, s):
    """V_Sigma, its rate, l (20), u*^T R u*, W (72), V4, its rate (docs/cost.md).

    With L_G V = col(X2e, rho3 r_e) and R^-1 = diag(K2bar diag(sigma(X2ie)/X2ie), k4/rho3),
    K2bar = K2/beta_u1: the stabilizing u = -R^-1 (L_G V)^T = col(-K2bar sigma(X2e), -k4 r_e),
    the applied u* = col(beta_u1 v, beta_r1 tau_r1), and with q_v = sum K2bar_i X2ie sigma(X2ie),
    q_r = k4 rho3 r_e^2, q = q_v + q_r = L_G V R^-1 (L_G V)^T:
      L_f V = V_Sigma' - L_G V u* = V_Sigma' + beta_u1 q_v + beta_r1 q_r,
      l = -2 beta (L_f V + L_G V u) + beta (beta - 2) q = -2 beta (L_f V - q) + beta (beta - 2) q,
      u*^T R u* = beta_u1^2 q_v + beta_r1^2 q_r,  W = l + u*^T R u*,  beta = beta_u1 (72)."""
    d = diagnostics(mode, p, sig, s)
    X2e, r_e = d["errors"][2:4], d["errors"][5]
    b, br = p["beta_u1"], p["beta_r1"]
    K2bar = (p["k21"] / b, p["k22"] / b)
    q_v = K2bar[0] * X2e[0] * sig(X2e[0]) + K2bar[1] * X2e[1] * sig(X2e[1])
    q_r = p["k4"] * p["rho3"] * r_e**2
    VS_dot = rate_along_loop(lambda z: diagnostics(mode, p, sig, z)["V_Sigma"], mode, p, sig, s)
    V4_dot = rate_along_loop(lambda z: diagnostics(mode, p, sig, z)["V"][3], mode, p, sig, s)
    LfV = VS_dot + b * q_v + br * q_r
    q = q_v + q_r
    ell = -2 * b * (LfV - q) + b * (b - 2) * q
    uRu = b**2 * q_v + br**2 * q_r
    return {"V_Sigma": d["V_Sigma"], "V_Sigma_dot": VS_dot, "ell": ell, "uRu": uRu,
            "W": ell + uRu, "V4": d["V"][3], "V4_dot": V4_dot}
