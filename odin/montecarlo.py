"""odin montecarlo: test the global tracking claim on many random runs.

Each run draws an initial position in a disc around the reference's start, an initial heading
in [-3 pi, 3 pi] (errors beyond +-pi are the interesting global cases), initial velocities,
true loads uniformly inside their bounds (8) and, with --vary-gains, gains that satisfy (47).
Run i is drawn from its own seed sequence (seed, i), so it is the same whatever -n is and
wherever it runs. Runs are integrated in chunks on threads over all cores (or, with
--scheduler, on a Dask cluster): each chunk one C call of the integrator that `auto` chooses
(dop853; adams with --integrator adams) over whole runs, or one per run with --integrator bdf,
then one of the diagnostics at every sample; CVODES (--integrator cvodes, a stiff loop, or the
serialized backend) runs the chunk as a mapped CasADi function. Only one summary row per run
is kept (streamed to summary.csv), never the trajectories.
"""
from __future__ import annotations

import argparse
import contextlib
import csv
import functools
import json
import math
import os
import pathlib
import queue
import shlex
import sys
import textwrap
import time

import casadi as ca
import numpy as np

from . import core, errors, integrate, loader, metrics, params, sampled, scenario as scenario_mod

TOL = metrics.TOL   # "converged": every tracking error below this from some time on
MAX_RUNS = 10_000_000     # runs a sweep may ask for: one summary row each is kept in memory
BYTES_PER_ROW = 1_200     # a kept row (a dict of 9 values), measured with tracemalloc
CONNECT_TIMEOUT = 10.0    # s, to reach a --scheduler before it is called unreachable
SUMMARY_FILES = ("summary.csv", "summary.units.csv", "summary.nc", "montecarlo.png",
                 "metadata.json")
COLUMNS = ("run", "x0", "y0", "psi0", "u0", "v0", "r0", "tau_Eu", "tau_Ev", "tau_Er", "k11",
           "k21", "k3", "k4", "converged", "t_settle", "final_max_error",
           "max_bound_excursion", "peak_tau_u", "peak_tau_r", "rms_position", "rms_heading",
           "time_at_limit", "max_load_excursion", "max_estimate_error", "status")
# the columns of the rows sweep() returns (and gives ``into``)
SUMMARY_COLUMNS = ("run", "x0", "y0", "psi0", "converged", "t_settle", "final_max_error",
                   "max_bound_excursion", "status")
# the gains --vary-gains draws in every run (Draws.scenario): a value set for them is replaced
VARIED_GAINS = ("k11", "k12", "k21", "k22", "k3", "k4")
# the robustness columns (odin.metrics.robustness), over the second half of each run
ROBUST = ("rms_position", "rms_heading", "time_at_limit", "max_load_excursion",
          "max_estimate_error")


class Draws:
    """The random parts of run i of a sweep. Units: m, rad, m/s, rad/s, N, N m."""

    def __init__(self, base: params.Scenario, seed: int, radius: float, vary_gains: bool,
                 speed: float = 2.0, yaw_rate: float = 0.5, draws=()):
        self.base, self.seed, self.radius, self.vary_gains = base, seed, radius, vary_gains
        self.speed, self.yaw_rate = speed, yaw_rate
        self.draws = tuple(draws)   # ((group, key, lo, hi), ...): uniform on [lo, hi]

    def scenario(self, i: int) -> params.Scenario:
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, i]))
        rad = self.radius * math.sqrt(rng.uniform())
        ang = rng.uniform(0, 2 * math.pi)
        eta0 = (rad * math.cos(ang), rad * math.sin(ang), rng.uniform(-3 * math.pi, 3 * math.pi))
        nu0 = (rng.uniform(-self.speed, self.speed), rng.uniform(-self.speed, self.speed),
               rng.uniform(-self.yaw_rate, self.yaw_rate))
        b = self.base.bounds
        loads = {f"tau_{c}": rng.uniform(getattr(b, f"tau_{c}_min"), getattr(b, f"tau_{c}_max"))
                 for c in ("Eu", "Ev", "Er")}
        changes = {"initial": {"eta0": eta0, "nu0": nu0}, "loads": loads}
        if self.base.solver.plant == "full":
            # the full model (1) feels [environment]'s equivalent load, not [loads]: the drawn
            # load acts through the wind load, the current and the waves kept
            env, d_l = self.base.environment, self.base.vehicle.d_l
            changes["environment"] = {
                "tau_Ewind1": loads["tau_Eu"] - d_l * env.v_Ecx - env.tau_Ewave1,
                "tau_Ewind2": loads["tau_Ev"] - d_l * env.v_Ecy - env.tau_Ewave2,
                "tau_Ewind3": loads["tau_Er"] - env.tau_Ewave3}
        if self.vary_gains:
            # K2 up to 90 % of what (47) admits, K1, k3, k4 log-uniform around the fast preset
            k1 = math.exp(rng.uniform(math.log(0.2), math.log(2.0)))
            k2 = rng.uniform(K2_MIN, k2_max(self.base))
            k3 = math.exp(rng.uniform(math.log(1.0), math.log(20.0)))
            k4 = math.exp(rng.uniform(math.log(1.0), math.log(30.0)))
            changes["gains"] = dict(zip(VARIED_GAINS, (k1, k1, k2, k2, k3, k4)))
        # departures: each drawn value uniform in its range, drawn after the draws above (a
        # sweep without --draw is unchanged); noise and sea seeds of their own per run
        for group, key, lo, hi in self.draws:
            changes.setdefault(group, {})[key] = rng.uniform(lo, hi)
        s = self.base.replace(**changes)
        if params.departures_active(s):
            for group in ("sensors", "sea"):
                changes.setdefault(group, {})["seed"] = int(rng.integers(2 ** 31))
            s = self.base.replace(**changes)
        return s


