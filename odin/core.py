"""Closed-loop simulation over whole segments, by CVODES or an integrator in C (dop853,
rodas, adams, bdf).

The closed loop (plant (7) with the true constant loads, reference model (9), tau_ud
prefilter, observers, controller) is the generated function ode_<feedback>, compiled with its
exact Jacobian. The reference inputs are piecewise constant (tau_rd steps, tau_ud command
steps), so the run is cut at every switch and the integrator restarts there. Which integrator
runs is solver.integrator (odin.integrate: 'auto' is dop853 for output feedback, CVODES for
the stiff state-feedback loop); Result.stats['integrator'] records the one that ran.
"""
from __future__ import annotations

import dataclasses
import math
import os
import threading

import casadi as ca
import numpy as np

from . import errors, integrate, loader, params

# the plant's states, in the order of its x (eta earth-fixed, nu body-fixed)
PLANT_STATES = ("x", "y", "psi", "u", "v", "r")


class SimulationError(errors.RunError):
    """The integrator failed. ``result`` holds every sample computed before the failure."""

    def __init__(self, message, result):
        super().__init__(message)
        self.result = result


@dataclasses.dataclass
class Result:
    """A simulated run, continuous (odin.core) or sampled-data (odin.sampled).

    t: output sample times (s). x: the closed-loop state at each (columns named by
    ``state_names``, the order of ode_<feedback>'s x). diag: each diagnostics output (and
    ``cost``) as an array of shape (len(t), n), element names in ``diag_names``. complete:
    False when the integrator stopped early (see SimulationError). stats: what ran (integrator,
    steps, evaluations; sampled runs add sample_time, substeps, samples, and with departures
    the groups in force and the time at each actuator limit).

    The controls and the loads, (len(t), 2) in N and N m, or (len(t), 3) in N, N, N m:
    loads: the true tau_E of (7) the plant feels at each sample.
    tau_cmd: the controller's command tau_k at each sample (sampled-data runs; None for the
        continuous loop, whose control is diag['tau']). The last row is NaN (no period follows).
    tau_held: the actuator output held over the period from each sample: the command after
        one period of delay ([controller] delay), saturation and rate limits ([actuators]).
    plant_input: the control the plant received at each sample: tau_held, or with a thruster
        lag the lag's state.
    meas_errors: the sensor errors added to the measurement at each sample, (len(t), 6) in the
        order of PLANT_STATES (zero without [sensors]; None for the continuous loop).
    at_limit: (len(t), 2) booleans, whether the surge and the yaw actuator were at a limit
        (saturation or rate) in the period from each sample (sampled runs with [actuators] or
        another departure active; else None)."""
    scenario: params.Scenario
    t: np.ndarray
    x: np.ndarray
    state_names: list
    diag: dict
    diag_names: dict
    complete: bool = True
    stats: dict = dataclasses.field(default_factory=dict)
    loads: np.ndarray | None = None
    tau_cmd: np.ndarray | None = None
    tau_held: np.ndarray | None = None
    plant_input: np.ndarray | None = None
    meas_errors: np.ndarray | None = None
    at_limit: np.ndarray | None = None

    def state(self, name):
        """The samples of state ``name`` (one of state_names)."""
        if name not in self.state_names:
            raise errors.InputError(f"Result.state({name!r}): no such state; the states are "
                                    f"{', '.join(self.state_names)}")
        return self.x[:, self.state_names.index(name)]

    def series(self, output, element):
        """The samples of ``element`` of diagnostics output ``output`` (diag_names)."""
        if output not in self.diag_names:
            raise errors.InputError(f"Result.series({output!r}, ...): no such output; the "
                                    f"outputs are {', '.join(self.diag_names)}")
        if element not in self.diag_names[output]:
            raise errors.InputError(f"Result.series({output!r}, {element!r}): no such "
                                    f"element; {output} has "
                                    f"{', '.join(self.diag_names[output])}")
        return self.diag[output][:, self.diag_names[output].index(element)]


