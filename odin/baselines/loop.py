"""The sampled-data closed loop for a controller given as a callable.

The semantics are those of odin.sampled and odin.departures: at every sample t_k = k Ts the
controller reads the measurement of the plant at t_k (eta for output feedback, eta and nu for
state feedback, plus the [sensors] errors of odin.departures.sensor_errors at that sample) and
returns (tau_u, tau_r); the command goes through the [actuators] saturation and per-sample rate
limit (a_k = a_(k-1) + clip(sat(tau_k) - a_(k-1), +-rate Ts), a_(-1) = 0, as
odin.sampled.period_function) and is held over [t_k, t_k + Ts) while the project's own
plant integrator (odin.departures.plant_over_period: CVODES on the generated plant (7) or (1),
with the [model_error] plant parameters, the [sea] environment and the thruster lag) advances
the plant. No second plant model is written here.

The reference (x_d, y_d, psi_d, u_d, v_d, r_d) and the tau_ud prefilter are the paper's: the
generated substep function advanced with the same RK4 sub-steps as the paper's step function,
so every contender tracks exactly the trajectory the paper's controller tracks; it is computed
ahead (a contender with a horizon reads it beyond t_k).

Beside every contender runs a passive copy of the paper's observers (69) (or (24) for state
feedback), fed with the measurement and the contender's commanded control: it gives the loads
and velocity estimates NMPC uses, and the observer states the cost (72) is evaluated with.
"""
from __future__ import annotations

import dataclasses
import math
import time

import casadi as ca
import numpy as np

from .. import core, departures, errors, loader, params, sampled

# a run whose position error exceeds this is stopped as diverged (m)
DIVERGED = 1e4


@dataclasses.dataclass
class Context:
    """What a contender may know at start: the scenario (its nominal model, not the plant's
    [model_error]), the library, the sample times and the reference computed ahead."""
    scenario: params.Scenario
    lib: loader.Library
    Ts: float
    t: np.ndarray        #: sample times t_k, k = 0 .. K + extra (s)
    K: int               #: periods of the run
    ref: np.ndarray      #: (K + extra + 1, 6) reference state at t_k
    pre: np.ndarray      #: (K + extra + 1, 3) tau_ud, its first and second derivative
    cmd: np.ndarray      #: (K + extra + 1, 3) tau_ud_cmd, omega_ud, tau_rd in force at t_k
    p: np.ndarray        #: the step/plant parameter vector (nominal)
    mode: str            #: 'output' or 'state'
    meas_names: list     #: names of the measurement elements
    observer: "Observer" = None


@dataclasses.dataclass
class LoopResult:
    """A run: plant states at the samples, controls, the passive observer states, the
    controller's compute time per step (s) and, on failure, its message."""
    scenario: params.Scenario
    t: np.ndarray
    xp: np.ndarray          #: (n, 6) plant state x, y, psi, u, v, r at t_k
    tau_cmd: np.ndarray     #: (n, 2) commanded controls on [t_k, t_k+1) (last row NaN)
    tau_applied: np.ndarray  #: (n, 2) at the plant input after the limits (last row NaN)
    xi: np.ndarray          #: (n, nx) observer states (the contender's own, else passive)
    ref: np.ndarray
    pre: np.ndarray
    cmd: np.ndarray
    compute: np.ndarray     #: (n - 1,) wall time of each controller call (s)
    loads: np.ndarray       #: (n, 3) true tau_E at t_k
    time_at_limit_ur: np.ndarray   #: fraction of periods tau_u, tau_r at a saturation/rate limit
    failure: str = None
    #: an optimizing contender's solves that did not converge, and its solves in all (the
    #: contender's ``failures`` and ``iterations``; None for one that solves nothing)
    solver_failures: int = None
    solves: int = None

    @property
    def time_at_limit(self):
        """The larger of the two channels' fractions (odin.metrics.robustness' column)."""
        return float(self.time_at_limit_ur.max())

    @property
    def complete(self):
        return self.failure is None