def parse_draws(items, where="--draw"):
    """GROUP.KEY=LO:HI (the departure tables [sensors], [actuators], [sea], [model_error])
    -> ((group, key, lo, hi), ...), with LO <= HI finite."""
    out = []
    for item in items or ():
        try:
            name, rng = item.split("=")
            group, key = name.strip().split(".")
            lo, hi = (float(v) for v in rng.split(":"))
        except ValueError:
            raise params.ParameterError(f"{where} {item!r}: expected GROUP.KEY=LO:HI, e.g. "
                                        "sensors.sigma_x=0:0.5") from None
        _check_departure_key(where, item, group, key)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise params.ParameterError(f"{where} {item!r}: needs finite LO <= HI, got "
                                        f"{lo} and {hi}")
        out.append((group, key, lo, hi))
    return tuple(out)


def _check_departure_key(where, item, group, key):
    tables = {"sensors": params.Sensors, "actuators": params.Actuators, "sea": params.Sea,
              "model_error": params.ModelError}
    if group not in tables:
        raise params.ParameterError(f"{where} {item!r}: {group!r} is not a departure table "
                                    f"({', '.join(tables)})")
    fields = {f.name: f for f in __import__("dataclasses").fields(tables[group])}
    if key not in fields or key in ("seed", "components", "spectrum"):
        raise params.ParameterError(f"{where} {item!r}: [{group}] has no numeric key {key!r}")


CORNERS_MAX = 10   # ranges whose 2^k corners are all validated; beyond, each end alone


def check_draw_ranges(draws: Draws, labels=None):
    """Validate the scenario of every value the --draw ranges can give before any run: run 0's
    scenario with the ranges' corners (every combination of LO and HI; with more than
    CORNERS_MAX ranges, each range's ends with the others at run 0's draw). Each condition
    of params.validate on a departure value is an interval, or a comparison of two values
    (current_min <= current_max), so the corners decide it for the whole box.
    ParameterError names the --draw and the failing value (``labels``: {(group, key): text}
    for a range given otherwise, a scenario file's [draws])."""
    import itertools
    import warnings
    s0 = draws.scenario(0)
    ranges = draws.draws
    run0 = [(g, k, getattr(getattr(s0, g), k)) for g, k, _, _ in ranges]
    if len(ranges) <= CORNERS_MAX:
        corners = itertools.product(*[((g, k, lo), (g, k, hi)) for g, k, lo, hi in ranges])
    else:
        corners = [[(g, k, v)] for g, k, lo, hi in ranges for v in (lo, hi)]
    for corner in itertools.chain([run0], corners):
        changes = {}
        for g, k, v in corner:
            changes.setdefault(g, {})[k] = v
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", params.LoadOutsideBoundsWarning)
                params.validate(s0.replace(**changes))
        except params.ParameterError as e:
            at = ", ".join(f"{g}.{k} = {v:g}" for g, k, v in corner)
            names = " ".join((labels or {}).get((g, k), f"--draw {g}.{k}={lo:g}:{hi:g}")
                             for g, k, lo, hi in ranges)
            raise params.ParameterError(f"{names}: the draw {at} is not a valid run: "
                                        f"{e}") from None


_WORKER = {}


