"""odin montecarlo (python -m odin.montecarlo): test the global tracking claim on many random runs.

Each run draws an initial position in a disc around the reference's start, an initial heading
in [-3 pi, 3 pi] (errors beyond +-pi are the interesting global cases), initial velocities,
true loads uniformly inside their bounds (8) and, with --vary-gains, gains that satisfy (47).
Run i is drawn from its own seed sequence (seed, i), so it is the same whatever -n is and
wherever it runs. Runs are integrated in chunks by a mapped CVODES integrator (CasADi
Function.map with threads on all cores) or, with --scheduler, on a Dask cluster; only one
summary row per run is kept (streamed to summary.csv), never the trajectories.
"""
from __future__ import annotations

import argparse
import csv
import math
import os
import pathlib
import sys
import textwrap
import time

import casadi as ca
import numpy as np

from . import cli, core, errors, integrate, loader, params, sampled, scenario as scenario_mod

TOL = 1e-3   # "converged": every tracking error below this from some time on
MAX_RUNS = 10_000_000     # runs a sweep may ask for: one summary row each is kept in memory
BYTES_PER_ROW = 1_200     # a kept row (a dict of 9 values), measured with tracemalloc
CONNECT_TIMEOUT = 10.0    # s, to reach a --scheduler before it is called unreachable
SUMMARY_FILES = ("summary.csv", "montecarlo.png", "metadata.json")
COLUMNS = ("run", "x0", "y0", "psi0", "u0", "v0", "r0", "tau_Eu", "tau_Ev", "tau_Er", "k11",
           "k21", "k3", "k4", "converged", "t_settle", "final_max_error",
           "max_bound_excursion", "peak_tau_u", "peak_tau_r", "rms_position", "rms_heading",
           "time_at_limit", "max_load_excursion", "max_estimate_error", "status")
# the robustness columns (odin.departures.metrics), over the second half of each run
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
        if self.vary_gains:
            # K2 up to 90 % of what (47) admits, K1, k3, k4 log-uniform around the fast preset
            eu, ev = b.tau_El_max()
            tud = min(abs(t) for t in self.base.reference.tau_ud_values())
            # largest k with ||(k + eu, k + ev)|| = 0.9 tud
            k2max = (-(eu + ev) + math.sqrt((eu + ev) ** 2 - 2 * (eu**2 + ev**2 - (0.9 * tud) ** 2))) / 2
            k1 = math.exp(rng.uniform(math.log(0.2), math.log(2.0)))
            k2 = rng.uniform(50.0, k2max)
            k3 = math.exp(rng.uniform(math.log(1.0), math.log(20.0)))
            k4 = math.exp(rng.uniform(math.log(1.0), math.log(30.0)))
            changes["gains"] = {"k11": k1, "k12": k1, "k21": k2, "k22": k2, "k3": k3, "k4": k4}
        # departures: each drawn value uniform in its range, drawn after the draws above (a
        # sweep without --draw is unchanged); noise and sea seeds of their own per run
        for group, key, lo, hi in self.draws:
            changes.setdefault(group, {})[key] = rng.uniform(lo, hi)
        if params.departures_active(self.base.replace(**changes)):
            for group in ("sensors", "sea"):
                changes.setdefault(group, {})["seed"] = int(rng.integers(2 ** 31))
        return self.base.replace(**changes)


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


_WORKER = {}


def _pipeline(lib, s):
    """One CasADi function for a whole run: (x0, p of each segment for the loop, p of each
    segment for the diagnostics) -> (largest |tracking error| at every output sample, smallest
    and largest estimates, peak |tau_u| and |tau_r|). It chains CVODES over the segments and
    the diagnostics over the samples, so a mapped call runs whole runs in C++ threads."""
    key = (lib.sigma, lib.backend, s.solver.feedback, s.solver.plant, s.solver.t_final,
           s.solver.dt, s.solver.rtol, s.solver.atol, s.solver.max_num_steps,
           tuple(core.segments(s)))
    if key in _WORKER:
        return _WORKER[key]
    so = s.solver
    fname = f"ode_{so.feedback}" if so.plant == "reduced" else f"ode_full_{so.feedback}"
    dname = f"ode_{so.feedback}"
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
    D = lib.function(f"diagnostics_{so.feedback}")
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
    run = ca.Function("run", [x0] + ps + pd, [emax, thmin, thmax, peak, ms, tlmin, tlmax])
    _WORKER[key] = (fname, dname, grid, segs, run, {})
    return _WORKER[key]


