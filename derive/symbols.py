"""Symbols of the design and the element order of every vector input.

One source of truth: the tuples below fix the order of the elements of every input of every
generated function, and the manifest written by ``python -m derive`` repeats them for the
runtime, which never imports this module.

Argument order of every generated function: (state, inputs, p, env), where ``p`` holds the
vehicle, the bounds (8), the gains and the Lyapunov weights, and ``env`` the true loads that
only the plant sees.
"""
import sympy as sp

# Vehicle, Section 2.1: masses in kg, inertias in kg m^2, d_l in kg/s, d_r in kg m^2/s.
VEHICLE = ("m_RB", "m_A", "J_RB", "J_A", "d_l", "d_r")
# Bounds (8) on the earth-fixed load tau_E: forces in N, moment in N m.
BOUNDS = ("tau_Eu_min", "tau_Eu_max", "tau_Ev_min", "tau_Ev_max", "tau_Er_min", "tau_Er_max")
# Gains. K1 = diag(k11, k12) (29); K2 = diag(k21, k22) of (39), the gain applied in tau_u*
# (K2 = beta_u1 * K2bar); k3 (57); k4 (64), applied as beta_r1*k4 in tau_r* (65);
# K_El = diag(kEl1, kEl2), k_Er: state-feedback observers (24);
# K_1El = diag(k1El1, k1El2), K_2El = diag(k2El1, k2El2), k_1Er, k_2Er: output-feedback
# observers (69).
GAINS = ("beta_u1", "beta_r1", "k11", "k12", "k21", "k22", "k3", "k4",
         "kEl1", "kEl2", "kEr", "k1El1", "k1El2", "k2El1", "k2El2", "k1Er", "k2Er")
# Weights of the Lyapunov functions (33), (54), (61); they change no control, only V and W.
WEIGHTS = ("rho1", "rho2", "rho3")
P = VEHICLE + BOUNDS + GAINS + WEIGHTS
# True constant earth-fixed loads of Assumption 2.1 / Eq. (7), seen only by the plant.
ENV = ("tau_Eu", "tau_Ev", "tau_Er")
# Environment of the full model (1): earth-fixed constant current (m/s), wind and wave loads
# (N, N, N m), Assumption 2.1.
ENV_FULL = ("v_Ecx", "v_Ecy", "tau_Ewind1", "tau_Ewind2", "tau_Ewind3", "tau_Ewave1",
            "tau_Ewave2", "tau_Ewave3")

# Plant (7): earth-fixed position and yaw, body-fixed velocities.
PLANT = ("x", "y", "psi", "u", "v", "r")
# Reference model (9), the same quantities with subscript d.
REF = ("x_d", "y_d", "psi_d", "u_d", "v_d", "r_d")
# Surge reference force and its first two derivatives (Control Objective 2.1), and tau_rd.
TAUREF = ("tau_ud", "dtau_ud", "ddtau_ud", "tau_rd")
# Command of the reference prefilter that makes tau_ud smooth: tau_ud follows tau_ud_cmd
# through three real poles at -omega_ud, so tau_ud, its first and second derivatives exist.
REFCMD = ("tau_ud_cmd", "omega_ud", "tau_rd")
# Observer states: state feedback (24), output feedback (69).
OBS_SF = ("xi_El1", "xi_El2", "xi_r")
OBS_OF = ("xi_El1", "xi_El2", "Xhat21", "Xhat22", "xi_r", "r_hat")
# Measurements: state feedback measures eta and nu, output feedback eta only.
MEAS_SF = PLANT
MEAS_OF = ("x", "y", "psi")


def syms(names, **assumptions):
    """Real SymPy symbols for a tuple of names, in order."""
    return sp.symbols(names, real=True, **assumptions) if names else ()


class Symbols:
    """All symbols, grouped, with the derived vehicle constants m = m_RB + m_A, J = J_RB + J_A."""

    def __init__(self):
        # Bounds are real of either sign; masses, damping, gains and weights are positive.
        self.p = {n: sp.Symbol(n, real=True) if n in BOUNDS else sp.Symbol(n, positive=True)
                  for n in P}
        self.env = dict(zip(ENV, syms(ENV)))
        self.env_full = dict(zip(ENV_FULL, syms(ENV_FULL)))
        self.plant = dict(zip(PLANT, syms(PLANT)))
        self.ref = dict(zip(REF, syms(REF)))
        self.tauref = dict(zip(TAUREF, syms(TAUREF)))
        self.refcmd = {"tau_ud_cmd": sp.Symbol("tau_ud_cmd", real=True),
                       "omega_ud": sp.Symbol("omega_ud", positive=True),
                       "tau_rd": self.tauref["tau_rd"]}
        self.obs_sf = dict(zip(OBS_SF, syms(OBS_SF)))
        self.obs_of = dict(zip(OBS_OF, syms(OBS_OF)))
        p = self.p
        self.m = p["m_RB"] + p["m_A"]
        self.J = p["J_RB"] + p["J_A"]

    def vec(self, group, names):
        return sp.Matrix([group[n] for n in names])
