"""Stage 2 of Section 4.3: alpha_r (57) and tau_r* (64)-(65), with their exact partials (C1).

All partial derivatives are taken by sympy.diff in the independent coordinates of
:func:`derive.stage1.design_symbols`; none is written by hand.
"""
import sympy as sp


def alpha_r(S, a_psi, psi_e, psi_d, r_d, tau_ud, dtau_ud):
    """alpha_r = -k3 psi_e + (d alpha_psi/d psi_d) r_d + (d alpha_psi/d tau_ud) tau_ud', Eq. (57).

    (57) and (55) print tau_ud and r_ud where tau_ud' is meant: (53) differentiates alpha_psi
    along t, so the chain rule gives d alpha_psi/d tau_ud * tau_ud' (docs/errata.md)."""
    return (-S.p["k3"] * psi_e + sp.diff(a_psi, psi_d) * r_d
            + sp.diff(a_psi, tau_ud) * dtau_ud)


def tau_r2(S, a_psi, a_r, psi_d, r_d, tau_ud, dtau_ud, ddtau_ud, tau_rd, tau_hat_Er):
    """tau_r2 of Eq. (64):
    d_r (da_psi/dpsi_d r_d + da_psi/dtau_ud tau_ud') - tau_hat_Er + J da_r/dpsi_d r_d
    + da_r/dr_d (-d_r r_d + tau_rd) + J da_r/dtau_ud tau_ud' + J da_r/dtau_ud' tau_ud''."""
    p = S.p
    J = S.J
    d = sp.diff
    return (p["d_r"] * (d(a_psi, psi_d) * r_d + d(a_psi, tau_ud) * dtau_ud) - tau_hat_Er
            + J * d(a_r, psi_d) * r_d + d(a_r, r_d) * (-p["d_r"] * r_d + tau_rd)
            + J * d(a_r, tau_ud) * dtau_ud + J * d(a_r, dtau_ud) * ddtau_ud)


def tau_r_star(S, r_e, t_r2):
    """tau_r* = beta_r1 tau_r1 + tau_r2 with tau_r1 = -k4 r_e, Eqs. (64)-(65)."""
    return -S.p["beta_r1"] * S.p["k4"] * r_e + t_r2