def _mapped(pipe, n):
    run, maps = pipe[4], pipe[5]
    if n not in maps:
        maps[n] = run.map(n, "thread", min(n, os.cpu_count() or 1)) if n > 1 else run
    return maps[n]


def run_chunk(base_dict, indices, seed, radius, vary_gains, sigma, backend, ranges=()):
    """Integrate runs ``indices`` of a sweep; return their summary rows (dicts). Runs that make
    the integrator fail are retried alone and reported with their error."""
    base = scenario_mod.from_dict(base_dict)
    lib = loader.library(sigma, backend)
    draws = Draws(base, seed, radius, vary_gains, draws=ranges)
    scen = [draws.scenario(i) for i in indices]
    # the sampled-data loop (controller.sample_time) runs each scenario through odin.sampled
    rows_of = (_integrate if base.controller.sample_time is None else
               lambda lib, scen: sampled.summary_rows(lib, scen, TOL))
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


def _integrate(lib, scen):
    """Summary rows for scenarios that differ only in initial conditions, loads and gains."""
    so = scen[0].solver
    if integrate.choose(so.feedback, so.integrator, lib.backend) == "dop853":
        return _integrate_dop853(lib, scen)
    n = len(scen)
    pipe = _pipeline(lib, scen[0])
    fname, dname, grid, segs = pipe[:4]
    args = [np.column_stack([core.initial_state(lib, s) for s in scen])]
    args += [np.column_stack([core.parameter_vector(lib, fname, s, cmd, tau_rd) for s in scen])
             for _, _, cmd, tau_rd in segs]
    args += [np.column_stack([core.parameter_vector(lib, dname, s, cmd, tau_rd) for s in scen])
             for _, _, cmd, tau_rd in segs]
    emax, thmin, thmax, peak, ms, tlmin, tlmax = (np.array(o) for o in
                                                  _mapped(pipe, n)(*args))
    if not (np.all(np.isfinite(emax)) and np.all(np.isfinite(peak))):
        raise RuntimeError("non-finite state")
    return _rows(scen, grid, emax[0].reshape(n, len(grid)), thmin.T, thmax.T, peak.T, ms.T,
                 tlmin.T, tlmax.T)


