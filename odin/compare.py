"""Compare the paper's controller with what marine engineers use instead (docs/comparison.md).

Contenders (odin.baselines): the paper's design (its generated step function), a PID autopilot
with integral line-of-sight guidance (Fossen 2021), and NMPC in CasADi/IPOPT. All run in the
same sampled-data loop (odin.baselines.loop: the project's plant, sensors, actuator limits and
departures), are tuned by the same optimizer with the same budget on one training scenario,
then evaluated on scenarios of Section 6 (the line, then the circle from 12 s) from another
start, with departures the tuning never ran, the lawnmower survey of odin.mission
(cross-track error against its legs) and a Monte Carlo over far initial conditions. The
verdict between the paper's design and PID-LOS depends on the tuning budget
(docs/comparison.md).

    odin compare [--budget N] [-n N] [--scenarios A,B] [--contenders A,B] [--out DIR]

Writes comparison.csv (one row per contender and scenario), montecarlo.csv, tuned.json,
metadata.json and the figures comparison_errors.png, comparison_metrics.png into --out.
"""
from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
import warnings

import numpy as np

from . import cli, errors, loader, params
from .baselines import loop, nmpc, paper, pid_los

TS = 0.02             # s: the nominal controller sample time of the comparison
SUBSTEP = 0.001       # s: the paper's controller sub-steps (as odin.robustness)
TOL = 1e-8            # the plant's integration tolerances, rtol = atol
T_FINAL = 60.0        # s
TRANSIENT = 30.0      # s: metrics "after the transient" over [TRANSIENT, T_FINAL]
SETTLE = 0.1          # m: settling time = from when the position error stays below it
LOST = 1.0            # m: RMS position error over the last MC_TAIL s above it: not converged
MC_TAIL = 10.0        # s
MC_RADIUS = 50.0      # m
TAU_U_MAX, TAU_R_MAX = 2500.0, 100.0   # N, N m: the tuning's actuator limits (odin.gains tune)
TRAIN_ETA0 = (4.0, -6.0, -0.4)         # the training run's start (held out: Section 6's)
TRAIN_T = 30.0                          # s
BUDGET = 20           # closed-loop evaluations per contender in the tuning
# what the tuning minimizes on the training run (docs/comparison.md, Fair tuning): its ISE
# from the start, which the transient dominates (the default), or the ISE over the second
# half of a run twice as long, the steady state the scenario tables score
OBJECTIVES = {"transient": f"int_0^{TRAIN_T:g} |X1e|^2 dt of the {TRAIN_T:g}-s training run",
              "steady": f"int_{TRAIN_T:g}^{2 * TRAIN_T:g} |X1e|^2 dt of the training run "
                        f"continued to {2 * TRAIN_T:g} s, the scored steady state (with a "
                        "shorter --t-final, the second half of the run)"}
OBJECTIVE = "transient"
INFEASIBLE = 1e9      # the tuning objective of an inadmissible or failed run

# The work of a comparison, estimated before it starts (``work``, ``check``): wall time per
# controller period of the loop and per run (the reference computed ahead, the contender's
# set-up), measured on the project's 2-core machine at load average about 1 with the
# hand designs on the 30-s training run and 60-s runs at Ts = 20 ms (the full model with
# waves and Ts = 50 ms within 15 %): paper 0.40-0.51 ms per period, PID-LOS 0.26-0.36 ms,
# NMPC 3.5 ms (hand design) and 5.0 ms (the tuned weights of docs/comparison.md); a 10-period
# run 0.011 s, 0.009 s and 0.16 s. A heavily loaded machine took up to 3 times as long.
COST_PER_PERIOD = {"paper": 0.5e-3, "pid-los": 0.4e-3, "nmpc": 5e-3}   # s
COST_PER_RUN = {"paper": 0.01, "pid-los": 0.01, "nmpc": 0.15}          # s
MAX_WORK = 86_400.0   # s: a comparison estimated beyond a day of work is refused


def base(feedback="output", t_final=T_FINAL, Ts=TS, rtol=TOL, atol=TOL):
    """Section 6 with the fast preset's gains, sampled at Ts with 1-ms controller sub-steps,
    plant tolerances 1e-8 (the comparison's nominal scenario); validated (the sample time
    positive, finite and at most t_final, ...): ParameterError naming the value."""
    if not (params.is_real(Ts) and math.isfinite(Ts) and Ts > 0):
        raise params.ParameterError(f"compare.base: Ts must be a positive finite number of "
                                    f"seconds (controller.sample_time): got {Ts!r}")
    Ts = float(Ts)
    s = params.fast(feedback=feedback, t_final=t_final, rtol=rtol, atol=atol, dt=Ts)
    s = s.replace(controller={"sample_time": Ts, "substeps": substeps(Ts)})
    params.validate_numbers(s)
    params.check_controller(s.controller, s.solver.t_final)
    return s


def substeps(Ts):
    return max(1, int(math.ceil(Ts / SUBSTEP - 1e-9)))


# --- scenarios ------------------------------------------------------------------------------
# name -> (what it is, function(base scenario) -> scenario, controllers told the limits).
# A mission scenario's function returns (scenario, odin.mission.Plan): the base scenario with
# the mission's reference (9) inputs (odin.mission.apply), and the plan whose legs the
# cross-track error is measured against.

def _limits(b):
    return b.replace(actuators={"tau_u_max": 2000.0, "tau_r_max": 20.0})


def _ts50(b):
    return b.replace(controller={"sample_time": 0.05, "substeps": substeps(0.05)},
                     solver={"dt": 0.05})


def _outside(b):
    # every true load 25 % above the upper bound of (8): 351.6 N, 187.5 N, 22.5 N m
    hi = b.bounds.lo_hi()[1]
    return b.replace(loads={"tau_Eu": 1.25 * hi[0], "tau_Ev": 1.25 * hi[1],
                            "tau_Er": 1.25 * hi[2]})