def _pipeline(lib, s):
    """One CasADi function for a whole run: (x0, p of each segment for the loop, p of each
    segment for the diagnostics) -> (largest |tracking error| at every output sample, smallest
    and largest estimates, peak |tau_u| and |tau_r|). It chains CVODES over the segments and
    the diagnostics over the samples, so a mapped call runs whole runs in C++ threads."""
    key = (lib.saturation, lib.backend, s.solver.feedback, s.solver.plant, s.solver.t_final,
           s.solver.dt, s.solver.rtol, s.solver.atol, s.solver.max_num_steps,
           tuple(core.segments(s)))
    if key in _WORKER:
        return _WORKER[key]
    so = s.solver
    fname = ("ode_" if so.plant == "reduced" else "ode_full_") + params.SUFFIX[so.feedback]
    dname = f"ode_{params.SUFFIX[so.feedback]}"
    F = lib.function(fname)
    grid = core.output_grid(s)
    opts = {"abstol": so.atol, "reltol": so.rtol, "max_num_steps": so.max_num_steps}
    segs = core.segments(s)
    x0 = ca.MX.sym("x0", F.size1_in(1))
    ps = [ca.MX.sym(f"p{k}", F.size1_in(3)) for k in range(len(segs))]
    pd = [ca.MX.sym(f"pd{k}", lib.function(dname).size1_in(3)) for k in range(len(segs))]
    x, cols, pcols = x0, [x0], [pd[0]]
    for k, (t0, t1, cmd, tau_rd) in enumerate(segs):
        tout = grid[(grid > t0 + 1e-12) & (grid <= t1 + 1e-12)]
        I = ca.integrator(f"mc{k}", "cvodes", F, t0, tout.tolist(), opts)
        xf = I(x0=x, p=ps[k])["xf"]
        cols.append(xf)
        pcols.append(ca.repmat(pd[k], 1, len(tout)))
        x = xf[:, -1]
    X, P = ca.horzcat(*cols), ca.horzcat(*pcols)
    D = lib.function(f"diagnostics_{params.SUFFIX[so.feedback]}")
    dn = [n for n, _ in lib.entry["functions"][D.name()]["outputs"]]
    out = D.map(len(grid))(X, P)
    e = ca.fabs(out[dn.index("errors")])
    emax = e[0, :]
    for i in range(1, e.shape[0]):
        emax = ca.fmax(emax, e[i, :])
    th, tau = out[dn.index("tau_hat")], out[dn.index("tau")]
    thmin = ca.vertcat(*[ca.mmin(th[i, :]) for i in range(3)])
    thmax = ca.vertcat(*[ca.mmax(th[i, :]) for i in range(3)])
    peak = ca.vertcat(*[ca.mmax(ca.fabs(tau[i, :])) for i in range(2)])
    # robustness columns over the second half: mean squares of X1e and psi_e, estimates' range
    late = [j for j, tj in enumerate(grid) if tj >= grid[-1] / 2 - 1e-9]
    el = out[dn.index("errors")][:, late[0]:late[-1] + 1]
    ms = ca.vertcat(ca.sum2(el[0, :] ** 2 + el[1, :] ** 2), ca.sum2(el[4, :] ** 2)) / len(late)
    tl = th[:, late[0]:late[-1] + 1]
    tlmin = ca.vertcat(*[ca.mmin(tl[i, :]) for i in range(3)])
    tlmax = ca.vertcat(*[ca.mmax(tl[i, :]) for i in range(3)])
    # fmax, mmin and mmax pass over a NaN: the sum of every value reduced here is NaN or
    # infinite when one of them is (x - x would say so exactly, but CasADi simplifies it to
    # 0), and such a run is reported, not summarized
    nonfinite = sum(ca.sum2(ca.sum1(v)) for v in (out[dn.index("errors")], th, tau))
    run = ca.Function("run", [x0] + ps + pd,
                      [emax, thmin, thmax, peak, ms, tlmin, tlmax, nonfinite])
    _WORKER[key] = (fname, dname, grid, segs, run, {})
    return _WORKER[key]


def _threads(n, threads):
    """Threads for a chunk of n runs: ``threads`` when given (a Dask task: one, the workers
    and their threads are the parallelism), else every core."""
    return max(1, min(n, threads or os.cpu_count() or 1))


def _mapped(pipe, n, threads=None):
    run, maps = pipe[4], pipe[5]
    k = _threads(n, threads)
    if (n, k) not in maps:
        maps[(n, k)] = run.map(n, "thread", k) if n > 1 else run
    return maps[(n, k)]


def run_chunk(base_dict, indices, seed, radius, vary_gains, saturation, backend, ranges=(),
              threads=None):
    """Integrate runs ``indices`` of a sweep; return their summary rows (dicts). Runs that make
    the integrator fail are retried alone and reported with their error. ``threads``: how
    many threads the chunk's runs share (default: every core; a Dask task is given one, so
    that a worker of one thread uses one core and the workers scale)."""
    base = scenario_mod.from_dict(base_dict)
    lib = loader.library(saturation, backend)
    draws = Draws(base, seed, radius, vary_gains, draws=ranges)
    scen = [draws.scenario(i) for i in indices]
    # the sampled-data loop (controller.sample_time) runs each scenario through odin.sampled
    rows_of = (functools.partial(_integrate, threads=threads)
               if base.controller.sample_time is None else
               lambda lib, scen: _sampled_rows(lib, scen))
    try:
        rows = rows_of(lib, scen)
    except RuntimeError as e:
        errors.reraise_if_interrupted(e)    # Ctrl-C is not an integrator failure
        rows = []
        for s in scen:
            try:
                rows += rows_of(lib, [s])
            except RuntimeError as e:
                errors.reraise_if_interrupted(e)
                rows.append(dict(converged=False, t_settle=math.nan, final_max_error=math.nan,
                                 max_bound_excursion=math.nan, peak_tau_u=math.nan,
                                 peak_tau_r=math.nan, **{c: math.nan for c in ROBUST},
                                 status="integrator failure: " + str(e).splitlines()[-1][:120]))
    out = []
    for i, s, row in zip(indices, scen, rows):
        g, ini, L = s.gains, s.initial, s.loads
        out.append({"run": i, "x0": ini.eta0[0], "y0": ini.eta0[1], "psi0": ini.eta0[2],
                    "u0": ini.nu0[0], "v0": ini.nu0[1], "r0": ini.nu0[2], "tau_Eu": L.tau_Eu,
                    "tau_Ev": L.tau_Ev, "tau_Er": L.tau_Er, "k11": g.k11, "k21": g.k21,
                    "k3": g.k3, "k4": g.k4, **row,
                    **{f"{gr}.{k}": getattr(getattr(s, gr), k) for gr, k, _, _ in ranges}})
    return out