_NAMED = {}


def named_values(scenario):
    """scenario.named_values(), a copy, computed once per scenario object (it walks every
    dataclass: a tenth of a millisecond, called a few times per run)."""
    hit = _NAMED.get(id(scenario))
    if hit is None or hit[0] is not scenario:
        if len(_NAMED) > 256:
            _NAMED.clear()
        hit = _NAMED[id(scenario)] = (scenario, scenario.named_values())
    return dict(hit[1])


def parameter_vector(lib, fname, scenario, tau_ud_cmd, tau_rd):
    """The DAE parameter vector p of ode_<mode>, filled by element name."""
    values = named_values(scenario)
    values.update(tau_ud_cmd=tau_ud_cmd, omega_ud=scenario.reference.omega_ud, tau_rd=tau_rd)
    names = lib.names(fname, "inputs", "p")
    missing = [n for n in names if n not in values]
    if missing:
        raise KeyError(f"scenario provides no value for {missing} of {fname}")
    return np.array([float(values[n]) for n in names])


def segments(scenario):
    """(t0, t1, tau_ud_cmd, tau_rd) for each interval of constant reference inputs."""
    ref, T = scenario.reference, scenario.solver.t_final
    events = {0.0, T}
    events.update(t for t, _ in ref.tau_rd_steps if 0 < t < T)
    events.update(t for t, _ in ref.tau_ud_steps if 0 < t < T)
    times = sorted(events)

    def value_at(steps, t, default):   # the last step at or before each t (steps sorted)
        if not steps:
            return [default] * len(t)
        at = np.array([ts for ts, _ in steps])
        vals = [default] + [val for _, val in steps]
        return [vals[i] for i in np.searchsorted(at, t, side="right")]

    starts = times[:-1]
    return list(zip(starts, times[1:], value_at(ref.tau_ud_steps, starts, ref.tau_ud0),
                    value_at(ref.tau_rd_steps, starts, 0.0)))


def output_grid(scenario):
    """Output times: multiples of dt up to t_final, plus every switch time and t_final."""
    so = scenario.solver
    n = int(math.floor(so.t_final / so.dt + 1e-9))
    grid = np.round(np.arange(n + 1) * so.dt, 12)
    switches = np.array([a for a, _, _, _ in segments(scenario)] + [so.t_final])
    # a multiple of dt closer to a switch than the time resolution is the switch's sample
    k = np.searchsorted(switches, grid)
    near = np.minimum(np.abs(grid - switches[np.minimum(k, len(switches) - 1)]),
                      np.abs(grid - switches[np.maximum(k - 1, 0)]))
    keep = grid[(near == 0) | (near >= params.TIME_RESOLUTION)]
    return np.union1d(keep, switches)     # sorted, each time once


def initial_state(lib, scenario):
    """Closed-loop state at t = 0 in the order of ode_<mode>'s x."""
    return initial_states(lib, [scenario])[0]


