"""Seeded points with asymmetric parameters, so that a swapped index, a dropped factor or a
wrong gain shows: every pair the design could confuse (k11/k12, k21/k22, kEl1/kEl2, K1El/K2El
and their components, k1Er/k2Er, rho1/rho2/rho3, beta_u1/beta_r1) differs, omega_ud != 1, the
observer states and tau_ud's derivatives are nonzero.

Parameters: ASYMMETRIC scaled by independent factors in [0.85, 1.15]; states drawn around a
running vehicle. (47) holds with margin at every draw, so alpha_psi (46) is defined.
"""
ASYMMETRIC = dict(
    m_RB=125.0, m_A=62.5, J_RB=8.0, J_A=4.0, d_l=468.0, d_r=30.0,
    tau_Eu_min=93.75, tau_Eu_max=281.25, tau_Ev_min=-37.5, tau_Ev_max=150.0,
    tau_Er_min=6.0, tau_Er_max=18.0,
    beta_u1=2.5, beta_r1=3.2, k11=0.4, k12=0.75, k21=300.0, k22=520.0, k3=4.0, k4=8.5,
    kEl1=4.0, kEl2=6.5, kEr=5.5, k1El1=3.0, k1El2=7.0, k2El1=4.5, k2El2=6.0,
    k1Er=5.0, k2Er=2.5, rho1=1.5, rho2=0.7, rho3=2.2,
    tau_Eu=125.0, tau_Ev=62.5, tau_Er=8.0, tau_ud_cmd=2100.0, omega_ud=1.7, tau_rd=10.0)

SCALES = dict(x=10, y=10, psi=3, u=3, v=1, r=0.5, x_d=10, y_d=10, psi_d=3, u_d=3, v_d=0.5,
              r_d=0.5, dtau_ud=50, ddtau_ud=20, xi_El1=300, xi_El2=300, xi_r=10, Xhat21=3,
              Xhat22=3, r_hat=0.5)


def parameters(rng):
    """A dict of every parameter (p, true loads, reference commands) by manifest name."""
    return {k: v * rng.uniform(0.85, 1.15) for k, v in ASYMMETRIC.items()}


def state(rng):
    """A dict of every closed-loop state (both modes' observer states) by manifest name."""
    s = {n: rng.normal(0.0, sc) for n, sc in SCALES.items()}
    s.update(tau_ud=1875.0 * rng.uniform(0.9, 1.1))
    return s
