"""Every function the project emits, as SymPy expressions with named, ordered inputs/outputs.

A function spec is (name, doc, inputs, outputs, needs_jacobian) with inputs
[(name, [symbols])] and outputs [(name, [expressions])]. The closed loops are in the DAE form
CasADi's integrator takes (inputs t, x, z, p, u; outputs ode, alg, quad, zero), with
p = P + ENV + REFCMD of derive.symbols.
"""
import sympy as sp

from . import casadi_emit, control, cost, full_model, lyapunov, model, observers, saturation
from .symbols import (ENV, ENV_FULL, MEAS_OF, MEAS_SF, OBS_OF, OBS_SF, P, PLANT, REF, REFCMD,
                      TAUREF, Symbols)

STATE_SF = PLANT + REF + ("tau_ud", "dtau_ud", "ddtau_ud") + OBS_SF
STATE_OF = PLANT + REF + ("tau_ud", "dtau_ud", "ddtau_ud") + OBS_OF
P_DAE = P + ENV + REFCMD
P_DAE_FULL = P + ENV_FULL + REFCMD


def _controller_sf(S, sigma, y, xi):
    """State feedback: observers (24) on measured X2, r; control (40), (65)."""
    X1 = sp.Matrix([y[0], y[1]])
    psi = y[2]
    X2 = model.rotation_l(psi) * sp.Matrix([y[3], y[4]])
    r = y[5]
    # the estimates do not depend on the control: tau_hat = D sigma(arg) + delta
    tau_hat, _, _ = observers.state_feedback(S, sigma, X2, r, psi, 0, 0, xi)
    law = control.law(S, sigma, X1, psi, X2, r, tau_hat)
    _, xi_dot, args = observers.state_feedback(S, sigma, X2, r, psi, law["tau_u"], law["tau_r"],
                                               xi)
    return law, tau_hat, xi_dot, args, X2, r


def _controller_of(S, sigma, eta, xi):
    """Output feedback: observers (69) from eta alone; control of (71): the Section 4 laws with
    the estimates Xhat2, r_hat in place of X2, r."""
    X1 = sp.Matrix([eta[0], eta[1]])
    psi = eta[2]
    xi_El = sp.Matrix([xi[0], xi[1]])
    X2h = sp.Matrix([xi[2], xi[3]])
    xi_r, r_h = xi[4], xi[5]
    tau_hat = observers.output_feedback(S, sigma, X1, psi, X2h, r_h, 0, 0, xi_El, xi_r)[0]
    law = control.law(S, sigma, X1, psi, X2h, r_h, tau_hat)
    _, X2h_dot, rh_dot, xiEl_dot, xir_dot, args = observers.output_feedback(
        S, sigma, X1, psi, X2h, r_h, law["tau_u"], law["tau_r"], xi_El, xi_r)
    xi_dot = sp.Matrix([xiEl_dot[0], xiEl_dot[1], X2h_dot[0], X2h_dot[1], xir_dot, rh_dot])
    return law, tau_hat, xi_dot, args, X2h, r_h


def _centre(S, sigma, args, xi):
    """xi such that every sigma argument is 0: each estimate starts at the centre of its bounds.
    Each argument is xi_i + (terms free of xi), so xi_i = -(those terms)."""
    return [sp.expand(-(a - xi_i)) for a, xi_i in zip(args, xi)]