def survey():
    """The shipped lawnmower survey (scenarios/survey.toml's [mission]): a 200 m x 100 m box,
    lines 20 m apart, acceptance radius 5 m, then a 30-s clockwise loiter of radius 20 m."""
    from . import mission
    return mission.lawnmower(x0=0.0, y0=0.0, length=200.0, width=100.0, spacing=20.0,
                             acceptance_radius=5.0, loiter_radius=20.0, loiter_direction=-1,
                             loiter_time=30.0, name="lawnmower 200 m x 100 m, 20 m spacing")


def _mission(depart, m=None):
    """A mission scenario: the departure ``depart`` on the base, then the mission's reference
    (the guidance at every controller sample) of m() (None: survey()): function(base) ->
    (scenario, plan)."""
    def make(b):
        from . import mission
        return mission.apply(depart(b), (m or survey)())
    return make


def scenario_of(name, b):
    """(scenario, mission plan or None) of SCENARIOS[name] on the base b."""
    if name not in SCENARIOS:
        raise params.ParameterError(f"compare: no scenario {name!r}; the scenarios are "
                                    f"{', '.join(SCENARIOS)}")
    out = SCENARIOS[name][1](b)
    return out if isinstance(out, tuple) else (out, None)


def _noise01(b):
    return b.replace(sensors={"sigma_x": 0.1, "sigma_y": 0.1, "sigma_psi": 0.01, "seed": 0})


SCENARIOS = {
    "nominal": ("Section 6, Ts = 20 ms", lambda b: b, False),
    "noise": ("position noise 0.1 m, heading 0.01 rad", _noise01, False),
    "ts50": ("Ts = 50 ms", _ts50, False),
    "limits": ("|tau_u| <= 2000 N, |tau_r| <= 20 N m", _limits, True),
    "loads_out": ("loads 25 % above the bounds (8)", _outside, False),
    "model+20": ("plant m, J, d_l, d_r +20 %", lambda b: b.replace(model_error={
        "m_RB": 1.2, "m_A": 1.2, "J": 1.2, "d_l": 1.2, "d_r": 1.2}), False),
    "model-20": ("plant m, J, d_l, d_r -20 %", lambda b: b.replace(model_error={
        "m_RB": 0.8, "m_A": 0.8, "J": 0.8, "d_l": 0.8, "d_r": 0.8}), False),
    "waves": ("full model (1), JONSWAP Hs = 2 m, Tp = 8 s", lambda b: b.replace(
        solver={"plant": "full"}, sea={"Hs": 2.0, "Tp": 8.0, "seed": 0}), False),
    # held out too: the tuning never sees a mission
    "lawnmower": ("lawnmower survey (scenarios/survey.toml's mission), Ts = 20 ms",
                  _mission(lambda b: b), False),
    "lawnmower_noise": ("lawnmower survey, position noise 0.1 m, heading 0.01 rad",
                        _mission(_noise01), False),
    "lawnmower_limits": ("lawnmower survey, |tau_u| <= 2500 N, |tau_r| <= 30 N m (the "
                         "shipped survey's)", _mission(lambda b: b.replace(
                             actuators={"tau_u_max": 2500.0, "tau_r_max": 30.0})), True),
}
MISSION_SCENARIOS = tuple(k for k in SCENARIOS if k.startswith("lawnmower"))


# --- contenders -----------------------------------------------------------------------------

@dataclasses.dataclass
class Spec:
    """A contender: its tunable parameters (name -> start value, all > 0, tuned in log
    space) and how to build it from them for a scenario (the controller and the scenario it
    runs in: the paper's gains are the scenario's)."""
    name: str
    start: dict
    make: callable   # (values dict, scenario, knows_limits) -> (controller, scenario)


def _paper(v, s, knows_limits):
    g = {"k11": v["k1"], "k12": v["k1"], "k21": v["k2"], "k22": v["k2"], "k3": v["k3"],
         "k4": v["k4"]}
    s = s.replace(gains=g)
    return paper.Paper(), s


def known_limits(s, knows_limits):
    """The limits a controller that can use them is given: the design limits (TAU_U_MAX,
    TAU_R_MAX) of the tuning, or the scenario's actuators where it says they are known."""
    if knows_limits:
        return (min(TAU_U_MAX, s.actuators.tau_u_max), min(TAU_R_MAX, s.actuators.tau_r_max))
    return (TAU_U_MAX, TAU_R_MAX)


def _pid(v, s, knows_limits):
    return pid_los.PIDLOS(pid_los.Gains(**v), limits=known_limits(s, knows_limits)), s


def _nmpc(v, s, knows_limits):
    return nmpc.NMPC(nmpc.Weights(**v), limits=known_limits(s, knows_limits)), s


_FG = params.FAST_GAINS
CONTENDERS = {
    "paper": Spec("paper", {"k1": _FG.k11, "k2": _FG.k21, "k3": _FG.k3, "k4": _FG.k4}, _paper),
    "pid-los": Spec("pid-los", {n: getattr(pid_los.Gains(), n) for n in pid_los.Gains.TUNED},
                    _pid),
    "nmpc": Spec("nmpc", {n: getattr(nmpc.Weights(), n) for n in nmpc.Weights.TUNED}, _nmpc),
}


def run_one(spec, values, s, knows_limits=False, lib=None):
    """(LoopResult, scenario run) of one contender; the paper's admissibility (47) and every
    parameter check raise ParameterError."""
    ctrl, s = spec.make(values, s, knows_limits)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", params.LoadOutsideBoundsWarning)
        params.validate(s)
    lib = loader.library_for(s.solver.saturation, lib,
                              "serialized" if s.solver.plant == "full" else "auto")
    return loop.run(s, ctrl, lib, validate=False), s, lib


# --- metrics --------------------------------------------------------------------------------