def _sampled_rows(lib, scen):
    """Summary rows of sampled-data runs (odin.metrics.summary_row); a failed run raises
    RuntimeError (run_chunk then retries the runs alone)."""
    rows = []
    for s in scen:
        try:
            r = sampled.simulate(s, lib, validate=False)
        except core.SimulationError as e:
            raise RuntimeError(str(e)) from e
        rows.append(metrics.summary_row(r, TOL))
    return rows


def _integrate(lib, scen, threads=None):
    """Summary rows for scenarios that differ only in initial conditions, loads and gains."""
    so = scen[0].solver
    if integrate.choose(so.feedback, so.integrator, lib.backend) in ("dop853", "adams", "bdf"):
        return _integrate_dop853(lib, scen, threads)
    n = len(scen)
    pipe = _pipeline(lib, scen[0])
    fname, dname, grid, segs = pipe[:4]
    args = [core.initial_states(lib, scen).T]
    args += [np.column_stack([core.parameter_vector(lib, fname, s, cmd, tau_rd) for s in scen])
             for _, _, cmd, tau_rd in segs]
    args += [np.column_stack([core.parameter_vector(lib, dname, s, cmd, tau_rd) for s in scen])
             for _, _, cmd, tau_rd in segs]
    emax, thmin, thmax, peak, ms, tlmin, tlmax, nonfinite = (
        np.array(o) for o in _mapped(pipe, n, threads)(*args))
    if not (np.all(np.isfinite(emax)) and np.all(np.isfinite(peak))):
        raise RuntimeError("non-finite state")
    if not np.all(np.isfinite(nonfinite)):
        raise RuntimeError("non-finite diagnostics")
    return _rows(scen, grid, emax[0].reshape(n, len(grid)), thmin.T, thmax.T, peak.T, ms.T,
                 tlmin.T, tlmax.T)


BLOCK = 8   # runs per C call of a thread in _integrate_dop853
# the arrays of a block (the samples of BLOCK runs, with and without the initial states, and
# their diagnostics), reused by the next block of any thread: fresh arrays of this size come
# as new pages from the kernel every time, a tenth of the sweep's time. A set larger than
# POOLED_BYTES is not kept (its runs are long: the pages are a small part of their time), and
# a sweep empties the pool when it ends (_release_buffers), so none is held after it (a Dask
# worker's process keeps at most one set per thread between its tasks)
_BUFFERS = queue.SimpleQueue()
POOLED_BYTES = 32 * 2**20


def _release_buffers():
    while True:
        try:
            _BUFFERS.get_nowait()
        except queue.Empty:
            return


def _buffer(shape_x, shape_d):
    """(xout, X, diagnostics) arrays for a block of runs: a reused set when one of these
    shapes is free, else a new one."""
    try:
        buf = _BUFFERS.get_nowait()
    except queue.Empty:
        buf = None
    if buf is None or buf[1].shape != shape_x or buf[2].shape != shape_d:
        m, ns, n = shape_x
        buf = (np.empty((m, ns - 1, n)), np.empty(shape_x), np.empty(shape_d))
    return buf