def specs(sigma_name):
    """All function specs for one saturation function."""
    S = Symbols()
    sigma = saturation.get(sigma_name)
    v = S.vec
    p = v(S.p, P)
    env = v(S.env, ENV)
    cmd = [S.refcmd[n] for n in REFCMD]
    plant_x = v(S.plant, PLANT)
    ref_x = v(S.ref, REF)
    tauref = v(S.tauref, TAUREF)
    tr = S.tauref
    t = sp.Symbol("t", real=True)
    out = []

    # plant (7) and reference model (9)
    tau = sp.Matrix(sp.symbols("tau_u tau_r", real=True))
    plant_rhs = model.plant_rhs(S, plant_x[:3, 0], plant_x[3:, 0], tau[0], tau[1], env)
    out.append(("plant", "Reduced model (7): x' = f(x, tau; p, tau_E).",
                [("x", plant_x), ("tau", tau), ("p", p), ("env", env)],
                [("x_dot", plant_rhs)], True))
    ref_rhs = model.reference_rhs(S, ref_x[:3, 0], ref_x[3:, 0], tr["tau_ud"], tr["tau_rd"])
    out.append(("reference", "Reference model (9)/(23).",
                [("ref", ref_x), ("tauref", tauref), ("p", p)], [("ref_dot", ref_rhs)], False))

    env_full = v(S.env_full, ENV_FULL)
    vE = sp.Matrix([env_full[0], env_full[1], 0])
    wind, wave = env_full[2:5, 0], env_full[5:8, 0]

    def full_rhs(tu, tr):
        return full_model.plant_rhs(S, plant_x[:3, 0], plant_x[3:, 0], tu, tr, vE, wind, wave)

    out.append(("plant_full", "Full model (1) with constant earth-fixed current v_Ec, wind and "
                "wave loads (Assumption 2.1).",
                [("x", plant_x), ("tau", tau), ("p", p), ("env", env_full)],
                [("x_dot", full_rhs(tau[0], tau[1]))], False))

    for mode in ("sf", "of"):
        obs_names = OBS_SF if mode == "sf" else OBS_OF
        meas_names = MEAS_SF if mode == "sf" else MEAS_OF
        xi = v(S.obs_sf if mode == "sf" else S.obs_of, obs_names)
        meas = v(S.plant, meas_names)
        build = _controller_sf if mode == "sf" else _controller_of
        law, tau_hat, xi_dot, args, X2_used, r_used = build(S, sigma, meas, xi)
        ctrl_tau = sp.Matrix([law["tau_u"], law["tau_r"]])
        label = "state feedback, Section 4" if mode == "sf" else "output feedback, Section 5"
        out.append((f"controller_{mode}",
                    f"Controller ({label}): measurements, observer states, reference, "
                    "tau_ud and derivatives, tau_rd, parameters in; tau_u*, tau_r*, observer "
                    "derivatives, disturbance estimates out.",
                    [("meas", meas), ("xi", xi), ("ref", ref_x), ("tauref", tauref), ("p", p)],
                    [("tau", ctrl_tau), ("xi_dot", xi_dot), ("tau_hat", tau_hat)], False))
        # controller-side ODEs of the sampled-data controller (derive/sampled.py): observers
        # with the measurement and the applied control held, reference model, prefilter
        tau_held = sp.Matrix(sp.symbols("tau_u tau_r", real=True))
        pre = sp.Matrix([tr["tau_ud"], tr["dtau_ud"], tr["ddtau_ud"]])
        rc = sp.Matrix([S.refcmd[n] for n in REFCMD])
        out.append((f"ctlrhs_{mode}",
                    f"Controller-side ODEs ({label}) for one sample period: observer "
                    "derivatives with the measurement and the applied control held, reference "
                    "model (9), tau_ud prefilter.",
                    [("meas", meas), ("tau", tau_held), ("xi", xi), ("ref", ref_x),
                     ("pre", pre), ("cmd", rc), ("p", p)],
                    [("xi_dot", _observer_rhs(S, sigma, mode, meas, xi, tau_held)),
                     ("ref_dot", ref_rhs.xreplace({tr["tau_rd"]: S.refcmd["tau_rd"]})),
                     ("pre_dot", model.ud_prefilter_rhs(tr["tau_ud"], tr["dtau_ud"],
                                                        tr["ddtau_ud"], S.refcmd["tau_ud_cmd"],
                                                        S.refcmd["omega_ud"]))], False))
        out.append((f"observer_centre_{mode}",
                    "Observer states xi that put every disturbance estimate at the centre of "
                    "its bounds (argument of sigma = 0); other observer states pass through.",
                    [("meas", meas), ("xi", xi), ("p", p)],
                    [("xi0", _xi0(S, sigma, mode, meas, xi, args))], False))

        # closed loop: plant + reference + tau_ud prefilter + observers
        x_names = STATE_SF if mode == "sf" else STATE_OF
        x_cl = sp.Matrix(sp.symbols(" ".join(x_names), real=True))
        # identify closed-loop state symbols with the symbols the expressions use
        own = list(plant_x) + list(ref_x) + [tr["tau_ud"], tr["dtau_ud"], tr["ddtau_ud"]] \
            + list(xi)
        sub = dict(zip(own, x_cl))
        sub[tr["tau_rd"]] = S.refcmd["tau_rd"]
        ode = sp.Matrix.vstack(
            model.plant_rhs(S, plant_x[:3, 0], plant_x[3:, 0], law["tau_u"], law["tau_r"], env),
            model.reference_rhs(S, ref_x[:3, 0], ref_x[3:, 0], tr["tau_ud"], tr["tau_rd"]),
            model.ud_prefilter_rhs(tr["tau_ud"], tr["dtau_ud"], tr["ddtau_ud"],
                                   S.refcmd["tau_ud_cmd"], S.refcmd["omega_ud"]),
            xi_dot).xreplace(sub)
        p_dae = sp.Matrix(list(p) + list(env) + cmd)
        empty = sp.zeros(0, 1)
        out.append((f"ode_{mode}", f"Closed loop ({label}) in CasADi DAE form.",
                    [("t", sp.Matrix([t])), ("x", x_cl), ("z", empty), ("p", p_dae),
                     ("u", empty)],
                    [("ode", ode), ("alg", empty), ("quad", empty), ("zero", empty)], True))
        ode_full = ode.copy()
        ode_full[:6, 0] = full_rhs(law["tau_u"], law["tau_r"]).xreplace(sub)
        out.append((f"ode_full_{mode}", f"Closed loop ({label}) on the full model (1), DAE form.",
                    [("t", sp.Matrix([t])), ("x", x_cl), ("z", empty),
                     ("p", sp.Matrix(list(p) + list(env_full) + cmd)), ("u", empty)],
                    [("ode", ode_full), ("alg", empty), ("quad", empty), ("zero", empty)], True))

        # diagnostics along the closed loop
        X2_true = model.rotation_l(plant_x[2]) * sp.Matrix([plant_x[3], plant_x[4]])
        tau_E_l = sp.Matrix([env[0], env[1]])
        errs = sp.Matrix([*law["X1e"], *law["X2e"], law["psi_e"], law["r_e"]])
        alphas = sp.Matrix([*law["alpha1"], law["alpha_psi"], law["alpha_r"]])
        V = lyapunov.V_all(S, law["X1e"], law["X2e"], law["psi_e"], law["r_e"])
        tau_tilde = sp.Matrix([tau_E_l[0] - tau_hat[0], tau_E_l[1] - tau_hat[1],
                               env[2] - tau_hat[2]])
        state_err = sp.Matrix([X2_true[0] - X2_used[0], X2_true[1] - X2_used[1],
                               plant_x[5] - r_used])
        diag_out = [("errors", errs), ("alphas", alphas), ("V", V), ("tau", ctrl_tau),
                    ("tau_hat", tau_hat), ("tau_tilde", tau_tilde),
                    ("state_tilde", state_err), ("sigma_args", args)]
        # cost (19)-(20), (72) with V = V_Sigma of (C6): derivative along the closed loop by
        # the chain rule dV/dt = (dV/dx_cl) ode through the closed-loop state, left to CasADi
        # AD in the emitted function (placeholder symbols, derive/casadi_emit.py); ell and W
        # are exact SymPy in terms of it. tests/test_cost.py proves W = -2 beta dV/dt with
        # SymPy's own derivative; tests/test_reference.py checks the emitted values.
        V_S = (V[3] + (tau_tilde.T * tau_tilde)[0] / 2).xreplace(sub)
        V_S_dot = casadi_emit.LieDerivative("V_Sigma_dot", V_S, x_cl, ode)
        V4 = V[3].xreplace(sub)
        V4_dot = casadi_emit.LieDerivative("V4_dot", V4, x_cl, ode)
        c = cost.cost_terms(S, sigma, law["X2e"].xreplace(sub), law["r_e"].xreplace(sub),
                            V_S, V_S_dot)
        out.append((f"cost_{mode}",
                    f"Cost integrand ({label}): V_Sigma (C6), its derivative along the closed "
                    "loop, l of (20), u*^T R u*, W = l + u*^T R u* of (72); see derive/cost.py.",
                    [("x", x_cl), ("p", p_dae)],
                    [("cost", sp.Matrix([V_S, V_S_dot, c["ell"], c["uRu"], c["W"], V4,
                                         V4_dot]))], False))
        out.append((f"diagnostics_{mode}",
                     f"Diagnostics ({label}): tracking errors (26), (52); alpha_1, alpha_psi, "
                     "alpha_r; V1..V4; controls; estimates and their errors.",
                     [("x", x_cl), ("p", p_dae)],
                     [(n, e.xreplace(sub)) for n, e in diag_out], False))
    return out