def _integrate_dop853(lib, scen):
    """The same rows by odin.integrate's dop853: each thread runs a batch of whole runs in
    one C call, then the diagnostics at every sample in another (the GIL is released)."""
    from concurrent.futures import ThreadPoolExecutor
    s0 = scen[0]
    so = s0.solver
    fname = f"ode_{so.feedback}" if so.plant == "reduced" else f"ode_full_{so.feedback}"
    dname = f"ode_{so.feedback}"
    grid, segs = core.output_grid(s0), core.segments(s0)
    tseg = [segs[0][0]] + [b for _, b, _, _ in segs]
    dop = integrate.dop853(lib, fname)
    diag = integrate.at_samples(lib, f"diagnostics_{so.feedback}")
    which = np.minimum(np.searchsorted(tseg[1:], grid, side="left"), len(segs) - 1)
    x0s = np.array([core.initial_state(lib, s) for s in scen])
    P = np.array([[core.parameter_vector(lib, fname, s, c, r) for _, _, c, r in segs]
                  for s in scen])
    Pd = np.array([[core.parameter_vector(lib, dname, s, c, r) for _, _, c, r in segs]
                   for s in scen])
    n, ns, nseg = len(scen), len(grid), len(segs)
    late = grid >= grid[-1] / 2 - 1e-9      # the second half, as in _pipeline

    def part(sl):
        xout, _, codes = dop.batch(x0s[sl], tseg, P[sl], grid[1:], so.rtol, so.atol,
                                   so.max_num_steps, so.integrator == "auto")
        X = np.concatenate([x0s[sl, None, :], xout], axis=1).reshape(-1, dop.n)
        m = len(codes)
        seg = (np.arange(m)[:, None] * nseg + which[None, :]).ravel()
        out = diag(X, Pd[sl].reshape(m * nseg, -1), seg)
        e = np.abs(out["errors"]).max(axis=1).reshape(m, ns)
        th = out["tau_hat"].reshape(m, ns, -1)
        peak = np.abs(out["tau"]).reshape(m, ns, -1).max(axis=1)
        # robustness columns over the second half, as _pipeline computes them
        # (run by run on contiguous rows: a reduction over a batch axis may round differently
        # with the batch's size, and a run's row must not depend on its chunk)
        el = out["errors"].reshape(m, ns, -1)[:, late]
        ms = np.array([[np.ascontiguousarray(r[:, 0] ** 2 + r[:, 1] ** 2).mean(),
                        np.ascontiguousarray(r[:, 4] ** 2).mean()] for r in el])
        tl = th[:, late]
        return codes, e, th.min(axis=1), th.max(axis=1), peak, ms, tl.min(axis=1), tl.max(axis=1)

    threads = max(1, min(n, os.cpu_count() or 1))
    cuts = np.linspace(0, n, threads + 1).astype(int)
    with ThreadPoolExecutor(threads) as ex:
        parts = list(ex.map(part, [slice(a, b) for a, b in zip(cuts, cuts[1:])]))
    codes, e, thmin, thmax, peak, ms, tlmin, tlmax = (np.concatenate(v) for v in zip(*parts))
    rows = _rows(scen, grid, e, thmin, thmax, peak, ms, tlmin, tlmax)
    for k in np.nonzero(codes)[0]:
        why = f"dop853: {integrate.CODES.get(int(codes[k]), codes[k])}"
        if so.integrator != "auto":
            raise RuntimeError(why)       # run_chunk retries each run alone and reports it
        alone = scen[k].replace(solver={"integrator": "cvodes"})
        rows[k] = dict(_integrate(lib, [alone])[0], status=f"ok (cvodes; {why})")
    return rows


def _rows(scen, grid, emax, thmin, thmax, peak, ms, tlmin, tlmax):
    """Summary rows from the largest |tracking error| at every sample (runs x samples), the
    smallest and largest estimates and the peak |tau_u|, |tau_r| (runs x 3, runs x 2), and
    over the second half the mean squares of ||X1e|| and psi_e and the estimates' smallest
    and largest values (runs x 2, runs x 3, runs x 3)."""
    rows = []
    ns = len(grid)
    for k, s in enumerate(scen):
        e = emax[k]
        b = s.bounds
        lo, hi = (np.array(v) for v in b.lo_hi())
        exc = float(max(0.0, (lo - thmin[k]).max(), (thmax[k] - hi).max()))
        above = np.nonzero(~(e < TOL))[0]      # NaN counts as above: never converged
        conv = bool(len(above) == 0 or above[-1] + 1 < ns)
        t_settle = 0.0 if len(above) == 0 else (float(grid[above[-1] + 1]) if conv else math.nan)
        L = np.array([s.loads.tau_Eu, s.loads.tau_Ev, s.loads.tau_Er])
        rows.append(dict(converged=conv, t_settle=t_settle, final_max_error=float(e[-1]),
                         max_bound_excursion=exc, peak_tau_u=float(peak[k, 0]),
                         peak_tau_r=float(peak[k, 1]),
                         rms_position=float(math.sqrt(ms[k, 0])),
                         rms_heading=float(math.sqrt(ms[k, 1])), time_at_limit=0.0,
                         max_load_excursion=float(max(0.0, (lo - L).max(), (L - hi).max())),
                         max_estimate_error=float(max((tlmax[k] - L).max(),
                                                      (L - tlmin[k]).max())),
                         status="ok"))
    return rows


def _chunks(n, size):
    return [list(range(a, min(n, a + size))) for a in range(0, n, size)]


def check_size(n, base):
    """Refuse a sweep whose kept rows would not fit: -n at most MAX_RUNS (ParameterError with
    the numbers and the memory they would take)."""
    if n > MAX_RUNS:
        raise params.ParameterError(
            f"-n {n:,} runs exceed the cap of {MAX_RUNS:,}: their summary rows alone would take "
            f"about {params.format_bytes(n * BYTES_PER_ROW)} of memory; split the sweep "
            "(run i is the same whatever -n is)")
    params.validate(base)   # the samples per run are capped there