def _integrate_dop853(lib, scen, threads=None):
    """The same rows by odin.integrate's dop853 (or adams or bdf, when chosen): each thread
    runs a batch of whole runs in one C call (bdf: one per run), then the diagnostics at
    every sample in another (the GIL is released)."""
    from concurrent.futures import ThreadPoolExecutor
    s0 = scen[0]
    so = s0.solver
    fname = ("ode_" if so.plant == "reduced" else "ode_full_") + params.SUFFIX[so.feedback]
    dname = f"ode_{params.SUFFIX[so.feedback]}"
    grid, segs = core.output_grid(s0), core.segments(s0)
    tseg = [segs[0][0]] + [b for _, b, _, _ in segs]
    method = integrate.choose(so.feedback, so.integrator, lib.backend)
    dop = {"adams": integrate.adams, "bdf": integrate.bdf}.get(method, integrate.dop853)(
        lib, fname)
    diag = integrate.at_samples(lib, f"diagnostics_{params.SUFFIX[so.feedback]}")
    which = np.minimum(np.searchsorted(tseg[1:], grid, side="left"), len(segs) - 1)
    x0s = core.initial_states(lib, scen)
    P = np.array([[core.parameter_vector(lib, fname, s, c, r) for _, _, c, r in segs]
                  for s in scen])
    Pd = np.array([[core.parameter_vector(lib, dname, s, c, r) for _, _, c, r in segs]
                   for s in scen])
    n, ns, nseg = len(scen), len(grid), len(segs)
    late = grid >= grid[-1] / 2 - 1e-9      # the second half, as in _pipeline

    def block(sl):
        m = sl.stop - sl.start
        buf = _buffer((m, ns, dop.n), (m * ns, int(diag.out_sizes.sum())))
        xout, _, codes = dop.batch(x0s[sl], tseg, P[sl], grid[1:], so.rtol, so.atol,
                                   so.max_num_steps, so.integrator == "auto", out=buf[0])
        X = buf[1]
        X[:, 0], X[:, 1:] = x0s[sl], xout
        X = X.reshape(-1, dop.n)
        seg = (np.arange(m)[:, None] * nseg + which[None, :]).ravel()
        out = diag(X, Pd[sl].reshape(m * nseg, -1), seg, out=buf[2])
        # largest and smallest values over the samples (exact in any order: a column at a
        # time and the samples last, where numpy's reductions are fast)
        errs = out["errors"]
        e = np.abs(errs[:, 0])
        for c in range(1, errs.shape[1]):
            np.maximum(e, np.abs(errs[:, c]), out=e)
        e = e.reshape(m, ns)
        th = np.ascontiguousarray(out["tau_hat"].reshape(m, ns, -1).transpose(0, 2, 1))
        peak = np.abs(np.ascontiguousarray(out["tau"].reshape(m, ns, -1).transpose(0, 2, 1)))
        # robustness columns over the second half, as _pipeline computes them
        # (run by run on contiguous rows: a reduction over a batch axis may round differently
        # with the batch's size, and a run's row must not depend on its chunk)
        el = errs.reshape(m, ns, -1)[:, late]
        ms = np.array([[np.ascontiguousarray(r[:, 0] ** 2 + r[:, 1] ** 2).mean(),
                        np.ascontiguousarray(r[:, 4] ** 2).mean()] for r in el])
        tl = th[:, :, late]
        rows = (codes, e, th.min(axis=2), th.max(axis=2), peak.max(axis=2), ms, tl.min(axis=2),
                tl.max(axis=2))
        if sum(a.nbytes for a in buf) <= POOLED_BYTES:
            _BUFFERS.put(buf)     # nothing returned is a view of it
        return rows

    def part(sl):
        # a thread's runs a few at a time: the samples and diagnostics of BLOCK runs stay in
        # the cache and the allocator's reach (a whole slice's arrays, tens of MB, came as
        # fresh pages from the kernel in every chunk)
        blocks = [block(slice(a, min(a + BLOCK, sl.stop)))
                  for a in range(sl.start, sl.stop, BLOCK)]
        return tuple(np.concatenate(v) for v in zip(*blocks))

    threads = _threads(n, threads)
    cuts = np.linspace(0, n, threads + 1).astype(int)
    with ThreadPoolExecutor(threads) as ex:
        parts = list(ex.map(part, [slice(a, b) for a, b in zip(cuts, cuts[1:])]))
    codes, e, thmin, thmax, peak, ms, tlmin, tlmax = (np.concatenate(v) for v in zip(*parts))
    rows = _rows(scen, grid, e, thmin, thmax, peak, ms, tlmin, tlmax)
    for k in np.nonzero(codes)[0]:
        why = f"{method}: {integrate.CODES.get(int(codes[k]), codes[k])}"
        if so.integrator != "auto":
            raise RuntimeError(why)       # run_chunk retries each run alone and reports it
        alone = scen[k].replace(solver={"integrator": "cvodes"})
        rows[k] = dict(_integrate(lib, [alone], 1)[0], status=f"ok (cvodes; {why})")
    return rows


def finished(row) -> bool:
    """True when the run's summary row is complete: status 'ok', or 'ok (cvodes; ...)' when
    auto's integrator stopped and CVODES ran the run alone (the reason in the status)."""
    return row["status"] == "ok" or row["status"].startswith("ok (")


def _rows(scen, grid, emax, thmin, thmax, peak, ms, tlmin, tlmax):
    """Summary rows from the largest |tracking error| at every sample (runs x samples), the
    smallest and largest estimates and the peak |tau_u|, |tau_r| (runs x 3, runs x 2), and
    over the second half the mean squares of ||X1e|| and psi_e and the estimates' smallest
    and largest values (runs x 2, runs x 3, runs x 3)."""
    rows = []
    for k, s in enumerate(scen):
        e = emax[k]
        b = s.bounds
        lo, hi = (np.array(v) for v in b.lo_hi())
        conv, t_settle = metrics.settling(grid, e, TOL)
        T = s.true_loads()                    # what the plant feels (the full model's too)
        L = np.array([T.tau_Eu, T.tau_Ev, T.tau_Er])
        rows.append(dict(converged=conv, t_settle=t_settle, final_max_error=float(e[-1]),
                         max_bound_excursion=metrics.excursion(lo, hi, thmin[k], thmax[k]),
                         peak_tau_u=float(peak[k, 0]),
                         peak_tau_r=float(peak[k, 1]),
                         rms_position=float(math.sqrt(ms[k, 0])),
                         rms_heading=float(math.sqrt(ms[k, 1])), time_at_limit=0.0,
                         max_load_excursion=metrics.excursion(lo, hi, L, L),
                         max_estimate_error=float(np.max([(tlmax[k] - L).max(),
                                                          (L - tlmin[k]).max()])),
                         status="ok"))
    return rows


def _chunks(n, size, start=0):
    return [list(range(a, min(n, a + size))) for a in range(start, n, size)]


