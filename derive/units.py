"""Unit and meaning of every element of every input and output of the generated functions.

One source: generated/manifest.json, the comments of the standalone controller's C header and
the FMUs' modelDescription.xml are all written from this table. An element whose name ends in
``_dot`` is the time derivative of the element named without it (unit per second).
"""
from .sampled import N_MAX

_PLANT = {
    "x": ("m", "earth-fixed x position"),
    "y": ("m", "earth-fixed y position"),
    "psi": ("rad", "yaw angle, earth-fixed"),
    "u": ("m/s", "surge velocity, body-fixed"),
    "v": ("m/s", "sway velocity, body-fixed"),
    "r": ("rad/s", "yaw rate, body-fixed"),
}

UNITS = {
    **_PLANT,
    **{f"{n}_d": (u, f"reference model (9): {d}") for n, (u, d) in _PLANT.items()},
    # vehicle, Section 2.1
    "m_RB": ("kg", "rigid-body mass"),
    "m_A": ("kg", "added mass"),
    "J_RB": ("kg m^2", "rigid-body yaw inertia"),
    "J_A": ("kg m^2", "added yaw inertia"),
    "d_l": ("kg/s", "surge and sway linear damping"),
    "d_r": ("kg m^2/s", "yaw linear damping"),
    # bounds (8)
    "tau_Eu_min": ("N", "lower bound (8) of the earth-fixed load tau_Eu"),
    "tau_Eu_max": ("N", "upper bound (8) of the earth-fixed load tau_Eu"),
    "tau_Ev_min": ("N", "lower bound (8) of the earth-fixed load tau_Ev"),
    "tau_Ev_max": ("N", "upper bound (8) of the earth-fixed load tau_Ev"),
    "tau_Er_min": ("N m", "lower bound (8) of the earth-fixed load moment tau_Er"),
    "tau_Er_max": ("N m", "upper bound (8) of the earth-fixed load moment tau_Er"),
    # gains
    "beta_u1": ("1", "beta_u1 of tau_u* (40), >= 2 (Lemma 3.3)"),
    "beta_r1": ("1", "beta_r1 of tau_r* (65), >= 2 (Lemma 3.3)"),
    "k11": ("1/s", "K1 = diag(k11, k12) of alpha_1 (29), x"),
    "k12": ("1/s", "K1 = diag(k11, k12) of alpha_1 (29), y"),
    "k21": ("N", "K2 = diag(k21, k22) of tau_u* (39), x"),
    "k22": ("N", "K2 = diag(k21, k22) of tau_u* (39), y"),
    "k3": ("1/s", "k3 of alpha_r (57)"),
    "k4": ("N m s/rad", "k4 of tau_r* (64)-(65)"),
    "kEl1": ("1/(N s)", "state-feedback observer gain K_El (24), x"),
    "kEl2": ("1/(N s)", "state-feedback observer gain K_El (24), y"),
    "kEr": ("1/(N m s)", "state-feedback observer gain k_Er (24)"),
    "k1El1": ("1/m", "output-feedback observer gain K_1El (69), x"),
    "k1El2": ("1/m", "output-feedback observer gain K_1El (69), y"),
    "k2El1": ("1/(N s)", "output-feedback observer gain K_2El (69), x"),
    "k2El2": ("1/(N s)", "output-feedback observer gain K_2El (69), y"),
    "k1Er": ("1/rad", "output-feedback observer gain k_1Er (69)"),
    "k2Er": ("1/(N m s)", "output-feedback observer gain k_2Er (69)"),
    "rho1": ("N/m", "Lyapunov weight rho1 (33); changes no control"),
    "rho2": ("J/rad^2", "Lyapunov weight rho2 (54); changes no control"),
    "rho3": ("1", "Lyapunov weight rho3 (61); changes no control"),
    # true loads (7) and the environment of (1)
    "tau_Eu": ("N", "true constant earth-fixed load, x (Assumption 2.1)"),
    "tau_Ev": ("N", "true constant earth-fixed load, y (Assumption 2.1)"),
    "tau_Er": ("N m", "true constant load moment (Assumption 2.1)"),
    "v_Ecx": ("m/s", "earth-fixed ocean current, x"),
    "v_Ecy": ("m/s", "earth-fixed ocean current, y"),
    "tau_Ewind1": ("N", "earth-fixed wind load, x"),
    "tau_Ewind2": ("N", "earth-fixed wind load, y"),
    "tau_Ewind3": ("N m", "wind load moment"),
    "tau_Ewave1": ("N", "earth-fixed wave load, x"),
    "tau_Ewave2": ("N", "earth-fixed wave load, y"),
    "tau_Ewave3": ("N m", "wave load moment"),
    # reference inputs
    "tau_ud": ("N", "reference surge force tau_ud (prefilter output)"),
    "dtau_ud": ("N/s", "first derivative of tau_ud"),
    "ddtau_ud": ("N/s^2", "second derivative of tau_ud"),
    "tau_rd": ("N m", "reference yaw moment tau_rd"),
    "tau_ud_cmd": ("N", "command of the tau_ud prefilter"),
    "omega_ud": ("1/s", "pole of the third-order tau_ud prefilter, (s + omega_ud)^3"),
    # observer states
    "xi_El1": ("1", "observer state xi_El, x ((24) or (69))"),
    "xi_El2": ("1", "observer state xi_El, y ((24) or (69))"),
    "xi_r": ("1", "observer state xi_r ((24) or (69))"),
    "Xhat21": ("m/s", "state-observer estimate of X2, x, earth-fixed (69)"),
    "Xhat22": ("m/s", "state-observer estimate of X2, y, earth-fixed (69)"),
    "r_hat": ("rad/s", "state-observer estimate of r (69)"),
    # time, sampling
    "t": ("s", "time"),
    "Ts": ("s", "sample period: the controls are held on [t_k, t_k + Ts)"),
    "h": ("s", "length of one RK4 sub-step"),
    "h_plant": ("s", "length of the RK4 step of the plant"),
    "substeps": ("1", "number of RK4 sub-steps per sample period, a whole number 1.."
                      f"{N_MAX} (ODIN_SUBSTEPS_MAX in C)"),
    # controls and estimates
    "tau_u": ("N", "surge force tau_u* (40)"),
    "tau_r": ("N m", "yaw moment tau_r* (65)"),
    "tau_hat_Eu": ("N", "estimate of tau_Eu"),
    "tau_hat_Ev": ("N", "estimate of tau_Ev"),
    "tau_hat_Er": ("N m", "estimate of tau_Er"),
    "tau_tilde_Eu": ("N", "estimate error tau_Eu - tau_hat_Eu"),
    "tau_tilde_Ev": ("N", "estimate error tau_Ev - tau_hat_Ev"),
    "tau_tilde_Er": ("N m", "estimate error tau_Er - tau_hat_Er"),
    # diagnostics
    "X1e1": ("m", "X1e = X1 - X1d (26), x"),
    "X1e2": ("m", "X1e = X1 - X1d (26), y"),
    "X2e1": ("m/s", "X2e = X2 - alpha_1 (26), x"),
    "X2e2": ("m/s", "X2e = X2 - alpha_1 (26), y"),
    "psi_e": ("rad", "psi_e = psi - alpha_psi (26)"),
    "r_e": ("rad/s", "r_e = r - alpha_r (52)"),
    "alpha11": ("m/s", "virtual control alpha_1 (29), x"),
    "alpha12": ("m/s", "virtual control alpha_1 (29), y"),
    "alpha_psi": ("rad", "virtual control alpha_psi (46)"),
    "alpha_r": ("rad/s", "virtual control alpha_r (57)"),
    "V1": ("m^2", "V1 (27)"),
    "V2": ("J", "V2 (33)"),
    "V3": ("J", "V3 (54)"),
    "V4": ("J", "V4 (61)"),
    "X2_tilde1": ("m/s", "state-observer error, x"),
    "X2_tilde2": ("m/s", "state-observer error, y"),
    "r_tilde": ("rad/s", "state-observer error of r"),
    "arg_Eu": ("1", "argument of the saturation function in the observer, x"),
    "arg_Ev": ("1", "argument of the saturation function in the observer, y"),
    "arg_Er": ("1", "argument of the saturation function in the observer, yaw"),
    "V_Sigma": ("nominal", "V_Sigma (C6)"),
    "V_Sigma_dot": ("nominal/s", "dV_Sigma/dt along the closed loop"),
    "ell": ("nominal/s", "l of (20)"),
    "uRu": ("nominal/s", "u*^T R u*"),
    "W": ("nominal/s", "W = l + u*^T R u* (72)"),
    "V4_dot": ("J/s", "dV4/dt along the closed loop"),
}