def errors_of(r):
    """Position error |(x, y) - (x_d, y_d)| (m) and heading error ssa(psi - psi_d) (rad)."""
    e = np.hypot(r.xp[:, 0] - r.ref[:, 0], r.xp[:, 1] - r.ref[:, 1])
    h = (r.xp[:, 2] - r.ref[:, 2] + math.pi) % (2 * math.pi) - math.pi
    return e, h


def end_time(T, Ts):
    """When a run of T s sampled at Ts s ends: its last whole controller period,
    floor(T / Ts) Ts, T itself when T is a whole number of periods (odin.sampled's
    sample_times: the sampled loop runs whole periods, and odin sim warns and ends there);
    T for a continuous run (Ts None)."""
    return T if Ts is None else params.whole_periods(T, Ts) * Ts


def finished(r, T):
    """The run completed and reached the end of its last whole controller period of the
    T s asked (end_time: T itself when T is a multiple of the sample time), to the time
    resolution of the samples."""
    end = end_time(T, r.scenario.controller.sample_time)
    return r.complete and r.t[-1] >= end - 1e-9 * max(1.0, T)


def failure(r, T):
    """Why a run did not finish, for a status or a log: 'failed: ' and the loop's reason, or
    where it stopped."""
    end = end_time(T, r.scenario.controller.sample_time)
    return "failed: " + (r.failure or f"stopped at t = {r.t[-1]:g} s of {end:.12g} s (the "
                                      f"last whole controller period of {T:g} s)")


def metrics(r, lib, s):
    """The comparison's columns for one run (docs/comparison.md)."""
    e, h = errors_of(r)
    Ts = s.controller.sample_time
    T = s.solver.t_final
    done = finished(r, T)
    late = r.t >= min(TRANSIENT, T / 2) - 1e-9
    settle = settling_time(r.t, e, SETTLE)
    a = r.tau_applied[:-1]
    out = dict(status="ok" if done else "failed",
               rms_position=_rms(e[late]), peak_position=_max(e[late]),
               rms_heading=_rms(h[late]), peak_heading=_max(np.abs(h[late])),
               settling_time=settle if done else math.nan,
               effort=float(np.sum(a ** 2) * Ts) if len(a) else math.nan,
               peak_tau_u=_max(np.abs(a[:, 0])), peak_tau_r=_max(np.abs(a[:, 1])),
               time_at_limit=r.time_at_limit,
               J_ell=math.nan, J_72=math.nan,
               compute_median_ms=float(np.median(r.compute) * 1e3) if len(r.compute) else
               math.nan,
               compute_max_ms=float(np.max(r.compute) * 1e3) if len(r.compute) else math.nan,
               compute_total_s=float(np.sum(r.compute)) if len(r.compute) else math.nan,
               compute_over_ts=float(np.mean(r.compute > Ts)) if len(r.compute) else math.nan,
               solver_failures=r.solver_failures, solves=r.solves)
    if len(r.t) > 1:
        d = loop.diagnostics(lib, r)
        ell, W = d.series("cost", "ell"), d.series("cost", "W")
        out["J_ell"] = float(np.trapezoid(ell, d.t))
        out["J_72"] = float(np.trapezoid(W, d.t))
    return out


def cross_track(t, x, y, plan):
    """(signed cross-track error (m), leg in force) at times t of the positions (x, y)
    against the mission's legs: the leg in force is the reference's (plan.leg on the
    guidance period [t_k, t_k+1) that holds t), the error the distance from that leg's line,
    positive to its left (the cross product of the leg's direction with the position from its
    start, over its length); NaN on the loiter after the last waypoint."""
    t, x, y = (np.asarray(a, dtype=float) for a in (t, x, y))
    k = np.clip(np.searchsorted(plan.t, t + 1e-9, side="right") - 1, 0, len(plan.leg) - 1)
    leg = np.asarray(plan.leg)[k]
    w = plan.waypoints
    on = leg < len(w) - 1
    out = np.full(len(t), np.nan)
    a, d = w[leg[on]], w[leg[on] + 1] - w[leg[on]]
    out[on] = (d[:, 0] * (y[on] - a[:, 1]) - d[:, 1] * (x[on] - a[:, 0])) / np.hypot(
        d[:, 0], d[:, 1])
    return out, leg


def mission_metrics(r, plan):
    """The mission columns of a run (LoopResult) against the plan's legs: cross-track RMS over
    every leg, RMS and peak |.| after the first leg (the initial transient over), and the
    acceptance circles the real vehicle entered (in order, each after the previous leg's
    reference reached its own); the reference's own cross-track RMS (it cuts the corners
    inside the acceptance circles), the same for every contender; and the RMS after the
    first leg of the vehicle's cross-track error minus the reference's, the part of the
    cross-track error that is the controller's."""
    e, leg = cross_track(r.t, r.xp[:, 0], r.xp[:, 1], plan)
    n = len(plan.waypoints) - 1
    after = (leg >= 1) & (leg < n)
    Ra = plan.settings["acceptance_radius"]
    reached, t_start = 0, 0.0
    for i in range(n):
        wx, wy = plan.waypoints[i + 1]
        d = np.hypot(r.xp[:, 0] - wx, r.xp[:, 1] - wy)
        reached += bool(np.any((d <= Ra) & (r.t >= t_start - 1e-9)))
        t_start = plan.t_reach[i] if i < len(plan.t_reach) else math.inf
    e_ref, _ = cross_track(r.t, r.ref[:, 0], r.ref[:, 1], plan)
    return dict(xtrack_rms=_rms(e[leg < n]), xtrack_rms_after_leg0=_rms(e[after]),
                xtrack_peak_after_leg0=_max(np.abs(e[after])), waypoints_reached=reached,
                xtrack_rms_reference=_rms(e_ref[leg < n]),
                xtrack_rms_vs_reference=_rms((e - e_ref)[after]))


def settling_time(t, e, tol):
    """The first sample time from which e stays below tol to the end (NaN: never)."""
    if len(t) == 0:
        return math.nan
    above = np.nonzero(np.asarray(e) >= tol)[0]
    if len(above) == 0:
        return float(t[0])
    return float(t[above[-1] + 1]) if above[-1] + 1 < len(e) else math.nan