def check_size(n, base):
    """Refuse a sweep whose kept rows would not fit: -n at most MAX_RUNS (ParameterError with
    the numbers and the memory they would take)."""
    if n > MAX_RUNS:
        raise params.ParameterError(
            f"-n {params.format_count(n, grouped=True)} runs exceed the cap of {MAX_RUNS:,}: "
            f"their summary rows alone would take about "
            f"{params.format_bytes(n * BYTES_PER_ROW)} of memory; split the sweep (run i is the "
            "same whatever -n is)")
    params.validate(base)   # the samples per run are capped there


def sweep(base, n, seed, radius=50.0, vary_gains=False, chunk=64, scheduler=None,
          out_csv=None, progress=True, backend="auto", into=None, ranges=(), start=0,
          head=None):
    """Run the sweep; stream rows to ``out_csv`` (a file path, or None) in run order; return
    a list with one dict per run, in run order, of its columns SUMMARY_COLUMNS (the full rows,
    COLUMNS, are what ``out_csv`` receives). ``into``, a list, receives the same dicts as they
    finish, so a caller still has them when the sweep is interrupted (KeyboardInterrupt
    propagates; the rows written to ``out_csv`` are exactly those in ``into``). ``start``,
    ``head``: a resumed sweep (resume) runs only runs start..n-1 and writes ``head`` (the
    header and the rows already done, as they were) instead of the header; ``into`` then
    holds those rows already. ``scheduler``: None (threads on this machine), a Dask
    scheduler's address, or a dask.distributed Client; ``progress``: True or False."""
    _check_sweep(n, seed, radius, chunk, start)
    if not (scheduler is None or isinstance(scheduler, str) or hasattr(scheduler, "submit")):
        raise params.ParameterError(f"montecarlo.sweep: scheduler must be None, a Dask "
                                    f"scheduler's address or a dask.distributed Client: got "
                                    f"{type(scheduler).__name__}")
    if not (into is None or hasattr(into, "extend")):
        raise params.ParameterError(f"montecarlo.sweep: into must be a list (or None): got "
                                    f"{type(into).__name__}")
    if not (isinstance(progress, (bool, np.bool_)) or params.is_whole(progress)
            and progress in (0, 1)):
        raise params.ParameterError(f"montecarlo.sweep: progress must be True or False: got "
                                    f"{progress!r}")
    check_vary_gains(base, vary_gains)
    check_size(n, base)
    if ranges:   # the ranges' corners decide every drawn run (check_draw_ranges)
        ranges = _checked_ranges(ranges)
        check_draw_ranges(Draws(base, seed, radius, vary_gains, draws=ranges))
    if base.solver.integrator == "rodas":
        raise params.ParameterError("solver.integrator = rodas (--integrator rodas) runs the "
                                    "continuous loop only; the Monte Carlo takes auto, cvodes, "
                                    "dop853, adams or bdf")
    if out_csv is not None:     # last: nothing made for a sweep refused above
        _check_out_csv(out_csv)
    with errors.watching_sigint():
        return _sweep(base, n, seed, radius, vary_gains, chunk, scheduler, out_csv, progress,
                      backend, [] if into is None else into, ranges, start, head)


def _check_out_csv(path):
    """sweep's out_csv, which it opens and writes in place: a path (errors.check_path), not
    a folder, in a folder that exists, and writable there (ParameterError naming it)."""
    where = "montecarlo.sweep: out_csv"
    errors.check_path(path, where)
    path = pathlib.Path(path)
    if path.is_dir():
        raise params.ParameterError(f"{where} {path}: is a folder; give a file name")
    folder = path.absolute().parent
    if not folder.is_dir():
        raise params.ParameterError(f"{where} {path}: its folder {folder} does not exist; "
                                    "make it first")
    if not os.access(path if path.exists() else folder, os.W_OK):
        raise params.ParameterError(f"{where} {path}: "
                                    + ("the file is not writable" if path.exists() else
                                       f"its folder {folder} is not writable"))


K2_MIN = 50.0    #: N, the smallest K2 (k21 = k22) vary_gains draws


def _k2_terms(base):
    """(tau_Eu^max, tau_Ev^max, the smallest |tau_ud| the reference commands) of (47)."""
    eu, ev = base.bounds.tau_El_max()
    return eu, ev, min(abs(t) for t in base.reference.tau_ud_values())


def k2_max(base) -> float:
    """The largest K2 = k21 = k22 vary_gains draws: 90 % of the smallest |tau_ud| the reference
    commands in place of |tau_ud| in (47), ||(K2 + tau_Eu^max, K2 + tau_Ev^max)|| = 0.9 |tau_ud|
    (nan when no K2 >= 0 satisfies it)."""
    eu, ev, tud = _k2_terms(base)
    disc = (eu + ev) ** 2 - 2 * (eu**2 + ev**2 - (0.9 * tud) ** 2)
    return (-(eu + ev) + math.sqrt(disc)) / 2 if disc >= 0 else math.nan


