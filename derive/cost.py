"""The cost of Lemma 3.3 / Appendix C.3 along the closed loop, and its integrand W of (72).

What C.3 prints does not type-check (u holds tau_u1 twice, G is a diagonal of mismatched
blocks, and C12 equates the scalar tau_u1 with a 2-vector); docs/cost.md gives the full
argument. The smallest consistent choice, used here:

* x = col(tau_tilde_El, tau_tilde_Er, X1e, X2e, psi_e, r_e) (C10), the error coordinates.
* u = col(v_1, v_2, tau_r1): v = -K2bar sigma(X2e) is the planar correcting force that (36)
  assigns as if the plane were fully actuated, and tau_r1 = -k4 r_e (64). The part of the real
  surge force that is not v, col(A1, A2) = J_l(psi) col(tau_u*, 0) - Omega, stays in f, exactly
  as in (51).
* G: rows X2e get M_l^-1 for v, row r_e gets 1/J for tau_r1, all else 0; f = x' - G u*.
* R^-1 = diag(K2bar diag(sigma(X2ie)/X2ie), k4/rho3) (C12), positive definite.
* V = V_Sigma = V4 + |tau_tilde_El|^2/2 + tau_tilde_Er^2/2 (C6).
* beta = beta_u1 = beta_r1 (72) (K2 = beta_u1 K2bar, tau_r1* = beta_r1 tau_r1).

Then L_G V = col(X2e, rho3 r_e), u = -R^-1 (L_G V)^T reproduces v and tau_r1, and
W = l(x) + u*^T R u* with l of (20). When beta_u1 = beta_r1 = beta this is exactly
W = -2 beta dV_Sigma/dt along the closed loop (tests/test_cost.py proves it symbolically), so
the cost (19) accumulated up to t is 2 beta (V_Sigma(0) - V_Sigma(t)).
"""

from .saturation import vector


def cost_terms(S, sigma, X2e, r_e, V_Sigma, V_Sigma_dot):
    """Returns dict with q = L_G V R^-1 (L_G V)^T, l (20), u*^T R u*, W (72).

    V_Sigma_dot is dV/dt along the actual closed loop, x' = f + G u*. The factors
    sigma(X2ie)/X2ie of R^-1 appear only multiplied by X2ie^2, so q is regular at X2e = 0."""
    p = S.p
    beta = p["beta_u1"]
    K2bar = [p["k21"] / p["beta_u1"], p["k22"] / p["beta_u1"]]
    sig = vector(sigma, X2e)
    # q = sum_i X2ie (K2bar_i sigma(X2ie)/X2ie) X2ie + (rho3 r_e)(k4/rho3)(rho3 r_e)
    q = K2bar[0] * X2e[0] * sig[0] + K2bar[1] * X2e[1] * sig[1] + p["k4"] * p["rho3"] * r_e**2
    # u*^T R u* with u* = beta_u1 u for v and beta_r1 u for tau_r1
    uRu = (p["beta_u1"]**2 * (K2bar[0] * X2e[0] * sig[0] + K2bar[1] * X2e[1] * sig[1])
           + p["beta_r1"]**2 * p["k4"] * p["rho3"] * r_e**2)
    # L_f V = Vdot - L_G V u*, and L_G V u* = -(beta_u1 q_v + beta_r1 q_r)
    LGu_star = -(p["beta_u1"] * (K2bar[0] * X2e[0] * sig[0] + K2bar[1] * X2e[1] * sig[1])
                 + p["beta_r1"] * p["k4"] * p["rho3"] * r_e**2)
    LfV = V_Sigma_dot - LGu_star
    # l of (20): -2 beta dV/dx (f + G u(x)) + beta (beta - 2) q, with L_G V u(x) = -q
    ell = -2 * beta * (LfV - q) + beta * (beta - 2) * q
    return {"q": q, "ell": ell, "uRu": uRu, "W": ell + uRu}