def _rms(x):
    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else math.nan


def _max(x):
    return float(np.max(x)) if len(x) else math.nan


# --- tuning ---------------------------------------------------------------------------------

def training(b, objective=OBJECTIVE):
    """The one nominal training scenario: Section 6 from another start, TRAIN_T s (2 TRAIN_T
    for the 'steady' objective), at most the base's duration."""
    T = TRAIN_T if objective == "transient" else 2 * TRAIN_T
    return b.replace(initial={"eta0": TRAIN_ETA0}, solver={"t_final": min(T, b.solver.t_final)})


def objective(spec, values, s, objective=OBJECTIVE):
    """int |X1e|^2 dt over the training run (the 'steady' objective: over its second half),
    plus INFEASIBLE for an inadmissible or failed run and a penalty when the peak control
    exceeds (2500 N, 100 N m) (odin.gains tune's limits): (value, the run's metrics or
    None)."""
    value, r, _ = evaluate(spec, values, s, objective)
    return value, r


def evaluate(spec, values, s, objective=OBJECTIVE):
    """objective(), and why a run scored INFEASIBLE: (value, LoopResult or None, None or
    the reason: the parameter check refused the values, or the run failed)."""
    try:
        r, s, lib = run_one(spec, values, s)
    except (params.ParameterError, ValueError) as exc:
        return INFEASIBLE, None, f"refused: {exc}"
    e, _ = errors_of(r)
    if not finished(r, s.solver.t_final):
        return INFEASIBLE, None, failure(r, s.solver.t_final)
    Ts = s.controller.sample_time
    # the rectangle rule over the periods [t_k, t_k+1) (of the second half for 'steady')
    k = (r.t[:-1] >= s.solver.t_final / 2 - 1e-9) if objective == "steady" else slice(None)
    ise = float(np.sum(e[:-1][k] ** 2) * Ts)
    a = np.abs(r.tau_applied[:-1])
    over = max(0.0, a[:, 0].max() / TAU_U_MAX - 1) + max(0.0, a[:, 1].max() / TAU_R_MAX - 1)
    return ise * (1 + 100 * over), r, None


def tune(spec, s_train, budget, log=print, failures=None, objective=OBJECTIVE):
    """Nelder-Mead (SciPy) on the logarithms of the contender's parameters from its hand
    design, stopped after ``budget`` closed-loop evaluations: (best values, best objective,
    objective at the start, evaluations used). ``failures``, a list, receives the reason of
    every evaluation that scored INFEASIBLE (each is also logged)."""
    names = list(spec.start)
    x0 = np.log([spec.start[n] for n in names])
    history = []
    failures = [] if failures is None else failures

    def f(x):
        if len(history) >= budget:
            return INFEASIBLE
        v = dict(zip(names, np.exp(x)))
        val, _, why = evaluate(spec, v, s_train, objective)
        history.append((val, v))
        if why is not None:
            failures.append(why)
        log(f"  {spec.name} evaluation {len(history)}/{budget}: objective {val:.6g}"
            + (f" ({why})" if why else ""))
        return val

    if budget >= 1:
        from scipy.optimize import minimize
        # initial simplex: each parameter x 1.5 (log 0.405), the scale of a hand design's doubt
        simplex = np.vstack([x0] + [x0 + 0.405 * np.eye(len(x0))[i] for i in range(len(x0))])
        minimize(f, x0, method="Nelder-Mead",
                 options={"maxfev": budget, "initial_simplex": simplex, "xatol": 1e-3,
                          "fatol": 1e-9})
    if not history:
        return dict(spec.start), math.nan, math.nan, 0
    best = min(history, key=lambda hv: hv[0])
    return best[1], best[0], history[0][0], len(history)


# --- Monte Carlo over far initial conditions --------------------------------------------------