def check_vary_gains(base, vary_gains):
    """vary_gains must be a bool, and with it (47) must leave room for K2 above K2_MIN: a
    ParameterError naming |tau_ud|, the bounds and the largest K2 otherwise (rng.uniform's
    'high - low < 0' was the message)."""
    if not isinstance(vary_gains, (bool, np.bool_)):
        raise params.ParameterError(f"montecarlo.sweep: vary_gains must be True or False: got "
                                    f"{vary_gains!r}")
    if not vary_gains:
        return
    top = k2_max(base)
    if not top > K2_MIN:
        eu, ev, tud = _k2_terms(base)
        raise params.ParameterError(
            f"vary_gains (--vary-gains) draws K2 = k21 = k22 uniform in [{K2_MIN:g}, K2max] N, "
            f"K2max the largest K2 with ||(K2 + {eu:g}, K2 + {ev:g})|| = 0.9 |tau_ud| = {0.9 * tud:g} N "
            f"(90 % of (47) at the smallest |tau_ud| = {tud:g} N): here K2max = {top:.6g} N, "
            f"not above {K2_MIN:g}; raise tau_ud, narrow the load bounds, or sweep without "
            "--vary-gains")


def _check_sweep(n, seed, radius, chunk, start):
    """sweep's own arguments (the command checks its options the same way, by their names)."""
    for name, val, ok, need in (
            ("n", n, params.is_whole(n) and n >= 1, "a whole number >= 1"),
            ("seed", seed, params.is_whole(seed) and 0 <= seed <= params.SEED_MAX,
             f"a whole number in [0, {params.SEED_MAX}]"),
            ("chunk", chunk, params.is_whole(chunk) and chunk >= 1, "a whole number >= 1"),
            ("start", start, params.is_whole(start) and 0 <= start <= (n if params.is_whole(n) else 0),
             "a whole number in [0, n]"),
            ("radius", radius, params.is_real(radius)
             and 0 < radius <= params.MAX_MAGNITUDE, f"a number in (0, {params.MAX_MAGNITUDE:g}] m")):
        if not ok:
            raise params.ParameterError(f"montecarlo.sweep: {name} must be {need}: got {val!r}")


def _checked_ranges(ranges):
    """sweep's ``ranges`` ((group, key, lo, hi), ...) checked as parse_draws checks --draw."""
    out = []
    for item in ranges:
        if not (isinstance(item, (tuple, list)) and len(item) == 4):
            raise params.ParameterError(f"montecarlo.sweep: ranges must be (group, key, lo, hi) "
                                        f"tuples: got {item!r}")
        group, key, lo, hi = item
        where = f"montecarlo.sweep: range {item!r}"
        _check_departure_key("montecarlo.sweep: range", tuple(item), group, key)
        if not all(params.is_real(v) for v in (lo, hi)) \
                or not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise params.ParameterError(f"{where}: needs finite lo <= hi")
        out.append((group, key, float(lo), float(hi)))
    return tuple(out)


def _connect(scheduler):
    import gc

    from dask.distributed import Client
    from distributed.comm.addressing import parse_address
    from distributed.comm.registry import backends

    def refuse(why):
        return errors.InputError(f"--scheduler {scheduler!r}: cannot reach a Dask scheduler "
                                 f"there ({why}); check the address (tcp://host:port)")
    # a malformed address is refused before a Client exists: a half-built Client that fails
    # later closes itself from the garbage collector and can deadlock the next one
    try:
        scheme, _ = parse_address(scheduler, strict=True)
    except (ValueError, TypeError) as e:
        raise refuse(str(e).splitlines()[0]) from None
    if scheme not in backends:
        raise refuse(f"unknown protocol {scheme!r}; Dask knows {', '.join(sorted(backends))}")
    try:
        return Client(scheduler, timeout=CONNECT_TIMEOUT)
    except (OSError, ValueError, TypeError) as e:
        why = str(e).splitlines()[0]
    gc.collect()    # let the failed Client close itself now, outside any other Client's start
    raise refuse(why)


def _sweep(base, n, seed, radius, vary_gains, chunk, scheduler, out_csv, progress, backend,
           kept, ranges=(), start=0, head=None):
    from .progress import Progress
    args = (_as_dict(base),)
    chunks = _chunks(n, chunk, start)
    own = isinstance(scheduler, str)
    client = _connect(scheduler) if own else scheduler   # before any file is opened
    writer, fh = None, None
    if out_csv is not None:
        fh = open(out_csv, "w", newline="")
        # the drawn departure values after the fixed columns, one column per range
        writer = csv.DictWriter(fh, fieldnames=COLUMNS + tuple(f"{g}.{k}"
                                                               for g, k, _, _ in ranges),
                                lineterminator="\n")   # as every CSV of odin, and the kept
        # rows of a resumed set (read back as text) are written as they were read
        if head is None:
            writer.writeheader()
        else:
            fh.write(head)
    pending, next_chunk = {}, 0
    bar = Progress(n, "montecarlo", "run", enabled=progress)
    bar.update(start)

    def emit(k, rows):
        nonlocal next_chunk
        pending[k] = rows
        while next_chunk in pending:   # write in run order, whatever order chunks finish in
            # a Ctrl-C or SIGTERM waits until the chunk is both in the file and in ``kept``:
            # between the two, the file held rows that the count of rows written did not
            with errors.deferred_sigint():
                done = pending.pop(next_chunk)
                for row in done:
                    if writer:
                        writer.writerow(row)
                if fh:
                    fh.flush()             # the file holds whole chunks only, like ``kept``
                kept.extend({c: row[c] for c in SUMMARY_COLUMNS} for row in done)
                next_chunk += 1
        bar.update(len(rows))

    sig, be = base.solver.saturation, backend
    try:
        if client is None:
            for k, idx in enumerate(chunks):
                emit(k, run_chunk(*args, idx, seed, radius, vary_gains, sig, be, ranges))
        else:
            from dask.distributed import as_completed
            # one thread per task: Dask's workers and their threads are the parallelism
            futs = {client.submit(run_chunk, *args, idx, seed, radius, vary_gains, sig, be,
                                  ranges, 1, pure=False): k for k, idx in enumerate(chunks)}
            with _quiet_distributed(), _scheduler_lost(scheduler if own else client):
                for fut in as_completed(futs):
                    emit(futs[fut], fut.result())
    finally:
        _release_buffers()
        bar.close()
        if fh:
            fh.close()
        if own and client is not None:
            with _quiet_distributed():
                client.close()
    return kept