def sweep(base, n, seed, radius=50.0, vary_gains=False, chunk=64, scheduler=None,
          out_csv=None, progress=True, backend="auto", into=None, ranges=()):
    """Run the sweep; stream rows to ``out_csv`` in run order; return a list of the rows'
    (run, converged, t_settle, final_max_error) and counts (the full rows stay on disk).
    ``into``, a list, receives the same rows as they finish, so a caller still has them
    when the sweep is interrupted (KeyboardInterrupt propagates; the rows written to
    ``out_csv`` are exactly those in ``into``)."""
    check_size(n, base)
    if base.solver.integrator == "rodas":
        raise params.ParameterError("solver.integrator = rodas (--integrator rodas) runs the "
                                    "continuous loop only; the Monte Carlo takes auto, cvodes "
                                    "or dop853")
    with errors.watching_sigint():
        return _sweep(base, n, seed, radius, vary_gains, chunk, scheduler, out_csv, progress,
                      backend, [] if into is None else into, ranges)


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
           kept, ranges=()):
    from tqdm import tqdm
    args = (_as_dict(base),)
    chunks = _chunks(n, chunk)
    own = isinstance(scheduler, str)
    client = _connect(scheduler) if own else scheduler   # before any file is opened
    writer, fh = None, None
    if out_csv is not None:
        fh = open(out_csv, "w", newline="")
        # the drawn departure values after the fixed columns, one column per range
        writer = csv.DictWriter(fh, fieldnames=COLUMNS + tuple(f"{g}.{k}"
                                                               for g, k, _, _ in ranges))
        writer.writeheader()
    pending, next_chunk = {}, 0
    bar = tqdm(total=n, unit="run", disable=not progress, file=sys.stderr)

    def emit(k, rows):
        nonlocal next_chunk
        pending[k] = rows
        while next_chunk in pending:   # write in run order, whatever order chunks finish in
            done = pending.pop(next_chunk)
            for row in done:
                if writer:
                    writer.writerow(row)
            if fh:
                fh.flush()             # the file holds whole chunks only, like ``kept``
            kept.extend({c: row[c] for c in ("run", "x0", "y0", "psi0", "converged",
                                             "t_settle", "final_max_error",
                                             "max_bound_excursion", "status")}
                        for row in done)
            next_chunk += 1
        bar.update(len(rows))

    sig, be = base.solver.sigma, backend
    try:
        if client is None:
            for k, idx in enumerate(chunks):
                emit(k, run_chunk(*args, idx, seed, radius, vary_gains, sig, be, ranges))
        else:
            from dask.distributed import as_completed
            futs = {client.submit(run_chunk, *args, idx, seed, radius, vary_gains, sig, be,
                                  ranges, pure=False): k for k, idx in enumerate(chunks)}
            for fut in as_completed(futs):
                emit(futs[fut], fut.result())
    finally:
        bar.close()
        if fh:
            fh.close()
        if own and client is not None:
            client.close()
    return kept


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