def far_starts(n, seed, radius=MC_RADIUS):
    """n initial (x, y, psi): uniform in a disc of ``radius`` m around the reference's start,
    heading uniform in [-pi, pi); velocities zero."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 2323]))
    rho = radius * np.sqrt(rng.uniform(0, 1, n))
    th = rng.uniform(0, 2 * math.pi, n)
    psi = rng.uniform(-math.pi, math.pi, n)
    return np.column_stack([rho * np.cos(th), rho * np.sin(th), psi])


def montecarlo(spec, values, b, starts, log=print):
    rows = []
    for i, eta0 in enumerate(starts):
        s = b.replace(initial={"eta0": tuple(float(v) for v in eta0)})
        why, unconverged = None, None
        try:
            r, s, _ = run_one(spec, values, s)
            unconverged = r.solver_failures
            e, _ = errors_of(r)
            tail = r.t >= s.solver.t_final - min(MC_TAIL, s.solver.t_final / 2) - 1e-9
            ok = finished(r, s.solver.t_final)
            rms = _rms(e[tail]) if ok else math.nan
            conv = bool(ok and rms < LOST)
            if not ok:
                why = failure(r, s.solver.t_final)
        except (params.ParameterError, ValueError) as exc:
            rms, conv, ok = math.nan, False, False
            why = f"refused: {exc}"
        if why is not None:
            log(f"  montecarlo {spec.name} start {i}: {why}")
        rows.append(dict(contender=spec.name, run=i, x0=float(eta0[0]), y0=float(eta0[1]),
                         psi0=float(eta0[2]), completed=ok, rms_position_tail=rms,
                         converged=conv, **({} if why is None else {"reason": why}),
                         **({} if unconverged is None else {"solver_failures": unconverged})))
    return rows


# --- robustness boundaries (odin.robustness's rule and bisection) -----------------------------

def _noise(b, v):
    return b.replace(sensors={"sigma_x": v, "sigma_y": v, "sigma_psi": v / 10, "seed": 0})


def _ts(b, v):
    return b.replace(controller={"sample_time": v, "substeps": min(256, substeps(v))},
                     solver={"dt": v})


# name -> (grid, make(base, value), controllers told the limits, geometric bisection)
BOUNDARIES = {
    "tau_u_max": ((2500.0, 2000.0, 1800.0, 1500.0, 1000.0),
                  lambda b, v: b.replace(actuators={"tau_u_max": v}), True, True),
    "noise": ((0.1, 0.3, 1.0, 3.0, 10.0), _noise, False, True),
    "sample_time": ((0.05, 0.1, 0.2, 0.5, 1.0), _ts, False, True),
}
BOUNDARY_CONTENDERS = ("paper", "pid-los")   # NMPC: a run costs 30-60 times as much


def lost(spec, values, s, knows):
    """odin.robustness's rule: the run fails, or over the second half the RMS position error
    exceeds robustness.LOST_POSITION or the RMS heading error (psi - psi_d here)
    robustness.LOST_HEADING."""
    from . import robustness
    try:
        r, s, _ = run_one(spec, values, s, knows)
    except (params.ParameterError, ValueError):
        return True
    if not finished(r, s.solver.t_final):
        return True
    e, h = errors_of(r)
    late = r.t >= s.solver.t_final / 2 - 1e-9
    return bool(_rms(e[late]) > robustness.LOST_POSITION
                or _rms(h[late]) > robustness.LOST_HEADING)


def boundary(spec, values, b, name, bisections=4, log=print):
    """The first value at which tracking is lost: the grid, then ``bisections`` steps between
    the last value kept and the first lost (geometric, as odin.robustness.boundary for
    shrinking limits). None: kept over the whole grid; the first grid value: lost there."""
    grid, make, knows, geometric = BOUNDARIES[name]
    kept = None
    for v in grid:
        if lost(spec, values, make(b, v), knows):
            if kept is None:
                return v
            lo, hi = kept, v
            for _ in range(bisections):
                mid = math.sqrt(lo * hi) if geometric else 0.5 * (lo + hi)
                if lost(spec, values, make(b, mid), knows):
                    hi = mid
                else:
                    lo = mid
            log(f"boundary {name} {spec.name}: lost at {hi:.4g}")
            return hi
        kept = v
    log(f"boundary {name} {spec.name}: kept over the grid")
    return None


# --- checks before any run -------------------------------------------------------------------

def periods(s):
    """Controller periods of a run of ``s`` (odin.sampled.sample_times)."""
    return params.whole_periods(s.solver.t_final, s.controller.sample_time)


def check_arguments(b, contenders, scenarios, budget, n_mc, boundaries=(), seed=0,
                    objective=OBJECTIVE):
    """Refuse (ParameterError) arguments of check() and compare() that are not what they
    take: ``b`` a Scenario; ``contenders``, ``scenarios`` and ``boundaries`` lists (or
    tuples) of the names of CONTENDERS, SCENARIOS and BOUNDARIES; ``budget``, ``n_mc`` and
    ``seed`` whole numbers >= 0 (the seed at most params.SEED_MAX); ``objective`` one of
    OBJECTIVES."""
    params.check_groups(b, "the base scenario")
    if not (isinstance(objective, str) and objective in OBJECTIVES):
        raise params.ParameterError(f"objective must be one of {', '.join(OBJECTIVES)}: got "
                                    f"{str(objective)[:40]!r}")
    for what, names, known in (("contenders", contenders, CONTENDERS),
                               ("scenarios", scenarios, SCENARIOS),
                               ("boundaries", boundaries, BOUNDARIES)):
        if not isinstance(names, (list, tuple)):
            raise params.ParameterError(f"{what} must be a list of names from "
                                        f"{', '.join(known)}: got {type(names).__name__} "
                                        f"{str(names)[:40]!r}")
        bad = [n for n in names if not (isinstance(n, str) and n in known)]
        if bad:
            raise params.ParameterError(f"{what}: unknown {str(bad[0])[:40]!r}; choose from "
                                        f"{', '.join(known)}")
    for what, v, top in (("budget", budget, None), ("n_mc", n_mc, None),
                         ("seed", seed, params.SEED_MAX)):
        if not (params.is_whole(v) and v >= 0 and (top is None or v <= top)):
            raise params.ParameterError(f"{what} must be a whole number >= 0"
                                        + (f" and at most 2^63 - 1" if top else "")
                                        + f": got {v!r}")


def check(b, contenders, scenarios, budget, n_mc, tuned=None, boundaries=(),
          objective=OBJECTIVE):
    """Refuse before any run what compare() would only find out running: arguments that are
    not what it takes (check_arguments); every scenario it builds, as each contender would
    run it (the training run when it tunes, each of ``scenarios``, the base of the Monte
    Carlo), checked by params.validate and odin.baselines.loop.check, the checks odin sim
    makes; then the work, estimated (``work``), at most MAX_WORK. ParameterError (or the
    mission's MissionError) naming the scenario, the contender and the condition. Returns
    the estimate."""
    check_arguments(b, contenders, scenarios, budget, n_mc, boundaries, objective=objective)
    if boundaries and not any(c in BOUNDARY_CONTENDERS for c in contenders):
        raise params.ParameterError(
            f"--boundaries {','.join(boundaries)}: the boundaries are bisected for "
            f"{' and '.join(BOUNDARY_CONTENDERS)} only, and --contenders {','.join(contenders)} "
            "names neither: add one of them, or leave --boundaries out")
    given = dict(tuned or {})
    from_tuned = " with its values from --tuned"

    def one(s, name, knows, where):
        spec = CONTENDERS[name]
        values = given[name]["values"] if name in given else spec.start
        Ts, T = s.controller.sample_time, s.solver.t_final
        if Ts is not None and T is not None and Ts > T:
            raise params.ParameterError(
                f"{where}: its sample time {Ts:g} s exceeds its duration {T:g} s (--t-final): "
                "a run needs at least one controller period")
        try:
            _, s_run = spec.make(values, s, knows)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", params.LoadOutsideBoundsWarning)
                params.validate(s_run)
            loop.check(s_run, loader.library(s_run.solver.saturation))
        except (params.ParameterError, ValueError) as exc:
            raise params.ParameterError(f"{where}, {name}"
                                        f"{from_tuned if name in given else ''}: {exc}") \
                from None

    built = []
    s_train = None
    for name in contenders:
        one(b, name, False, "the base scenario (the Monte Carlo's, and every scenario's)")
    if budget > 0 and any(name not in given for name in contenders):
        s_train = training(b, objective)
        for name in contenders:
            if name not in given:
                one(s_train, name, False,
                    f"the tuning's training run (--budget {budget}: {s_train.solver.t_final:g} s "
                    f"from eta0 = {TRAIN_ETA0})")
    for sc in scenarios:
        what, _, knows = SCENARIOS[sc]
        try:
            s, plan = scenario_of(sc, b)
        except errors.InputError as exc:      # a mission the base cannot fly (MissionError)
            raise type(exc)(f"--scenarios {sc} ({what}): {exc}") from None
        for name in contenders:
            one(s, name, knows, f"--scenarios {sc} ({what})")
        built.append(s)
    est = work(b, contenders, built, budget, n_mc, given, boundaries, objective)
    total = sum(p[2] for p in est.values())
    if total > MAX_WORK:
        raise params.ParameterError(_too_much(est, total, b, contenders, budget, n_mc, given,
                                              objective))
    # accepted: a duration that is not a whole number of periods is said here, not refused
    short = short_runs(b, scenarios, built, n_mc, boundaries, s_train, budget)
    if short:
        warnings.warn(short, params.UnusedSettingWarning, stacklevel=2)
    return est


def _short(s):
    """(the run of s stops before t_final, t_final, the sample time, where it ends)."""
    T, Ts = s.solver.t_final, s.controller.sample_time
    end = end_time(T, Ts)
    return T - end > 1e-9 * max(1.0, T), T, Ts, end


def short_runs(b, scenarios, built, n_mc, boundaries=(), s_train=None, budget=0):
    """The warning check() gives (None: none) when runs of a comparison are not a whole
    number of controller periods: they end at their last whole period (end_time), where
    they count as finished, as odin.sampled ends a run and odin sim warns. ``built``: the
    scenarios of ``scenarios``; ``s_train``: the training run when the comparison tunes.
    Names --t-final and --sample-time, the runs concerned and where they end."""
    short, T, Ts, end = _short(b)
    users = (["the tuning's training run"]
             if s_train is not None and s_train.solver.t_final == T else [])
    users += (["the Monte Carlo"] if n_mc else []) + [
        f"--boundaries {k}" for k in boundaries if k != "sample_time"]
    same = [sc for sc, s in zip(scenarios, built)
            if (s.solver.t_final, s.controller.sample_time) == (T, Ts)]
    if same:
        users.append(f"--scenarios {', '.join(same)}")
    parts, fix = [], []
    if short and users:
        parts.append(f"--t-final {T:g} s at --sample-time {Ts:g} s ({', '.join(users)}) ends "
                     f"at {end:.12g} s")
        fix.append("a --t-final that is a whole number of --sample-time periods")
    if s_train is not None and s_train.solver.t_final != T and _short(s_train)[0]:
        _, T_tr, Ts_tr, end_tr = _short(s_train)
        parts.append(f"the tuning's training run (--budget {budget}) of {T_tr:g} s at "
                     f"--sample-time {Ts_tr:g} s ends at {end_tr:.12g} s")
        fix.append(f"a --sample-time that divides the training run's {T_tr:g} s")
    for sc, s in zip(scenarios, built):
        if sc not in same and _short(s)[0]:
            _, T_sc, Ts_sc, end_sc = _short(s)
            parts.append(f"--scenarios {sc} ({SCENARIOS[sc][0]}) of {T_sc:g} s at Ts = "
                         f"{Ts_sc:g} s ends at {end_sc:.12g} s")
            fix.append(f"a --t-final that is a whole number of {sc}'s {Ts_sc:g}-s periods")
    if not parts:
        return None
    return ("not a whole number of controller periods, so these runs end at their last whole "
            "period, as odin sim ends a run, and count as finished there: "
            + "; ".join(parts) + "; to run to the end give " + " and ".join(
                dict.fromkeys(fix)))


def work(b, contenders, built, budget, n_mc, tuned=None, boundaries=(), objective=OBJECTIVE):
    """The work of compare(), estimated before it starts from COST_PER_PERIOD and
    COST_PER_RUN: {part: (runs, controller periods, seconds)} for "tuning" (``budget``
    evaluations of the training run per contender not in ``tuned``), "scenarios" (each of
    the scenarios ``built`` per contender), "montecarlo" (``n_mc`` runs of the base per
    contender) and "boundaries" (at most the grid and 4 bisections of the base per boundary
    and contender of BOUNDARY_CONTENDERS)."""
    given = tuned or {}
    to_tune = [c for c in contenders if c not in given]
    bound = [c for c in contenders if c in BOUNDARY_CONTENDERS]

    def part(jobs):   # jobs: (contender, runs, periods per run)
        jobs = list(jobs)
        return (sum(r for _, r, _ in jobs), sum(r * p for _, r, p in jobs),
                sum(params.as_float(r) * (COST_PER_RUN[c] + p * COST_PER_PERIOD[c])
                    for c, r, p in jobs))
    p_train, p_base = periods(training(b, objective)), periods(b)
    return {
        "tuning": part((c, budget if budget > 0 else 0, p_train) for c in to_tune),
        "scenarios": part((c, 1, periods(s)) for c in contenders for s in built),
        "montecarlo": part((c, n_mc, p_base) for c in contenders),
        "boundaries": part((c, len(BOUNDARIES[k][0]) + 4, p_base)
                           for k in boundaries for c in bound),
    }


def _count(n):
    return f"{n:,}" if n < 10 ** 15 else f"about 1e{len(str(int(n))) - 1}"


def _too_much(est, total, b, contenders, budget, n_mc, given, objective=OBJECTIVE):
    """The message of a comparison whose estimated work exceeds MAX_WORK: the option that
    asks for most of it, the parts, the costs they are estimated from and, for --budget and
    -n, the largest value that fits."""
    names = {"tuning": "the tuning", "scenarios": "the scenario runs",
             "montecarlo": "the Monte Carlo", "boundaries": "the boundaries"}
    parts = "; ".join(f"{names[k]} {_count(r)} run{'s' * (r != 1)}, {_count(p)} controller "
                      f"periods in all, {params.format_duration(sec)}"
                      for k, (r, p, sec) in est.items() if r)
    rates = ", ".join(f"{COST_PER_PERIOD[c] * 1e3:g} ms ({c})" for c in contenders)
    top = max(est, key=lambda k: est[k][2])
    rest = total - est[top][2]
    option, value = {"tuning": ("--budget", budget), "montecarlo": ("-n", n_mc)}.get(
        top, (None, None))
    if option is None:
        head = (f"{names[top]} at --t-final {b.solver.t_final:g} s and --sample-time "
                f"{b.controller.sample_time:g} s")
        fit = "shorten --t-final, raise --sample-time or choose fewer --scenarios"
    else:
        what = "tuning evaluations" if top == "tuning" else "Monte Carlo runs"
        head = f"{option} {_count(value)} {what} per contender"
        per = work(b, contenders, [], 1, 1, given, objective=objective)[top][2]  # s a unit
        n_fit = int((MAX_WORK - rest) / per) if rest < MAX_WORK and per > 0 else 0
        fit = (f"at most {option} {n_fit:,} fits with these settings" if n_fit >= 1 else
               f"not even {option} 1 fits with these settings")
    return (f"{head}: the comparison's work, estimated before it starts, is about "
            f"{params.format_duration(total)}, more than the cap of {MAX_WORK:,.0f} s (a day): {parts} "
            f"(at {rates} per controller period, measured: odin.compare.COST_PER_PERIOD); "
            f"{fit}, or choose fewer --contenders")


# --- the command ----------------------------------------------------------------------------

COLUMNS = ("contender", "scenario", "status", "rms_position", "peak_position", "rms_heading",
           "peak_heading", "settling_time", "effort", "peak_tau_u", "peak_tau_r",
           "time_at_limit", "J_ell", "J_72", "compute_median_ms", "compute_max_ms",
           "compute_total_s", "compute_over_ts", "solver_failures",
           "xtrack_rms", "xtrack_rms_after_leg0", "xtrack_peak_after_leg0",
           "waypoints_reached", "xtrack_rms_reference", "xtrack_rms_vs_reference")


def csv_text(rows, cols):
    """CSV of the rows' columns ``cols``: floats to 6 digits (NaN empty); a field with a
    comma, a quote or a line break (a status with its reason) quoted as RFC 4180 says."""
    import csv
    import io

    def fmt(v):
        if v is None:            # not measured for this contender (e.g. solver_failures)
            return ""
        if isinstance(v, float):
            return "" if math.isnan(v) else f"{v:.6g}"
        return str(v)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    w.writerows([fmt(r.get(c, "")) for c in cols] for r in rows)
    return buf.getvalue()


def compare(b, contenders, scenarios, budget, n_mc, seed, log=print, traces=None,
            tuned=None, boundaries=(), acc=None, objective=OBJECTIVE):
    """Tune (unless ``tuned`` gives the values), evaluate, run the Monte Carlo and the
    boundaries: (rows, mc rows, tuned dict, traces, boundaries {name: {contender: value}}).
    ``acc``: a dict that holds the same five as they are computed (what an interrupted run
    keeps). Arguments that are not what it takes are refused first (check_arguments; check()
    refuses what the runs would). ``objective``: what the tuning minimizes (OBJECTIVES)."""
    check_arguments(b, contenders, scenarios, budget, n_mc, boundaries, seed, objective)
    acc = {} if acc is None else acc
    rows, mc = acc.setdefault("rows", []), acc.setdefault("mc", [])
    given = dict(tuned or {})
    tuned = acc.setdefault("tuned", {})
    traces = acc.setdefault("traces", {} if traces is None else traces)
    s_train = training(b, objective)
    for name in contenders:
        if name in given:
            tuned[name] = given[name]
            log(f"{name}: the values given (not tuned here): " + _values(given[name]["values"]))
            continue
        spec = CONTENDERS[name]
        t0 = time.perf_counter()
        failed = []
        v, best, start, used = tune(spec, s_train, budget, log, failures=failed,
                                    objective=objective)
        tuned[name] = dict(values=v, objective=best if used else None,
                           objective_start=start if used else None,
                           objective_kind=objective if used else None, evaluations=used,
                           failed_evaluations=len(failed), seconds=time.perf_counter() - t0)
        if not used:
            log(f"{name}: not tuned (--budget 0): the hand design, " + _values(v))
            continue
        log(f"{name}: tuned in {used} evaluations, objective {start:.6g} -> {best:.6g}: "
            + _values(v))
        if len(failed) == used:
            tuned[name]["reason"] = (f"every one of the {used} tuning evaluations failed "
                                     f"(the first: {failed[0]}); kept the hand design")
            log(f"{name}: {tuned[name]['reason']}")
    for sc in scenarios:
        what, make, knows = SCENARIOS[sc]
        try:
            s, plan = scenario_of(sc, b)
        except errors.InputError as exc:      # a mission the base cannot fly (MissionError)
            for name in contenders:
                rows.append(dict(contender=name, scenario=sc, status=f"refused: {exc}"))
            log(f"{sc}: refused: {exc}")
            continue
        for name in contenders:
            spec = CONTENDERS[name]
            try:
                r, s_run, lib = run_one(spec, tuned[name]["values"], s, knows)
                m = metrics(r, lib, s_run)
                if plan is not None:
                    m.update(mission_metrics(r, plan))
                if m["status"] != "ok":
                    m["status"] = failure(r, s_run.solver.t_final)
                traces[(name, sc)] = (r.t, *errors_of(r))
            except (params.ParameterError, ValueError) as exc:
                m = dict(status=f"refused: {exc}")
            rows.append(dict(contender=name, scenario=sc, **m))
            if m["status"] != "ok":
                log(f"{sc:10s} {name:8s} {m['status']}")
                continue
            log(f"{sc:10s} {name:8s} " + ", ".join(
                f"{k} {m[k]:.4g}" for k in ("rms_position", "rms_heading", "xtrack_rms",
                                            "effort", "compute_median_ms") if k in m)
                + (f"; {m['solver_failures']} of {m['solves']} solves did not converge"
                   if m.get("solver_failures") else ""))
    if n_mc:
        starts = far_starts(n_mc, seed)
        for name in contenders:
            mc += montecarlo(CONTENDERS[name], tuned[name]["values"], b, starts, log)
            got = [r for r in mc if r["contender"] == name]
            log(f"montecarlo {name}: {sum(r['converged'] for r in got)} of {len(got)} "
                "converged")
    bounds = acc.setdefault("bounds", {})
    for bname in boundaries:
        bounds[bname] = {name: boundary(CONTENDERS[name], tuned[name]["values"], b, bname,
                                        log=log)
                         for name in contenders if name in BOUNDARY_CONTENDERS}
    return rows, mc, tuned, traces, bounds


def _values(v):
    return ", ".join(f"{k} = {x:.4g}" for k, x in v.items())


def failures(rows, mc, tuned):
    """Every run of a comparison that failed or was refused, with its reason (the metadata's
    "failures"): scenario rows whose status is not ok, Monte Carlo runs that did not
    complete, and contenders whose every tuning evaluation failed."""
    out = [dict(contender=r["contender"], scenario=r["scenario"], reason=r["status"])
           for r in rows if r.get("status") != "ok"]
    out += [dict(contender=r["contender"], montecarlo_run=r["run"],
                 reason=r.get("reason", "failed"))
            for r in mc if not r["completed"]]
    out += [dict(contender=name, tuning=True, reason=v["reason"])
            for name, v in tuned.items() if "reason" in v]
    return out


def unconverged(rows, mc):
    """The runs in which an optimizing contender (NMPC) applied solves that did not converge
    (IPOPT's last iterate), with their counts (the metadata's "unconverged_solves"): the run
    finished and counts, but not silently."""
    out = [dict(contender=r["contender"], scenario=r["scenario"],
                solver_failures=r["solver_failures"], solves=r.get("solves"))
           for r in rows if r.get("solver_failures")]
    out += [dict(contender=r["contender"], montecarlo_run=r["run"],
                 solver_failures=r["solver_failures"])
            for r in mc if r.get("solver_failures")]
    return out


FIGURES = ("comparison_errors.png", "comparison_metrics.png")


def figures(rows, traces, contenders, folder):
    from . import plots  # noqa: F401 - selects the Agg backend
    import matplotlib.pyplot as plt
    paths = []
    scen = sorted({sc for _, sc in traces}, key=list(SCENARIOS).index)
    fig, axes = plt.subplots(len(scen), 2, figsize=(11, 2.1 * len(scen) + 0.6),
                             squeeze=False, layout="constrained")
    for i, sc in enumerate(scen):
        for name in contenders:
            if (name, sc) in traces:
                t, e, h = traces[(name, sc)]
                axes[i, 0].semilogy(t, np.maximum(e, 1e-4), label=name, lw=0.9)
                axes[i, 1].plot(t, h, label=name, lw=0.9)
        axes[i, 0].set_ylabel(f"{sc}\n|X1e| (m)")
        axes[i, 1].set_ylabel("ψ − ψ_d (rad)")
        axes[i, 1].set_ylim(-1.0, 1.0)
        for a in axes[i]:
            a.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    axes[-1, 0].set_xlabel("t (s)")
    axes[-1, 1].set_xlabel("t (s)")
    p = folder / "comparison_errors.png"
    fig.savefig(p, dpi=80)
    plt.close(fig)
    paths.append(p)
    keys = ("rms_position", "rms_heading", "effort", "time_at_limit", "compute_median_ms")
    fig, axes = plt.subplots(1, len(keys), figsize=(3.2 * len(keys), 3.6 + 0.12 * len(scen)),
                             layout="constrained")
    width = 0.8 / max(1, len(contenders))
    for a, key in zip(axes, keys):
        for j, name in enumerate(contenders):
            vals = [next((r.get(key, math.nan) for r in rows
                          if r["contender"] == name and r["scenario"] == sc), math.nan)
                    for sc in scen]
            vals = [v if isinstance(v, float) and math.isfinite(v) else np.nan for v in vals]
            a.barh(np.arange(len(scen)) + j * width, vals, width, label=name)
        a.set_yticks(np.arange(len(scen)) + 0.4 - width / 2, scen, fontsize=8)
        a.invert_yaxis()
        drawn = [p.get_width() for p in a.patches]
        if key in ("rms_position", "rms_heading", "compute_median_ms", "effort") and any(
                np.isfinite(w) and w > 0 for w in drawn):
            a.set_xscale("log")
            from matplotlib.ticker import NullFormatter
            a.xaxis.set_minor_formatter(NullFormatter())
        a.set_title(key, fontsize=9)
        a.grid(True, axis="x", alpha=0.3)
    axes[0].legend(fontsize=8)
    p = folder / "comparison_metrics.png"
    fig.savefig(p, dpi=80)
    plt.close(fig)
    paths.append(p)
    return paths


if __name__ == "__main__":
    errors.not_a_command("odin.compare", "odin compare")