class SchedulerLost(errors.RunError):
    """The Dask scheduler (or the connection to it) went away during a sweep."""


@contextlib.contextmanager
def _scheduler_lost(where):
    """SchedulerLost instead of what distributed raises when the scheduler is gone: a future
    cancelled (FutureCancelledError), the connection closed (CommClosedError). A worker's own
    error passes through."""
    import asyncio
    import concurrent.futures
    from distributed.comm.core import CommClosedError
    try:
        yield
    except (concurrent.futures.CancelledError, asyncio.CancelledError, CommClosedError) as e:
        why = " ".join(str(e).split()) or "no message"
        where = getattr(where, "scheduler", None) and where.scheduler.address or where
        raise SchedulerLost(f"the Dask scheduler {str(where)!r} was lost during the sweep "
                            f"({type(e).__name__}: {why[:160]}); restart it and run the "
                            "sweep again (run i is the same whatever -n is)") from None


@contextlib.contextmanager
def _quiet_distributed():
    """distributed logs its own tracebacks (a lost scheduler, a closed connection) on stderr;
    during the sweep they are kept back (the sweep reports the failure in one line)."""
    import logging
    # distributed gives its child loggers (distributed.client, ...) levels of their own, so
    # each is quietened, not only the parent
    names = [n for n in list(logging.root.manager.loggerDict)
             if n.split(".")[0] in ("distributed", "tornado", "asyncio")]
    loggers = [logging.getLogger(n) for n in set(names) | {"distributed", "tornado", "asyncio"}]
    saved = [(lg, lg.level) for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        for lg, level in saved:
            lg.setLevel(level)


def _as_dict(s):
    d = s.as_dict()
    for g in ("reference", "initial"):
        for k, v in d[g].items():
            if isinstance(v, tuple):
                d[g][k] = [list(x) if isinstance(x, tuple) else x for x in v]
    return d


def figure(rows, path, horizon):
    """Outcome over initial position and over (distance, initial heading), coloured by the
    settling time (colour bar), red crosses where a run did not converge; histogram of the
    settling times."""
    from . import plots   # noqa: F401 - selects the Agg backend
    import matplotlib.pyplot as plt
    x = np.array([r["x0"] for r in rows])
    y = np.array([r["y0"] for r in rows])
    psi = np.array([r["psi0"] for r in rows])
    conv = np.array([r["converged"] for r in rows], dtype=bool)
    ts = np.array([r["t_settle"] for r in rows], dtype=float)
    fig, ax = plt.subplots(1, 3, figsize=(17, 5), layout="constrained",
                           gridspec_kw={"width_ratios": [1, 1, 0.8]})
    vmax = max(float(np.nanmax(ts[conv])) if conv.any() else horizon, 1e-9)
    for a, (u, v, xl, yl) in zip(ax[:2], (
            (x, y, "$x(0)$ (m)", "$y(0)$ (m)"),
            (np.hypot(x, y), psi, "distance from the reference's start (m)",
             r"$\psi(0)$ (rad)"))):
        sc = a.scatter(u[conv], v[conv], s=7, c=ts[conv], cmap="viridis", vmin=0, vmax=vmax,
                       label="converged")
        a.scatter(u[~conv], v[~conv], s=16, c="tab:red", marker="x",
                  label=f"not converged within {horizon:g} s")
        a.set_xlabel(xl), a.set_ylabel(yl), a.legend(fontsize=8, loc="upper right")
        a.grid(True, alpha=0.35)
    ax[0].set_aspect("equal", adjustable="datalim")
    fig.colorbar(sc, ax=list(ax[:2]), label=f"settling time: every tracking error < {TOL:g} "
                 "from then on (s)", shrink=0.9, pad=0.02)
    ax[0].set_title("outcome over initial position", fontsize=10)
    ax[1].set_title("outcome over distance and initial heading", fontsize=10)
    ax[2].hist(ts[conv], bins=40, color="tab:blue")
    ax[2].set_xlabel("settling time (s)")
    ax[2].set_ylabel("runs"), ax[2].grid(True, alpha=0.35)
    ax[2].set_title(f"settling times: {int(conv.sum())} of {len(rows)} runs converged "
                    f"within {horizon:g} s", fontsize=10)
    fig.savefig(path, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    errors.not_a_command("odin.montecarlo", "odin montecarlo")