def _substeps_function(lib, mode, n):
    """n RK4 sub-steps of the generated substep function folded into one MX function:
    (h, meas, tau, xi, ref, pre, cmd, p) -> (xi, ref, pre) after the period."""
    f = lib.function(f"substep_{params.SUFFIX[mode]}")
    args = [ca.MX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    h, meas, tau, xi, ref, pre, cmd, p = args
    for _ in range(n):
        xi, ref, pre = f(h, meas, tau, xi, ref, pre, cmd, p)
    return ca.Function(f"substeps{n}_{mode}", args, [xi, ref, pre])


def reference(lib, s, n_periods):
    """(ref, pre) at t_k for k = 0 .. n_periods: the paper's reference model (9) and tau_ud
    prefilter advanced by the generated substep function, controller.substeps RK4 sub-steps
    per period, as the paper's step function does (they do not depend on the measurement)."""
    mode, c = s.solver.feedback, s.controller
    F = _substeps_function(lib, mode, c.substeps)
    z0, order = sampled.initial_z(lib, s)
    val = dict(zip(order, z0))
    names = {a: lib.names(f"substep_{params.SUFFIX[mode]}", "inputs", a)
             for a in ("meas", "xi", "ref", "pre")}
    r0 = np.array([val[n] for n in names["ref"]])
    q0 = np.array([val[n] for n in names["pre"]])
    xi0 = np.array([val[n] for n in names["xi"]])
    meas = np.zeros(len(names["meas"]))
    t = np.arange(n_periods + 1) * c.sample_time
    cmd = sampled.commands(s, t)
    p = _p(lib, s)
    h = c.sample_time / c.substeps
    rs, qs, cs = (ca.MX.sym(n, F.sparsity_in(i)) for n, i in (("ref", 4), ("pre", 5),
                                                              ("cmd", 6)))
    G = ca.Function("refper", [rs, qs, cs], F(h, meas, [0.0, 0.0], xi0, rs, qs, cs, p)[1:])
    M = G.mapaccum("refrun", n_periods, [0, 1], [0, 1])
    R, Q = M(r0, q0, cmd[:-1].T)
    ref = np.vstack([r0, np.array(R).T])
    pre = np.vstack([q0, np.array(Q).T])
    return t, ref, pre, cmd


def _p(lib, s):
    values = s.named_values()
    step = f"step_{params.SUFFIX[s.solver.feedback]}"
    return np.array([values[n] for n in lib.names(step, "inputs", "p")])


class Observer:
    """The paper's observers (69) (output feedback) or (24) (state feedback) run passively:
    advanced over each period by the generated substep function with the measurement at t_k
    and the contender's command held, the same RK4 sub-steps as the paper's step."""

    def __init__(self, ctx: Context):
        s, lib, mode = ctx.scenario, ctx.lib, ctx.mode
        self.ctx = ctx
        self.F = _substeps_function(lib, mode, s.controller.substeps)
        self.h = ctx.Ts / s.controller.substeps
        z0, order = sampled.initial_z(lib, s)
        self.xi_names = lib.names(f"substep_{params.SUFFIX[mode]}", "inputs", "xi")
        val = dict(zip(order, z0))
        self.xi = np.array([val[n] for n in self.xi_names])
        self.D = lib.function(f"diagnostics_{params.SUFFIX[mode]}")
        self.x_names = lib.names(f"ode_{params.SUFFIX[mode]}", "inputs", "x")
        self.p_names = lib.names(f"diagnostics_{params.SUFFIX[mode]}", "inputs", "p")
        self._pbase = [s.named_values()[n] for n in self.p_names[:-3]]
        self._out = [n for n, _ in
                     lib.entry["functions"][f"diagnostics_{params.SUFFIX[mode]}"]["outputs"]]

    def estimates(self, k, meas):
        """(tau_hat (3), velocity estimate (u, v, r) body frame) at t_k from the observer
        state and the measurement at t_k."""
        ctx, mode = self.ctx, self.ctx.mode
        m = dict(zip(ctx.meas_names, meas))
        psi = m["psi"]
        if mode == "output":
            xi = dict(zip(self.xi_names, self.xi))
            X2 = np.array([xi["Xhat21"], xi["Xhat22"]])
            c, s_ = math.cos(psi), math.sin(psi)
            nu = np.array([c * X2[0] + s_ * X2[1], -s_ * X2[0] + c * X2[1], xi["r_hat"]])
        else:
            nu = np.array([m["u"], m["v"], m["r"]])
        val = {"x": m["x"], "y": m["y"], "psi": psi, "u": nu[0], "v": nu[1], "r": nu[2]}
        val.update(zip(("x_d", "y_d", "psi_d", "u_d", "v_d", "r_d"), ctx.ref[k]))
        val.update(zip(("tau_ud", "dtau_ud", "ddtau_ud"), ctx.pre[k]))
        val.update(zip(self.xi_names, self.xi))
        x = [val[n] for n in self.x_names]
        out = self.D(x, self._pbase + list(ctx.cmd[k]))
        tau_hat = np.array(out[self._out.index("tau_hat")]).ravel()
        return tau_hat, nu

    def advance(self, k, meas, tau):
        ctx = self.ctx
        self.xi = np.array(self.F(self.h, meas, tau, self.xi, ctx.ref[k], ctx.pre[k],
                                  ctx.cmd[k], ctx.p)[0]).ravel()


def context(s: params.Scenario, lib=None, extra_time=0.0):
    """The Context of a run of ``s`` (sampled: controller.sample_time set), with the
    reference computed ``extra_time`` s beyond t_final for a contender's horizon."""
    if s.controller.sample_time is None:
        raise params.ParameterError("the comparison runs the sampled-data loop: set "
                                    "controller.sample_time (--sample-time TS)")
    lib = loader.library_for(s.solver.saturation, lib)
    Ts = s.controller.sample_time
    K = len(sampled.sample_times(s)) - 1
    extra = int(math.ceil(extra_time / Ts - 1e-9))
    t, ref, pre, cmd = reference(lib, s, K + extra)
    mode = s.solver.feedback
    ctx = Context(s, lib, Ts, t, K, ref, pre, cmd, _p(lib, s), mode,
                  lib.names(f"step_{params.SUFFIX[mode]}", "inputs", "meas"))
    ctx.observer = Observer(ctx)
    return ctx


def check(s: params.Scenario, lib=None):
    """What the loop needs beyond params.validate, as odin.sampled.simulate checks it before
    a run (the same messages): controller.sample_time set, controller.substeps at most the
    generated step's maximum (beyond it the generated step returns NaN), and no delay.
    ParameterError naming the value."""
    c = s.controller
    if c.sample_time is None:
        raise params.ParameterError("the comparison runs the sampled-data loop: set "
                                    "controller.sample_time (--sample-time TS)")
    sampled.check_substeps(c, loader.library_for(s.solver.saturation, lib))
    if c.delay:
        raise params.ParameterError("the comparison loop takes controller.delay = 0")


def run(s: params.Scenario, contender, lib=None, validate=True) -> LoopResult:
    """The sampled-data loop of ``s`` with ``contender`` (an object with ``extra_time`` (s of
    reference it reads beyond t_k), ``start(ctx)`` and ``step(k, meas)`` -> (tau_u, tau_r));
    a contender with its own observer states exposes them as ``xi`` after each step; one that
    solves an optimization each step counts the solves that did not converge in ``failures``
    and lists its solves in ``iterations`` (NMPC), which the result keeps."""
    # every tuning evaluation and every run of odin compare passes here: an interrupt whose
    # KeyboardInterrupt CasADi swallowed stops the next run (odin.errors.interrupt_point)
    errors.interrupt_point()
    if validate:
        params.validate(s)
    # the full model runs through the serialized plant (the compiled plant_full has no
    # Jacobian; odin.departures does the same)
    lib = loader.library_for(s.solver.saturation, lib,
                              "serialized" if s.solver.plant == "full" else "auto")
    check(s, lib)
    ctx = context(s, lib, getattr(contender, "extra_time", 0.0))
    contender.start(ctx)
    act, Ts, K = s.actuators, ctx.Ts, ctx.K
    full = s.solver.plant == "full"
    lag = act.lag > 0
    integ = departures.plant_over_period(lib, s)
    pname = "plant_full" if full else "plant"
    pvals = departures.plant_values(s)
    pp = np.array([pvals[n] for n in lib.names(pname, "inputs", "p")])
    t = ctx.t[:K + 1]
    if full:
        E = departures.environment_knots(s, t)
    else:
        E = np.tile([pvals[n] for n in lib.names(pname, "inputs", "env")], (K + 1, 1))
    err = departures.sensor_errors(s, K + 1)
    i_meas = sampled.meas_indices(lib, ctx.mode)
    i0 = s.initial
    xp = np.array([*i0.eta0, *i0.nu0] + ([0.0, 0.0] if lag else []), dtype=float)
    nx = len(ctx.observer.xi)
    XP = np.full((K + 1, 6), np.nan)
    XI = np.full((K + 1, nx), np.nan)
    TC = np.full((K + 1, 2), np.nan)
    A = np.full((K + 1, 2), np.nan)
    CT = np.full(K, np.nan)
    lim = np.array([act.tau_u_max, act.tau_r_max])
    rlim = np.array([act.rate_u_max, act.rate_r_max]) * Ts
    rate = bool(np.isfinite(rlim).any())
    prev = np.zeros(2)
    at_limit = np.zeros(2)
    failure = None
    own = hasattr(contender, "xi")
    k = 0
    for k in range(K + 1):
        XP[k] = xp[:6]
        if not np.all(np.isfinite(xp)):
            failure = f"non-finite plant state at t = {t[k]:g} s"
            break
        if math.hypot(xp[0] - ctx.ref[k, 0], xp[1] - ctx.ref[k, 1]) > DIVERGED:
            failure = f"diverged: position error above {DIVERGED:g} m at t = {t[k]:g} s"
            break
        meas = np.array([xp[i] + err[k, i] for i in i_meas])
        XI[k] = contender.xi if own else ctx.observer.xi
        if k == K:
            break
        t0 = time.perf_counter()
        tau = np.asarray(contender.step(k, meas), dtype=float).ravel()
        CT[k] = time.perf_counter() - t0
        if tau.shape != (2,) or not np.all(np.isfinite(tau)):
            failure = f"the controller returned {tau!r} at t = {t[k]:g} s (not 2 finite numbers)"
            break
        ctx.observer.advance(k, meas, tau)
        sat = np.clip(tau, -lim, lim)
        a = prev + np.clip(sat - prev, -rlim, rlim) if rate else sat
        at = np.abs(tau) >= lim
        if rate:
            at |= np.abs(sat - prev) > rlim * (1 - 1e-12)
        at_limit = at_limit + at
        TC[k], A[k] = tau, a
        prev = a
        try:
            xp = np.array(integ(x0=xp, p=np.concatenate([a, pp, E[k], E[min(k + 1, K)],
                                                         [t[k]]]))["xf"]).ravel()
        except RuntimeError as e:
            errors.reraise_if_interrupted(e)   # CasADi's form of a Ctrl-C
            failure = f"the plant integrator failed in the period from t = {t[k]:g} s: " \
                      f"{str(e).splitlines()[-1]}"
            break
    n = k + 1
    loads = departures.true_loads(s, t[:n], E[:n])
    solves = getattr(contender, "iterations", None)
    return LoopResult(s, t[:n], XP[:n], TC[:n], A[:n], XI[:n], ctx.ref[:n], ctx.pre[:n],
                      ctx.cmd[:n], CT[:max(n - 1, 0)], loads, at_limit / max(n - 1, 1), failure,
                      getattr(contender, "failures", None),
                      None if solves is None else len(solves))


def closed_loop_state(lib, r: LoopResult):
    """The states of ode_<mode> at the samples (plant, reference, prefilter, observers): the
    input of the generated diagnostics and cost functions."""
    mode = r.scenario.solver.feedback
    names = lib.names(f"ode_{params.SUFFIX[mode]}", "inputs", "x")
    cols = {**dict(zip(core.PLANT_STATES, r.xp.T)),
            **dict(zip(("x_d", "y_d", "psi_d", "u_d", "v_d", "r_d"), r.ref.T)),
            **dict(zip(("tau_ud", "dtau_ud", "ddtau_ud"), r.pre.T)),
            **dict(zip(lib.names(f"substep_{params.SUFFIX[mode]}", "inputs", "xi"), r.xi.T))}
    return np.column_stack([cols[n] for n in names])


def diagnostics(lib, r: LoopResult) -> core.Result:
    """The generated diagnostics and cost (72) at the samples of ``r`` (odin.sampled's)."""
    x = closed_loop_state(lib, r)
    return core.evaluate(lib, r.scenario, r.t, x,
                         *sampled.command_parameters(lib, r.scenario, r.cmd), {}, r.complete)