# variables of the FMUs (odin/fmu.py) that are no function's element
FMU_ONLY = {
    "tau_rd_before": ("N m", "internal reference: tau_rd before the switch time"),
    "tau_rd_switch_time": ("s", "internal reference: time at which tau_rd switches"),
    "tau_rd_after": ("N m", "internal reference: tau_rd from the switch time on"),
    "reference_internal": ("1", "true: the reference commands come from the schedule "
                                "parameters; false: from the inputs tau_ud_cmd, tau_rd"),
}
UNITS.update(FMU_ONLY)

_PER_SECOND = {"1": "1/s", "m": "m/s", "rad": "rad/s", "m/s": "m/s^2", "rad/s": "rad/s^2",
               "N": "N/s", "N/s": "N/s^2", "N/s^2": "N/s^3", "N m": "N m/s"}


def _initial(name):
    """``<base>0`` or ``<base>_0``: the initial value of ``<base>``, or None."""
    for cut in ("_0", "0"):
        if name.endswith(cut) and name[:-len(cut)] in UNITS:
            return name[:-len(cut)]
    return None


def unit(name):
    """Unit of the element ``name``; ``<base>_dot`` is the derivative of ``<base>``,
    ``<base>0`` / ``<base>_0`` its initial value."""
    if name in UNITS:
        return UNITS[name][0]
    if name.endswith("_dot") and name[:-4] in UNITS:
        return _PER_SECOND[UNITS[name[:-4]][0]]
    if _initial(name):
        return UNITS[_initial(name)][0]
    raise KeyError(f"no unit for element {name!r}: add it to derive/units.py")


def meaning(name):
    """One-line meaning of the element ``name``."""
    if name in UNITS:
        return UNITS[name][1]
    if name.endswith("_dot") and name[:-4] in UNITS:
        return f"time derivative of {name[:-4]}"
    if _initial(name):
        return f"initial value of {_initial(name)}: {UNITS[_initial(name)][1]}"
    raise KeyError(f"no meaning for element {name!r}: add it to derive/units.py")


# initial values the FMUs take as parameters
INITIAL = ("x0", "y0", "psi0", "u0", "v0", "r0", "x_d0", "y_d0", "psi_d0", "u_d0", "v_d0",
           "r_d0", "tau_ud0", "Xhat21_0", "Xhat22_0", "r_hat0")


def table(names):
    """{name: [unit, meaning]} for the given element names and every FMU-only variable."""
    return {n: [unit(n), meaning(n)] for n in sorted(set(names) | set(FMU_ONLY) | set(INITIAL))}