def _observer_rhs(S, sigma, mode, meas, xi, tau):
    """xi' of (24) (state feedback) or (69) (output feedback) for a given applied control tau,
    the same expressions as in the closed loop with tau* replaced by tau."""
    if mode == "sf":
        X2 = model.rotation_l(meas[2]) * sp.Matrix([meas[3], meas[4]])
        return observers.state_feedback(S, sigma, X2, meas[5], meas[2], tau[0], tau[1], xi)[1]
    X1 = sp.Matrix([meas[0], meas[1]])
    X2h = sp.Matrix([xi[2], xi[3]])
    _, X2h_dot, rh_dot, xiEl_dot, xir_dot, _ = observers.output_feedback(
        S, sigma, X1, meas[2], X2h, xi[5], tau[0], tau[1], sp.Matrix([xi[0], xi[1]]), xi[4])
    return sp.Matrix([xiEl_dot[0], xiEl_dot[1], X2h_dot[0], X2h_dot[1], xir_dot, rh_dot])


def _xi0(S, sigma, mode, meas, xi, args):
    cen = _centre(S, sigma, args, [xi[0], xi[1], xi[2] if mode == "sf" else xi[4]])
    if mode == "sf":
        return sp.Matrix(cen)
    return sp.Matrix([cen[0], cen[1], xi[2], xi[3], cen[2], xi[5]])