def initial_states(lib, scenarios):
    """initial_state of each scenario (one row each; scenarios of one feedback): the
    observers' centres of all of them in one call of the generated function (one column
    each: the numbers of one call per scenario, a tenth of the time)."""
    if not scenarios:
        return np.zeros((0, 0))
    mode = scenarios[0].solver.feedback
    sfx = params.SUFFIX[mode]
    names = lib.names(f"ode_{sfx}", "inputs", "x")
    obs_names = lib.names(f"controller_{sfx}", "inputs", "xi")
    values, centre = [], []
    for scenario in scenarios:
        if scenario.solver.feedback != mode:
            raise ValueError("initial_states: the scenarios differ in solver.feedback")
        i, ref = scenario.initial, scenario.reference
        plant = dict(zip(("x", "y", "psi", "u", "v", "r"), (*i.eta0, *i.nu0)))
        refs = dict(zip(("x_d", "y_d", "psi_d", "u_d", "v_d", "r_d"),
                        (*ref.eta_d0, *ref.nu_d0)))
        tau_ud = {"tau_ud": ref.tau_ud0, "dtau_ud": 0.0, "ddtau_ud": 0.0}
        xi = {n: 0.0 for n in obs_names}
        if mode == "output":
            xi.update(Xhat21=i.Xhat2_0[0], Xhat22=i.Xhat2_0[1], r_hat=i.r_hat0)
        values.append({**plant, **refs, **tau_ud, **xi})
        if i.observer_init == "centre":
            centre.append((len(values) - 1, plant, xi))
    if centre:
        fname = f"observer_centre_{sfx}"
        meas_names = lib.names(fname, "inputs", "meas")
        p_names = lib.names(fname, "inputs", "p")
        xi0 = np.array(lib.function(fname)(
            np.array([[plant[n] for n in meas_names] for _, plant, _ in centre], float).T,
            np.array([[xi[n] for n in obs_names] for _, _, xi in centre], float).T,
            np.array([[nv[n] for n in p_names]
                      for nv in (named_values(scenarios[k]) for k, _, _ in centre)], float).T))
        for j, (k, _, _) in enumerate(centre):
            values[k].update(zip(obs_names, xi0[:, j]))
    return np.array([[float(v[n]) for n in names] for v in values])


_INTEGRATORS = threading.local()   # .cache: each thread's integrators (segment_integrator)


def segment_integrator(lib, fname, t0, tout, opts):
    """CVODES over one segment, built once per (library, function, times, options) and
    thread: building costs about as much as a 60-s run, so repeated runs reuse it; a CasADi
    integrator holds its memory, so two threads calling one at once corrupt each other (a
    crash, or wrong states without an error), and each thread gets its own."""
    key = (str(lib.path), lib.backend, lib.saturation, fname, float(t0), tuple(tout),
           tuple(sorted(opts.items())))
    cache = getattr(_INTEGRATORS, "cache", None)
    if cache is None:
        cache = _INTEGRATORS.cache = {}
    integ = cache.get(key)
    if integ is None:
        if len(cache) > 64:
            cache.clear()
        integ = cache[key] = ca.integrator(f"seg_{fname}", "cvodes", lib.function(fname), t0,
                                           list(tout), opts)
    return integ


def simulate(scenario: params.Scenario, lib: loader.Library = None, validate=True) -> Result:
    """Integrate the closed loop of ``scenario`` and evaluate its diagnostics at every sample.
    Ctrl-C raises KeyboardInterrupt (never a SimulationError, never a salvage run)."""
    with errors.watching_sigint():
        return _simulate(scenario, lib, validate)


def _simulate(scenario, lib, validate):
    if validate:
        params.validate(scenario)
    so = scenario.solver
    lib = loader.library_for(so.saturation, lib)
    fname = ("ode_" if so.plant == "reduced" else "ode_full_") + params.SUFFIX[so.feedback]
    grid = output_grid(scenario)
    x = initial_state(lib, scenario)
    which = integrate.choose(so.feedback, so.integrator, lib.backend)
    if which == "dop853":
        ts, xs, stats, failure = _run_dop853(lib, fname, scenario, grid, x,
                                             detect_stiff=so.integrator == "auto")
        if failure is not None and so.integrator == "auto":
            # auto: the stiffness test fired (or dop853 stopped otherwise): CVODES runs it
            fallback = f"dop853 stopped at t = {failure[0]:g} s: {failure[3]}"
            first = (ts, xs)
        else:
            stats["integrator"] = "dop853"
            return _done(lib, scenario, ts, xs, stats, failure, "dop853")
    elif which == "rodas":
        ts, xs, stats, failure = _run_rodas(lib, fname, scenario, grid, x)
        stats["integrator"] = "rodas"
        return _done(lib, scenario, ts, xs, stats, failure, "rodas")
    elif which == "adams":
        ts, xs, stats, failure = _run_adams(lib, fname, scenario, grid, x)
        stats["integrator"] = "adams"
        return _done(lib, scenario, ts, xs, stats, failure, "adams")
    elif which == "bdf":
        ts, xs, stats, failure = _run_bdf(lib, fname, scenario, grid, x)
        stats["integrator"] = "bdf"
        return _done(lib, scenario, ts, xs, stats, failure, "bdf")
    else:
        fallback = None
    ts, xs, stats, failure = _run_cvodes(lib, fname, scenario, grid, x)
    stats["integrator"] = "cvodes"
    if fallback:
        stats["fallback"] = fallback
        if failure is not None and len(first[0]) > len(ts):
            # both stopped: the error keeps the samples of the one that got further
            ts, xs = first
            stats["samples_from"] = "dop853"
    # a failure names both attempts: CVODES ran because dop853 had stopped
    return _done(lib, scenario, ts, xs, stats, failure,
                 f"CVODES (run because {fallback})" if fallback else "CVODES")