def configure(p):
    """The options of `odin montecarlo` (and `python -m odin.montecarlo`)."""
    p.epilog = textwrap.fill("Worst cases are printed with the command that re-runs each alone (--rerun I "
                "with the same -n, --seed and options). Writes summary.csv, montecarlo.png "
                "(unless --no-plot) and metadata.json into --out.")
    p.add_argument("-n", type=int, default=1000, help="number of runs (default 1000)")
    cli.shared(p, "seed", "preset", "scenario", "feedback", "plant", "sigma", "t_final", "dt",
               "rtol", "atol", "integrator", "sample_time", "substeps", "departure", "draw",
               "backend", "out",
               "no_plot", base="fast",
               base_note=" (not the paper's: with its K2 = I no run converges within 60 s, "
                         "see odin gains check)")
    # the option's name before the shared vocabulary; same meaning as --t-final
    p.add_argument("--horizon", dest="t_final", type=float, help=argparse.SUPPRESS)
    p.add_argument("--radius", type=float, default=50.0,
                   help="initial positions uniform in a disc of this radius, m (default 50)")
    p.add_argument("--vary-gains", action="store_true",
                   help="also draw K1, K2 (satisfying (47)), k3, k4")
    p.add_argument("--chunk", type=int, default=64, help="runs per mapped integrator call "
                                                         "(default 64)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on the Dask distributed cluster at ADDRESS (extra 'dask')")
    p.add_argument("--worst", type=int, default=5, help="worst cases to list (default 5)")
    p.add_argument("--rerun", type=int, metavar="I",
                   help="re-run run I alone with full output (time series, Fig. 2) in --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    return p


def _rerun_options(a):
    """The options that define the sweep, as the command line that repeats them."""
    opts = [f"-n {a.n}", f"--seed {a.seed}", f"--radius {a.radius:g}"]
    for name in ("preset", "scenario", "feedback", "plant", "sigma", "t_final", "dt", "rtol",
                 "atol", "sample_time", "substeps"):
        v = getattr(a, name)
        if v is not None:
            opts.append(f"--{name.replace('_', '-')} {v:g}" if isinstance(v, float)
                        else f"--{name.replace('_', '-')} {v}")
    if a.vary_gains:
        opts.append("--vary-gains")
    opts += [f"--departure {d}" for d in (a.departure or ())]
    opts += [f"--draw {d}" for d in (a.draw or ())]
    return " ".join(opts)


def _ranges(a):
    """Departure ranges: the scenario file's [draws] table, then --draw (which wins)."""
    items = []
    if getattr(a, "scenario", None) is not None:
        items += scenario_mod.load_draws(cli.scenario_path(a.scenario))
    items += list(a.draw or ())
    merged = {}
    for g, k, lo, hi in parse_draws(items):
        merged[(g, k)] = (g, k, lo, hi)
    return tuple(merged.values())


def run(a):
    for name, cond in (("-n", a.n >= 1), ("--radius", 0 < a.radius < math.inf),
                       ("--chunk", a.chunk >= 1), ("--seed", a.seed >= 0)):
        if not cond:
            raise params.ParameterError(f"{name} is out of range: -n {a.n} >= 1, --radius "
                                        f"{a.radius} > 0, --chunk {a.chunk} >= 1, --seed "
                                        f"{a.seed} >= 0")
    base = cli.scenario(a)
    check_size(a.n, base)
    ranges = _ranges(a)
    if ranges:   # a drawn run must be valid too (e.g. noise needs --sample-time)
        params.validate(Draws(base, a.seed, a.radius, a.vary_gains, draws=ranges).scenario(0))
    if a.rerun is not None and not 0 <= a.rerun < a.n:
        raise params.ParameterError(f"--rerun {a.rerun} is not a run of -n {a.n}")
    horizon = base.solver.t_final
    out = cli.outdir(a)
    from . import output
    if a.rerun is not None:
        from . import sim
        s = Draws(base, a.seed, a.radius, a.vary_gains, draws=ranges).scenario(a.rerun)
        toml_name = f"run{a.rerun}.toml"
        with output.OutputSet(out, owns=output.SIM_FILES + (toml_name,)) as o:
            (o.dir / toml_name).write_text(scenario_mod.to_toml(s))
            t0 = time.perf_counter()
            failed = None
            try:
                r = sampled.run(s, validate=False)
            except core.SimulationError as e:
                failed, r = e, e.result
            wall = time.perf_counter() - t0
            names = [p.name for p in output.write_files(r, o.dir)]
            if not a.no_plot:
                from . import plots
                fig = plots.fig2(r, plots.title(s, f"Monte Carlo run {a.rerun}"))
                names += [pathlib.Path(p).name for p in plots.save(fig, o.dir / "fig2")]
            requested, completed = output.run_progress(r)
            final = o.commit(cli.metadata(a, **output.metadata(r, wall), rerun=a.rerun),
                             r.complete, requested, completed)
        print(sim.summary(r, wall))
        print("wrote " + ", ".join(str(final / n) for n in names + [output.METADATA, toml_name]))
        if failed is not None:
            raise errors.RunError(f"{failed} (kept in {final})")
        return 0
    if a.scheduler:
        try:
            import dask.distributed  # noqa: F401
        except ImportError:
            raise errors.InputError("--scheduler needs the 'dask' extra: "
                                    "pip install -e '.[dask]'") from None
    so = base.solver
    meta = cli.metadata(a, n_requested=a.n, seed=a.seed, radius_m=a.radius,
                        horizon_s=so.t_final, dt_s=so.dt, rtol=so.rtol, atol=so.atol,
                        vary_gains=a.vary_gains, scheduler=a.scheduler,
                        draws=[list(r) for r in ranges],
                        scenario=base.as_dict())
    # --out is checked before any run; summary.csv is streamed into a temporary folder beside
    # it and replaces the previous summary only when complete
    with output.OutputSet(out, owns=SUMMARY_FILES) as o:
        t0 = time.perf_counter()
        rows = []
        try:
            sweep(base, a.n, a.seed, a.radius, a.vary_gains, a.chunk, a.scheduler,
                  o.dir / "summary.csv", not a.no_progress, a.backend, into=rows, ranges=ranges)
        except KeyboardInterrupt:
            final = o.commit(dict(meta, rows_written=len(rows)), complete=False,
                             requested={"runs": a.n}, completed={"runs": len(rows)})
            raise errors.Interrupted(
                f"{len(rows)} of {a.n} runs had finished; their rows are kept in "
                f"{final / 'summary.csv'} (metadata.json: complete false, rows_written "
                f"{len(rows)}, seed {a.seed})"
                + ("" if final == out else f"; the complete previous results in {out} "
                   "are unchanged")) from None
        wall = time.perf_counter() - t0
        ok = [r for r in rows if r["status"] == "ok"]
        conv = [r for r in rows if r["converged"]]
        written = ["summary.csv"]
        if ok and not a.no_plot:
            figure(rows, o.dir / "montecarlo.png", horizon)
            written.append("montecarlo.png")
        final = o.commit(dict(meta, rows_written=len(rows), runs_failed=len(rows) - len(ok),
                              converged=len(conv), wall_time_s=wall),
                         complete=True, requested={"runs": a.n}, completed={"runs": len(rows)})
    if not ok:
        first = rows[0]["status"] if rows else "no run finished"
        raise errors.RunError(f"every one of the {a.n} runs failed (run 0: {first}); their "
                              f"rows are in {final / 'summary.csv'}. Try a looser --rtol, a "
                              "shorter --t-final or check the scenario's gains")
    fails = [r for r in rows if not r["status"] == "ok"]
    ts = np.array([r["t_settle"] for r in conv])
    print(f"{a.n} runs in {wall:.2f} s ({a.n / wall:.1f} runs/s): {len(conv)} converged "
          f"(every tracking error < {TOL:g} until {horizon:g} s), {a.n - len(conv)} not"
          + (f", {len(fails)} integrator failures" if fails else ""))
    if len(conv):
        print(f"settling time: median {np.median(ts):.3g} s, 95th percentile "
              f"{np.percentile(ts, 95):.3g} s, max {ts.max():.3g} s")
    exc = max(r["max_bound_excursion"] for r in ok)
    print(f"largest excursion of an estimate outside its bounds: {exc:.3g}")
    worst = sorted(rows, key=lambda r: (r["converged"], -(r["t_settle"] if r["converged"]
                                                          else r["final_max_error"])))
    opts = _rerun_options(a)
    print("worst cases:")
    for r in worst[:a.worst]:
        what = (f"settles at {r['t_settle']:.3g} s" if r["converged"] else
                f"final error {r['final_max_error']:.3g}, {r['status']}")
        rerun_dir = final / f"run{r['run']}"
        print(f"  run {r['run']}: x0 = ({r['x0']:.3g}, {r['y0']:.3g}) m, psi0 = "
              f"{r['psi0']:.3g} rad, {what}; re-run: odin montecarlo {opts} "
              f"--rerun {r['run']} --out {rerun_dir}")
    print("wrote " + ", ".join(str(final / n) for n in written + [output.METADATA]))
    return 0


def main(argv=None):
    return cli.module_main(configure, run, "python -m odin.montecarlo", "montecarlo",
                           __doc__.split("\n\n")[0], argv)


if __name__ == "__main__":
    sys.exit(main())   # main goes through the error boundary (odin.errors.run) itself
