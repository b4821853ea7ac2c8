"""Linear models for python-control, from the generated exact Jacobians.

error_dynamics(s): the closed loop linearized about the straight-line reference (the
equilibrium of the error dynamics odin.gains check examines),
    d(dx)/dt = A dx + B d(tau_E),   d(X1e) = C dx,
with dx the closed-loop state without the reference model and prefilter states (they evolve
on their own, so the remaining block carries every other eigenvalue), inputs the true loads
tau_Eu, tau_Ev (N), tau_Er (N m) and outputs the position errors X1e1, X1e2 (m).

plant(s, u0): model (7) linearized about a steady straight motion (surge u0 m/s along the
heading psi0, no load, tau_u = d_l u0): inputs tau_u (N), tau_r (N m), outputs the six states.

sampled_error_map(s): the sampled-data loop of odin.sampled over one period, linearized
about the same reference (a discrete-time control.StateSpace, dt = Ts).
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from . import core, departures, errors, gains, loader, lyapunov, params, sampled


def _control():
    try:
        import control
    except ImportError:
        raise ImportError("odin.linear needs python-control (the 'control' extra): "
                          + errors.install_extra("control")) from None
    return control


def _line_point(lib, s):
    L = s.true_loads()
    th = np.array([[L.tau_Eu, L.tau_Ev, L.tau_Er]])
    X, P = lyapunov.error_states(lib, s, np.zeros((1, 6)), th, "line", s.solver.feedback)
    return X[0], P[0]


def error_dynamics(s: params.Scenario = None, lib: loader.Library = None):
    """control.StateSpace of the error dynamics about the straight-line reference: inputs the
    loads (tau_Eu, tau_Ev, tau_Er), outputs (X1e1, X1e2); see the module docstring."""
    # the numbers a linearization needs (as odin.gains' analyses): not (47) or the run's caps
    s = params.validate_numbers(params.fast() if s is None else s)
    control = _control()
    lib = loader.library_for(s.solver.saturation, lib)
    mode = s.solver.feedback
    F = lib.function(f"ode_{params.SUFFIX[mode]}")
    names = lib.names(f"ode_{params.SUFFIX[mode]}", "inputs", "x")
    pn = lib.names(f"ode_{params.SUFFIX[mode]}", "inputs", "p")
    idx = [i for i, n in enumerate(names) if n not in gains.REFERENCE_STATES]
    ienv = [pn.index(n) for n in ("tau_Eu", "tau_Ev", "tau_Er")]
    x0, p0 = _line_point(lib, s)
    xs, ps = ca.MX.sym("x", len(names)), ca.MX.sym("p", len(pn))
    ode = F(0, xs, ca.MX(0, 1), ps, ca.MX(0, 1))[0]
    jac = ca.Function("AB", [xs, ps], [ca.jacobian(ode, xs), ca.jacobian(ode, ps)])
    Ax, Ap = (np.array(m) for m in jac(x0, p0))
    A = Ax[np.ix_(idx, idx)]
    B = Ap[np.ix_(idx, ienv)]
    # X1e = (x - x_d, y - y_d): the position rows of the selected states
    C = np.zeros((2, len(idx)))
    C[0, idx.index(names.index("x"))] = 1.0
    C[1, idx.index(names.index("y"))] = 1.0
    return control.ss(A, B, C, np.zeros((2, 3)), states=[names[i] for i in idx],
                      inputs=["tau_Eu", "tau_Ev", "tau_Er"], outputs=["X1e1", "X1e2"],
                      name=f"odin_error_{mode}")


def plant(s: params.Scenario = None, u0: float = None, psi0: float = 0.0,
          lib: loader.Library = None):
    """control.StateSpace of model (7) about the steady motion u = u0 (default: the surge
    speed tau_ud/d_l the Section 6 reference settles at), v = r = 0, heading psi0, no load,
    through the compiled plant's generated Jacobian."""
    s = params.validate_numbers(params.paper() if s is None else s)
    for name, v in (("u0", u0), ("psi0", psi0)):
        if v is not None and not (params.is_real(v) and math.isfinite(v)):
            raise params.ParameterError(f"linear.plant: {name} must be a finite number "
                                        f"(m/s for u0, rad for psi0): got {v!r}")
    control = _control()
    lib = loader.library_for(s.solver.saturation, lib)
    f = lib.function("plant")
    u0 = s.reference.tau_ud0 / s.vehicle.d_l if u0 is None else float(u0)
    psi0 = float(psi0)
    x0 = np.array([0.0, 0.0, psi0, u0, 0.0, 0.0])
    tau0 = np.array([s.vehicle.d_l * u0, 0.0])
    vals = s.named_values()
    p = np.array([vals[n] for n in lib.names("plant", "inputs", "p")])
    J = f.jacobian()   # jac_plant, generated with the plant
    out = J(x0, tau0, p, np.zeros(3), f(x0, tau0, p, np.zeros(3)))
    A, B = np.array(out[0]), np.array(out[1])
    xn = lib.names("plant", "inputs", "x")
    return control.ss(A, B, np.eye(6), np.zeros((6, 2)), states=xn,
                      inputs=["tau_u", "tau_r"], outputs=xn, name="odin_plant")


def sampled_error_map(s: params.Scenario, lib: loader.Library = None):
    """Discrete control.StateSpace (dt = Ts): the sampled-data loop's map over one period,
    linearized about the straight-line reference, the same states as error_dynamics. The
    derivative goes through CVODES and the RK4 step, so the serialized functions are used
    (the compiled step carries no derivatives)."""
    params.validate_numbers(s)
    if s.controller.sample_time is None:
        raise params.ParameterError("linear.sampled_error_map needs a sampled-data loop: "
                                    "controller.sample_time is None (the continuous "
                                    "controller); give it one, e.g. s.replace(controller="
                                    "{'sample_time': 0.01})")
    params.check_controller(s.controller, s.solver.t_final)
    control = _control()
    lib = loader.library_for(s.solver.saturation, lib, "serialized")
    mode = s.solver.feedback
    names = lib.names(f"ode_{params.SUFFIX[mode]}", "inputs", "x")
    x0, p0 = _line_point(lib, s)
    _, order = sampled.initial_z(lib, s)
    plan = departures.plan(s, lib, [0.0])   # neutral: the nominal loop (no departures)
    F = sampled.period_function(lib, s, plan)
    vals = s.named_values()
    p = np.array([vals[n] for n in lib.names(f"step_{params.SUFFIX[mode]}", "inputs", "p")])
    pn = lib.names(f"ode_{params.SUFFIX[mode]}", "inputs", "p")
    cmd = p0[[pn.index(n) for n in ("tau_ud_cmd", "omega_ud", "tau_rd")]]
    z0 = np.array([x0[names.index(n)] for n in order])
    zs = ca.MX.sym("z", len(order))
    z1 = F(zs, cmd, p, plan.plant_p, plan.env[0], plan.env[0], plan.errors[0], 0.0)[0]
    Jz = ca.Function("Jz", [zs], [ca.jacobian(z1, zs)])
    M = np.array(Jz(z0))
    keep = [i for i, n in enumerate(order) if n not in gains.REFERENCE_STATES]
    A = M[np.ix_(keep, keep)]
    return control.ss(A, np.zeros((len(keep), 0)), np.zeros((0, len(keep))),
                      np.zeros((0, 0)), dt=s.controller.sample_time,
                      states=[order[i] for i in keep], name=f"odin_sampled_{mode}")