def _run_dop853(lib, fname, scenario, grid, x, detect_stiff):
    """dop853 over every segment in one C call (odin.integrate.Dop853)."""
    return _run_in_c(lib, fname, scenario, grid, x,
                     lambda *a: integrate.dop853(lib, fname).run(*a, detect_stiff,
                                                                  with_initial=True))


def _run_rodas(lib, fname, scenario, grid, x):
    """RODAS on the exact Jacobian over every segment in one C call (odin.integrate.Rodas)."""
    return _run_in_c(lib, fname, scenario, grid, x,
                     lambda *a: integrate.rodas(lib, fname).run(*a, with_initial=True))


def _run_adams(lib, fname, scenario, grid, x):
    """Shampine and Gordon's Adams PECE over every segment in one C call
    (odin.integrate.Adams)."""
    return _run_in_c(lib, fname, scenario, grid, x,
                     lambda *a: integrate.adams(lib, fname).run(*a, with_initial=True))


def _run_bdf(lib, fname, scenario, grid, x):
    """SciPy's BDF in C on the exact Jacobian over every segment in one C call
    (odin.integrate.Bdf)."""
    return _run_in_c(lib, fname, scenario, grid, x,
                     lambda *a: integrate.bdf(lib, fname).run(*a, with_initial=True))


def _run_in_c(lib, fname, scenario, grid, x, run):
    """A C integrator over every segment in one call: ``run(x, tseg, P, tout, rtol, atol,
    max_steps)`` returns (samples, final state, statistics, code) as integrate.Dop853.run;
    here (times, states, stats, failure) as _run_cvodes gives them."""
    so = scenario.solver
    segs = segments(scenario)
    tseg = [segs[0][0]] + [b for _, b, _, _ in segs]
    P = np.array([parameter_vector(lib, fname, scenario, cmd, tau_rd)
                  for _, _, cmd, tau_rd in segs])
    try:
        xs, xf, st, code = run(x, tseg, P, grid[1:], so.rtol, so.atol, so.max_num_steps)
    except integrate.RunInterrupted as e:        # Ctrl-C: the samples before it kept
        raise interrupted(lib, scenario, grid[:e.rows], e.samples[:e.rows]) from None
    k = st["outputs"]
    ts, xs = grid[:k + 1], xs[:k + 1]
    stats = {key: st.get(key, 0)      # dop853 evaluates no Jacobian
             for key in ("steps", "rejected_steps", "rhs_evals", "jac_evals")}
    stats["segments"] = int(np.searchsorted(tseg[1:], ts[-1], side="left")) + (code == 0)
    failure = None
    if code:
        t1 = next((b for _, b, _, _ in segs if b > float(ts[-1])), tseg[-1])
        failure = (float(ts[-1]), t1, xs[-1],
                   integrate.IntegratorError(integrate.CODES.get(code, str(code)), code, k))
    return ts, xs, stats, failure


def _run_cvodes(lib, fname, scenario, grid, x):
    """CVODES segment by segment; a failing segment is retried sample by sample."""
    so = scenario.solver
    F = lib.function(fname)
    opts = {"abstol": so.atol, "reltol": so.rtol, "max_num_steps": so.max_num_steps}
    ts, xs = [0.0], [x]
    stats = {"steps": 0, "rhs_evals": 0, "jac_evals": 0, "segments": 0}
    failure = None
    try:
        for t0, t1, cmd, tau_rd in segments(scenario):
            p = parameter_vector(lib, fname, scenario, cmd, tau_rd)
            tout = grid[(grid > t0 + 1e-12) & (grid <= t1 + 1e-12)]
            integ = segment_integrator(lib, fname, t0, tout.tolist(), opts)
            try:
                xf = np.array(integ(x0=x, p=p)["xf"]).T
            except RuntimeError as e:
                errors.reraise_if_interrupted(e)   # Ctrl-C, not an integrator failure
                # salvage the segment sample by sample up to where CVODES gives up
                t_prev, x_prev, err = t0, x, e
                for tk in tout:
                    try:
                        one = ca.integrator("salvage", "cvodes", F, t_prev, [float(tk)], opts)
                        x_prev = np.array(one(x0=x_prev, p=p)["xf"]).ravel()
                    except RuntimeError as e_one:
                        errors.reraise_if_interrupted(e_one)
                        err = e_one
                        break
                    ts.append(float(tk))
                    xs.append(x_prev)
                    t_prev = float(tk)
                else:   # sample by sample it went through: carry on
                    x = x_prev
                    stats["segments"] += 1
                    continue
                failure = (t_prev, t1, x_prev, err)
                break
            st = integ.stats()
            stats["steps"] += int(st.get("nsteps", 0))
            stats["rhs_evals"] += int(st.get("nfevals", 0))
            stats["jac_evals"] += int(st.get("n_call_jacF", 0))
            stats["segments"] += 1
            ts.extend(tout.tolist())
            xs.extend(xf)
            x = xf[-1]
            if not np.all(np.isfinite(x)):
                failure = (t0, t1, x, RuntimeError("non-finite state"))
                break
    except KeyboardInterrupt:     # Ctrl-C: the samples of the segments finished kept
        n = min(len(ts), len(xs))
        raise interrupted(lib, scenario, ts[:n], xs[:n]) from None
    return ts, xs, stats, failure


class InterruptedRun(errors.Interrupted):
    """Ctrl-C stopped a run: ``result`` holds the samples computed before it (its
    ``complete`` False). A KeyboardInterrupt, as every interrupt of a run."""

    def __init__(self, kept, result):
        super().__init__(kept)
        self.result = result


def interrupted(lib, scenario, t, x, stats=None):
    """The InterruptedRun of a run stopped after the samples (t, x) of its closed-loop state
    (t[0] = 0, its initial state): their Result, diagnostics and cost evaluated (``stats``:
    the integrator's, when it finished)."""
    t = np.asarray(t, float)
    result = evaluate(lib, scenario, t, np.asarray(x, float),
                      *segment_parameters(lib, scenario, t), stats or {}, False)
    return InterruptedRun(f"interrupted at t = {t[-1]:g} s; the samples before are kept in "
                          "this error's result", result)


def failure(what, where, names, state, err, result, advice):
    """The SimulationError of a failed run, one message for every loop: what failed, where
    (time and interval), from which state, the integrator's last line, what is kept, what to
    try. ``result`` holds the samples computed before the failure."""
    values = ", ".join(f"{n}={v:.6g}" for n, v in zip(names, state))
    last = str(err).splitlines()[-1].rstrip(".")     # CasADi's ends with a full stop
    return SimulationError(
        f"{what} failed {where} from the state {values}: {last}. "
        f"Samples up to t = {result.t[-1]:g} s are kept in this error's result."
        + (f" {advice}" if advice else ""), result)


def _done(lib, scenario, ts, xs, stats, failed, who):
    t = np.asarray(ts, float)
    try:
        result = evaluate(lib, scenario, t, np.asarray(xs, float),
                          *segment_parameters(lib, scenario, t), stats, failed is None)
    except BaseException as e:
        # Ctrl-C during the diagnostics; inside CasADi's Python layer (the serialized
        # backend) it arrives as another error: every sample is computed, keep them
        if not errors.is_interrupt(e):
            raise
        raise interrupted(lib, scenario, ts, xs, stats) from None
    if failed is not None:
        t0, t1, xstart, err = failed
        raise failure(who, f"after t = {t0:g} s, within the segment ending at {t1:g} s",
                      result.state_names, xstart, err, result,
                      "Try looser tolerances (--rtol/--atol) or a larger max_num_steps, or "
                      "check the gains.")
    return result


def constant_loads(scenario, n):
    """The true loads (tau_Eu N, tau_Ev N, tau_Er N m) of a scenario at n samples."""
    L = scenario.true_loads()
    return np.tile([L.tau_Eu, L.tau_Ev, L.tau_Er], (n, 1))


def evaluate(lib, scenario, t, x, pvec, which, stats, complete):
    """The Result of a run from its closed-loop states ``x`` at the times ``t``: the
    diagnostics and the cost at every sample, sample k with the parameter vector
    ``pvec[which[k]]`` of ode_<feedback> (the reference commands in force there). Every loop,
    continuous or sampled, builds its Result here."""
    mode = scenario.solver.feedback
    D = lib.function(f"diagnostics_{params.SUFFIX[mode]}")
    fname = f"ode_{params.SUFFIX[mode]}"
    pvec, which = np.asarray(pvec, float), np.asarray(which)
    names = [n for n, _ in lib.entry["functions"][f"diagnostics_{params.SUFFIX[mode]}"]["outputs"]]
    if lib.backend == "compiled" and integrate.available():
        # the compiled functions called from C at every sample with its parameter vector
        diag = integrate.at_samples(lib, D.name())(x, pvec, which)
        cost = integrate.at_samples(lib, f"cost_{params.SUFFIX[mode]}")
        diag["cost"] = cost(x, pvec, which)["cost"]
    else:
        P = pvec[which]
        out = _mapped(D, len(t))(x.T, P.T)
        diag = {n: np.array(o).T for n, o in zip(names, out if isinstance(out, (list, tuple))
                                                  else [out])}
        cost = _mapped(lib.function(f"cost_{params.SUFFIX[mode]}"), len(t))
        diag["cost"] = np.array(cost(x.T, P.T)).T
    diag_names = {n: lib.names(f"diagnostics_{params.SUFFIX[mode]}", "outputs", n) for n in names}
    diag_names["cost"] = lib.names(f"cost_{params.SUFFIX[mode]}", "outputs", "cost")
    return Result(scenario, t, x, lib.names(fname, "inputs", "x"), diag, diag_names,
                  complete, stats, loads=constant_loads(scenario, len(t)))


def segment_parameters(lib, scenario, t):
    """(pvec, which): the parameter vector of ode_<feedback> of each segment of constant
    reference commands, and the segment of each time of ``t`` (a sample at a switch time closes
    the segment before it; the diagnostics read tau_rd from p)."""
    segs = segments(scenario)
    fname = f"ode_{params.SUFFIX[scenario.solver.feedback]}"
    pvec = [parameter_vector(lib, fname, scenario, cmd, tau_rd)
            for _, _, cmd, tau_rd in segs]
    which = np.searchsorted([b for _, b, _, _ in segs], t, side="left")
    return np.array(pvec), np.minimum(which, len(segs) - 1)


_MAPS = {}


def _mapped(G, n):
    """G.map(n) over threads, built once per (function, n): building costs milliseconds."""
    key = (id(G), n)
    if key not in _MAPS:
        if len(_MAPS) > 64:
            _MAPS.clear()
        _MAPS[key] = (G, G.map(n, "thread", min(n, os.cpu_count() or 1)))
    return _MAPS[key][1]
