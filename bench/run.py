"""make bench: the project's speed, measured side by side in one run, printed as tables.

1. One controller evaluation (controller_of): generated C in a C harness (ns per call), the
   same function in CasADi's virtual machine (serialized), and NumPy (sympy.lambdify).
2. The 60-s Section 6 run, output feedback and state feedback: odin's integrators (the one
   'auto' picks, CVODES, and for state feedback rodas) and core.simulate (with diagnostics and
   cost at every sample) against the peers a skilled user would pick (bench/peers.py: numba
   right-hand sides with scipy.integrate.odeint and solve_ivp LSODA, BDF, Radau and DOP853,
   numbalsoda, CasADi CVODES Adams/BDF on the jit-compiled loop, diffrax Dopri8/Kvaerno5), each
   peer's right-hand side checked against odin's at random points before it is timed, and the
   NumPy baseline of before (lambdified right-hand side and exact Jacobian with SciPy's
   drivers); the baseline is the best of them. Same tolerance, segments and output times.
   Final-state errors of every method against a tight reference (CVODES at 1e-13).
   Limits: the evaluations the integrator used x the cost of one evaluation of the generated
   right-hand side (and Jacobian) in a C harness (bench/function_bench.c); the
   method-independent limit takes the fewest evaluations of any contender that counts them.
3. The sampled-data loop (fast preset): dop853 on the plant over each period in one C call
   against CVODES restarted every period and against the peer written the obvious way (numba
   controller step, odeint per period), with the errors against tight references.
4. Monte Carlo at the default settings (fast preset, 60-s runs, dt = 0.05 s, rtol 1e-10):
   odin.montecarlo.sweep's throughput on all cores, its convergence flags and settling times
   against a tight-tolerance reference on the same draws, the batch peers (numbalsoda loop,
   diffrax vmap) on the same draws, and Dask LocalCluster 1 -> 2 workers scaling.
5. `make derive` wall time.
6. `python -m odin.sim` (the Section 6 run) end to end, with and without the figure: wall time
   of the process, medians of REPEAT interleaved pairs.
Timing: CPU time of the process (time.process_time) for the single runs, every contender
single-threaded (BLAS limited to one thread below); medians of REPEAT interleaved rounds (each
round times every contender once, in turn; for the 60-s runs each turn is a block of calls
lasting at least BLOCK, its mean per call taken, so a call of a millisecond is not measured
on cold caches while one of a hundred is not; the cold first calls are printed too). Wall
time for the Monte Carlo (2 threads), with its CPU time beside it, and for `odin.sim`.
Ratios are of medians measured in this run.
"""
import importlib.util
import os

# one BLAS thread: the SciPy baselines' linear algebra is then single-threaded like odin's,
# and process_time compares like with like
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import logging  # noqa: E402
import pathlib  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

# the baselines need the 'bench' extra: say so instead of a ModuleNotFoundError
_MISSING = [m for m in ("scipy", "sympy") if importlib.util.find_spec(m) is None]
if _MISSING:
    sys.exit(f"make bench needs the 'bench' extra ({', '.join(_MISSING)} not installed): "
             "pip install -e '.[bench]'")

import numpy as np  # noqa: E402
import sympy as sp  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import casadi as ca  # noqa: E402

from derive import closed_loop  # noqa: E402
from odin import core, integrate, loader, montecarlo, params  # noqa: E402

sys.path.insert(0, str(ROOT / "bench"))
import peers  # noqa: E402

TOL = 1e-10          # rtol = atol of every contender of the 60-s runs
TOL_REF = 1e-13      # the tight reference
# adams' tolerance whose final-state error is no larger than dop853's at TOL for every
# tolerance of the half-decade around it (docs/speed.md: the calibration)
TOL_ADAMS = 1e-12
REPEAT = 5           # interleaved rounds (medians of this many on every side)
BLOCK = 0.02         # s of CPU per contender's turn in a round of the 60-s runs (see interleaved)


def cpu(fn):
    t0 = time.process_time()
    fn()
    return time.process_time() - t0


def interleaved(contenders, repeat, block=0.0, first=None):
    """{name: median CPU time (s) per call} of ``repeat`` rounds; each round times every
    contender once, in turn, so a change of the machine's load falls on all of them alike.
    With ``block`` (s), a contender's turn is a block of k calls lasting at least that long
    (k from one calibration call, 1 for a call longer than ``block``) and its time is the
    block's mean per call: the steady cost of a call, as timeit measures it, the same rule on
    every side. ``first``: a dict that receives the median time of the first call of each
    turn (the cold call right after the other contenders ran)."""
    ks = {}
    for k, fn in contenders.items():
        ks[k] = 1 if block <= 0 else max(1, int(np.ceil(block / max(cpu(fn), 1e-6))))
    times = {k: [] for k in contenders}
    firsts = {k: [] for k in contenders}
    for _ in range(repeat):
        for k, fn in contenders.items():
            t0 = time.process_time()
            fn()
            t1 = time.process_time()
            for _ in range(ks[k] - 1):
                fn()
            firsts[k].append(t1 - t0)
            times[k].append((time.process_time() - t0) / ks[k])
    if first is not None:
        first.update({k: float(np.median(v)) for k, v in firsts.items()})
        first["calls per block"] = ks
    return {k: float(np.median(v)) for k, v in times.items()}


def rel_err(x, ref):
    return float(np.max(np.abs(x - ref) / np.maximum(np.abs(ref), 1.0)))


def compile_harness(src, d, defines):
    """bench/<src> linked with the generated C of tanh (compiled as the runtime does)."""
    gen = ROOT / "generated" / "tanh"
    obj = pathlib.Path(d) / "gen.o"
    if not obj.exists():
        flags = [f for f in loader.CFLAGS if f != "-shared"]
        subprocess.run(["cc", *flags, "-c", str(gen / "odin_tanh.c"), "-o", str(obj)],
                       check=True)
    exe = pathlib.Path(d) / ("h_" + "_".join(defines))
    subprocess.run(["cc", "-O2", "-Wall", "-Wextra", "-Werror",
                    f'-DBENCH_HEADER="{gen / "odin_tanh.h"}"', *[f"-D{x}" for x in defines],
                    str(ROOT / "bench" / src), str(obj), "-lm", "-o", str(exe)], check=True)
    return exe


def c_cost(lib, fname, x, p, d):
    """ns of CPU per call of the generated ``fname`` (ode_* or jac_ode_*) at (t = 2, x, p),
    median of 5 runs of the C harness."""
    exe = compile_harness("function_bench.c", d, [f"FN={fname}"])
    F = ca.external(fname, str(lib.path))
    vals = []
    for i in range(F.n_in()):
        name = F.name_in(i)
        vals += ([2.0] if name == "t" else list(x) if name == "x" else list(p) if name == "p"
                 else [0.0] * F.nnz_in(i))
    text = " ".join(repr(float(v)) for v in vals)
    runs = [float(subprocess.run([str(exe), "200000"], input=text, capture_output=True,
                                 text=True, check=True).stdout.split()[0]) for _ in range(5)]
    return float(np.median(runs))


def controller_inputs(lib, s):
    """Inputs of controller_of at t = 2 s of the Section 6 run (a generic point: at t = 0 the
    estimates sit at the centres and many terms vanish)."""
    r = core.simulate(s.replace(solver={"t_final": 2.0}), lib)
    x0 = r.x[-1]
    names = lib.names("ode_of", "inputs", "x")
    val = dict(zip(names, x0))
    nv = s.named_values()
    f = lambda n: [val[k] for k in lib.names("controller_of", "inputs", n)]  # noqa: E731
    return [f("meas"), f("xi"), f("ref"),
            [s.reference.tau_ud0, 0.0, 0.0, 0.0],
            [nv[k] for k in lib.names("controller_of", "inputs", "p")]]


def bench_controller(lib, s, specs, out, d):
    args = controller_inputs(lib, s)
    exe = compile_harness("controller_bench.c", d, ["CONTROLLER"])
    text = " ".join(f"{v:.17g}" for a in args for v in a)
    runs = [subprocess.run([str(exe), "2000000"], input=text, capture_output=True,
                           text=True, check=True).stdout.split("\n") for _ in range(5)]
    ns_c = float(np.median([float(r[0]) for r in runs]))
    c_out = np.array([float(v) for line in runs[0][1:] for v in line.split()])
    fs = loader.library("tanh", "serialized").function("controller_of")
    N = 20000
    fm = fs.map(N)
    big = [np.tile(np.array(a, float)[:, None], (1, N)) for a in args]
    t_vm = interleaved({"vm": lambda: fm(*big)}, 5)["vm"] / N
    t_vm_call = interleaved({"vm": lambda: [fs(*args) for _ in range(200)]}, 5)["vm"] / 200
    vm_out = np.concatenate([np.array(o).ravel() for o in fs(*args)])
    spec = specs["controller_of"]
    syms = [x for _, xs in spec[2] for x in xs]
    exprs = [e for _, es in spec[3] for e in es]
    lam = sp.lambdify(syms, exprs, modules="numpy", cse=True)
    flat = [v for a in args for v in a]
    t_np = interleaved({"np": lambda: [lam(*flat) for _ in range(200)]}, 5)["np"] / 200
    vec = [np.full(N, v) for v in flat]
    t_np_vec = interleaved({"np": lambda: lam(*vec)}, 5)["np"] / N
    np_out = np.array(lam(*flat), float)
    dev = max(np.max(np.abs(vm_out - c_out) / np.maximum(np.abs(vm_out), 1)),
              np.max(np.abs(np_out - c_out) / np.maximum(np.abs(np_out), 1)))
    out.append(("controller evaluation (observer update + control law)", [
        ("generated C, C harness (-Wall -Wextra -Werror)", f"{ns_c:.0f} ns/call", 1.0),
        ("CasADi VM (serialized), mapped over 20000 points", f"{t_vm * 1e9:.0f} ns/call",
         t_vm * 1e9 / ns_c),
        ("CasADi VM, one Python call", f"{t_vm_call * 1e9:.0f} ns/call", t_vm_call * 1e9 / ns_c),
        ("NumPy (sympy.lambdify), one call", f"{t_np * 1e9:.0f} ns/call", t_np * 1e9 / ns_c),
        ("NumPy (sympy.lambdify), vectorized over 20000 points",
         f"{t_np_vec * 1e9:.0f} ns/call", t_np_vec * 1e9 / ns_c),
    ], f"largest relative difference of the outputs between the three: {dev:.2e}"))


def numpy_loop(spec):
    """(rhs, jac) of a closed loop, lambdified from the SymPy expressions derive emits: the
    right-hand side and its exact Jacobian (sympy's jacobian of the same expressions)."""
    xs = list(spec[2][1][1])
    ps = list(spec[2][3][1])
    exprs = list(spec[3][0][1])
    f = sp.lambdify([xs, ps], exprs, modules="numpy", cse=True)
    J = sp.lambdify([xs, ps], sp.Matrix(exprs).jacobian(xs), modules="numpy", cse=True)
    return f, J


def scipy_runs(lib, s, fname, rhs, jac):
    """{name: function returning the final state} of the SciPy baselines on the segments."""
    from scipy.integrate import odeint, solve_ivp
    grid, segs, x0 = core.output_grid(s), core.segments(s), core.initial_state(lib, s)
    pv = [core.parameter_vector(lib, fname, s, c, r) for _, _, c, r in segs]

    def ivp(method):
        def run():
            x = x0
            for (t0, t1, _, _), p in zip(segs, pv):
                tout = grid[(grid >= t0 - 1e-12) & (grid <= t1 + 1e-12)]
                kw = {} if method == "DOP853" else {"jac": lambda t, y: np.array(jac(y, p), float)}
                sol = solve_ivp(lambda t, y: np.array(rhs(y, p), float), (t0, t1), x,
                                method=method, rtol=TOL, atol=TOL, t_eval=tout, **kw)
                if not sol.success:
                    raise RuntimeError(f"{method}: {sol.message}")
                x = sol.y[:, -1]
            return x
        return run

    def ode():
        x = x0
        for (t0, t1, _, _), p in zip(segs, pv):
            tout = grid[(grid >= t0 - 1e-12) & (grid <= t1 + 1e-12)]
            y, info = odeint(lambda y, t: np.array(rhs(y, p), float), x, tout,
                             Dfun=lambda y, t: np.array(jac(y, p), float), rtol=TOL, atol=TOL,
                             mxstep=100000, full_output=True)
            if info["message"] != "Integration successful.":
                raise RuntimeError(f"odeint: {info['message']}")
            x = y[-1]
        return x

    runs = {"NumPy rhs + scipy odeint (LSODA in Fortran), exact Jacobian": ode}
    for m in ("LSODA", "BDF", "Radau"):
        runs[f"NumPy rhs + scipy solve_ivp {m}, exact Jacobian"] = ivp(m)
    runs["NumPy rhs + scipy solve_ivp DOP853"] = ivp("DOP853")
    return runs


def bench_loop(lib, feedback, specs, out, d, repeat, summary):
    s = params.paper(feedback=feedback)
    fname = f"ode_{params.SUFFIX[feedback]}"
    grid, x0 = core.output_grid(s), core.initial_state(lib, s)
    auto = integrate.choose(feedback, "auto", lib.backend)
    runs_odin = {
        f"odin integration, {auto} (auto)":
            lambda: core._run_dop853(lib, fname, s, grid, x0, True) if auto == "dop853"
            else core._run_bdf(lib, fname, s, grid, x0) if auto == "bdf"
            else core._run_cvodes(lib, fname, s, grid, x0),
        "odin integration, CVODES BDF (the previous path)":
            lambda: core._run_cvodes(lib, fname, s, grid, x0),
        "odin core.simulate (integration + diagnostics + cost at every sample)":
            lambda: core.simulate(s, lib),
    }
    if feedback == "output":
        # the variable-order Adams method in C (selectable, not auto's choice), at TOL and at
        # the tolerance where its final-state error matches dop853's at TOL
        s_m = s.replace(solver={"rtol": TOL_ADAMS, "atol": TOL_ADAMS})
        runs_odin[f"odin integration, adams (Shampine-Gordon Adams PECE in C), {TOL:g}"] = \
            lambda: core._run_adams(lib, fname, s, grid, x0)
        runs_odin[f"odin integration, adams at {TOL_ADAMS:g} (error matched to dop853's)"] = \
            lambda: core._run_adams(lib, fname, s_m, grid, x0)
    if feedback == "state":
        # SciPy's BDF in C on the exact Jacobian (selectable, not auto's choice)
        runs_odin["odin integration, bdf (SciPy's BDF in C, exact Jacobian)"] = \
            lambda: core._run_bdf(lib, fname, s, grid, x0)
        # the implicit method in C on the exact Jacobian (selectable, not auto's choice)
        runs_odin["odin integration, rodas (Rosenbrock 4(3) in C, exact Jacobian)"] = \
            lambda: core._run_rodas(lib, fname, s, grid, x0)
        # the explicit multistep method, its step bound by stability on this loop
        runs_odin["odin integration, adams (explicit: its step bound by stability here)"] = \
            lambda: core._run_adams(lib, fname, s, grid, x0)
    finals = {}
    for k, fn in runs_odin.items():
        r = fn()
        finals[k] = r.x[-1] if hasattr(r, "x") else np.asarray(r[1][-1])
    rhs, jac = numpy_loop(specs[fname])
    base = scipy_runs(lib, s, fname, rhs, jac)
    # the peers a skilled user would pick (bench/peers.py), each checked to integrate odin's
    # right-hand side before it is timed
    prs, skipped, checks, notes = peers.peers(lib, loader.library("tanh", "serialized"),
                                              specs[fname], fname, s, TOL, core)
    base.update(prs)
    for k, fn in list(base.items()):
        try:
            finals[k] = fn()
        except RuntimeError as e:       # a peer that fails is reported, not timed
            skipped.append((k, f"failed: {str(e).splitlines()[0]}"))
            del base[k]
    cold = {}
    times = interleaved({**runs_odin, **base}, repeat, BLOCK, cold)
    ref = core.simulate(s.replace(solver={"rtol": TOL_REF, "atol": TOL_REF,
                                          "integrator": "cvodes"}), lib).x[-1]
    ref2 = core.simulate(s.replace(solver={"rtol": TOL_REF, "atol": TOL_REF,
                                           "integrator": "dop853"}), lib).x[-1]
    best = min(base, key=times.get)
    k_auto, k_cv, k_sim = list(runs_odin)[:3]
    t_auto = times[k_auto]
    rows = [(k, f"{times[k] * 1e3:.2f} ms", times[k] / t_auto, rel_err(finals[k], ref),
             rel_err(finals[k], ref2)) for k in list(runs_odin) + list(base)]
    # the physical limit: evaluations used x C cost of one
    st = runs_odin[k_auto]()[2]
    xm = core.simulate(s.replace(solver={"t_final": 2.0}), lib).x[-1]
    pm = core.parameter_vector(lib, fname, s, s.reference.tau_ud0, 0.0)
    ns_f = c_cost(lib, fname, xm, pm, d)
    ns_j = c_cost(lib, f"jac_{fname}", xm, pm, d) if st["jac_evals"] else 0.0
    if not ns_j:
        ns_j = c_cost(lib, f"jac_{fname}", xm, pm, d)
    limit = (st["rhs_evals"] * ns_f + st["jac_evals"] * ns_j) * 1e-9
    # the method-independent limit: the fewest evaluations any contender needs at TOL (those
    # whose driver counts them) x the C cost of one
    counts = {**peers.COUNTS, f"odin {auto}": (st["rhs_evals"], st["jac_evals"])}
    adams = [k for k in runs_odin if "adams" in k]
    st_adams = [runs_odin[k]()[2] for k in adams]
    if adams:
        counts["odin adams"] = (st_adams[0]["rhs_evals"], 0)
    k_bdf = next((k for k in runs_odin if ", bdf " in k), None)
    st_bdf = runs_odin[k_bdf]()[2] if k_bdf else None
    if st_bdf:
        counts["odin bdf"] = (st_bdf["rhs_evals"], st_bdf["jac_evals"])
    cheapest = min(counts, key=lambda k: counts[k][0] * ns_f + counts[k][1] * ns_j)
    limit_any = (counts[cheapest][0] * ns_f + counts[cheapest][1] * ns_j) * 1e-9
    fb = feedback
    summary += [
        (f"{fb} feedback: best peer ({best}) / odin integration", times[best] / t_auto, 3),
        (f"{fb} feedback: best peer / core.simulate", times[best] / times[k_sim], None),
        (f"{fb} feedback: core.simulate / odin integration", times[k_sim] / t_auto, -1.3),
    ]
    summary.append((f"{fb} feedback: best peer / odin integration's cold first call "
                    "(no target: the cold call of each turn)", times[best] / cold[k_auto], None))
    summary.append((f"{fb} feedback: odin integration / its method's limit ({auto})",
                    t_auto / limit, -3 if feedback == "state" else None))
    summary.append((f"{fb} feedback: odin integration / method-independent limit "
                    f"({cheapest})", t_auto / limit_any, -2 if feedback == "output" else None))
    if st_bdf:
        lim_bdf = (st_bdf["rhs_evals"] * ns_f + st_bdf["jac_evals"] * ns_j) * 1e-9
        summary += [
            (f"{fb} feedback: best peer / odin bdf (--integrator bdf)",
             times[best] / times[k_bdf], 3),
            (f"{fb} feedback: odin bdf / its own limit ({st_bdf['rhs_evals']} right-hand sides "
             f"+ {st_bdf['jac_evals']} Jacobians)", times[k_bdf] / lim_bdf, -3),
            (f"{fb} feedback: odin bdf / method-independent limit", times[k_bdf] / limit_any,
             None)]
    for k, sta in zip(adams if feedback == "output" else [], st_adams):
        what = k.replace("odin integration, ", "").split(" (")[0]
        if "matched" in k:
            what += " (error matched)"
        summary.append((f"{fb} feedback: best peer / odin {what}", times[best] / times[k], 3))
        summary.append((f"{fb} feedback: odin {what} / method-independent limit",
                        times[k] / limit_any, -2))
        summary.append((f"{fb} feedback: odin {what} / its own limit ({sta['rhs_evals']} "
                        "evaluations)", times[k] / (sta["rhs_evals"] * ns_f * 1e-9), None))
    out.append((
        f"60-s Section 6 run, {fb} feedback (rtol = atol = {TOL:g}, {len(grid)} output "
        f"samples); CPU time per call, medians of {repeat} interleaved rounds, each turn a block "
        f"of calls lasting >= {BLOCK * 1e3:g} ms; ratio = time / odin "
        f"integration ({auto}); error = largest relative final-state error against CVODES at "
        f"{TOL_REF:g} and against dop853 at {TOL_REF:g}",
        [(a, b, c, f"{e:.1e} / {e2:.1e}") for a, b, c, e, e2 in rows],
        f"best peer: {best}, {times[best] * 1e3:.1f} ms = {times[best] / t_auto:.1f}x odin "
        f"integration, {times[best] / times[k_sim]:.1f}x core.simulate. "
        f"Physical limit: {st['rhs_evals']} right-hand sides x {ns_f:.0f} ns"
        + (f" + {st['jac_evals']} Jacobians x {ns_j:.0f} ns" if st["jac_evals"] else "")
        + f" (C harness) = {limit * 1e3:.2f} ms; odin integration = {t_auto / limit:.1f}x the "
        f"limit ({st['steps']} steps). Method-independent limit: the fewest evaluations of "
        "any contender that counts them ("
        + ", ".join(f"{k} {a} + {b} Jacobians" for k, (a, b) in counts.items())
        + f"): {cheapest}, {limit_any * 1e3:.2f} ms; odin integration = "
        f"{t_auto / limit_any:.1f}x it. "
        + "".join(f"{k.replace('odin integration, ', '')}: {sta['rhs_evals']} right-hand sides "
                  f"({sta['steps']} steps), its own limit "
                  f"{sta['rhs_evals'] * ns_f * 1e-6:.2f} ms, {times[k] * 1e3:.2f} ms = "
                  f"{times[k] / (sta['rhs_evals'] * ns_f * 1e-9):.1f}x it and "
                  f"{times[k] / limit_any:.1f}x the method-independent limit, best peer / it "
                  f"{times[best] / times[k]:.1f}. " for k, sta in zip(adams, st_adams))
        + "The two tight references (CVODES and dop853 at "
        f"{TOL_REF:g}) differ by {rel_err(ref2, ref):.1e}. Calls per block: "
        + ", ".join(f"{cold['calls per block'][k]} ({k.replace('odin ', '').split(' (')[0]})"
                    for k in runs_odin)
        + ", and " + ", ".join(str(cold["calls per block"][k]) for k in base)
        + " for the SciPy methods. The first call of each odin turn (right after the SciPy "
        "runs, cold caches): "
        + ", ".join(f"{cold[k] * 1e3:.2f} ms" for k in runs_odin)
        + f" (ratio of the best peer to the first: {times[best] / cold[k_auto]:.1f}x). "
        "Right-hand sides of the peers against odin's generated one at "
        f"{peers.N_CHECK} random points (largest relative difference): "
        + ", ".join(f"{k} {v:.1e}" for k, v in checks.items()) + ". "
        + "; ".join(notes) + "."
        + "".join(f" Skipped: {k} ({why})." for k, why in skipped)))


def bench_sampled(out, repeat, specs=None, summary=None):
    """The sampled-data loop (odin.sampled, fast preset): the plant over each period by dop853
    in the C loop ('auto') against CVODES restarted every period (the previous path), CPU time,
    medians of interleaved rounds; errors of both at rtol = atol = 1e-10 against the tight
    references (CVODES and dop853 at 1e-13), largest relative element over every sample."""
    from odin import sampled
    cases = [("output feedback, Ts = 10 ms, 60 s", "output", 0.01, 60.0),
             ("state feedback, Ts = 0.2 ms, 10 s", "state", 0.0002, 10.0)]
    rows, notes = [], []
    for label, fb, Ts, T in cases:
        s = params.fast(feedback=fb, t_final=T).replace(
            controller={"sample_time": Ts, "substeps": 2})
        runs = {k: (lambda i=i: sampled.run(s.replace(solver={"integrator": i})))
                for k, i in (("dop853", "auto"), ("cvodes", "cvodes"))}
        xs = {k: fn().x for k, fn in runs.items()}
        peer = None
        if fb == "output" and specs is not None and peers.have("numba") and peers.have("scipy"):
            # the peer written the obvious way (bench/peers.py), its functions checked
            # against odin's generated ones first; its states at the same samples
            lib = loader.library("tanh", "compiled")
            vals = s.named_values()
            pv = np.array([vals[n] for n in lib.names("step_of", "inputs", "p")])
            env = np.array([vals[n] for n in lib.names("plant", "inputs", "env")])
            cmd = sampled.commands(s, sampled.sample_times(s))
            z0, _ = sampled.initial_z(lib, s)
            prun, pchecks = peers.sampled_peer(lib, specs, s, z0, cmd, pv, env,
                                               sampled.meas_indices(lib, "output"))
            peer = "numba step + scipy odeint per period (peer)"
            Zp = prun()
            runs[peer] = prun
        times = interleaved(runs, repeat)
        tight = {"rtol": TOL_REF, "atol": TOL_REF}
        refs_r = [sampled.run(s.replace(solver={"integrator": i, **tight}))
                  for i in ("cvodes", "dop853")]
        refs = [r.x for r in refs_r]
        for k in runs:
            if k == peer:
                # the plant's states at the samples the results hold
                ip = [refs_r[0].state_names.index(n) for n in core.PLANT_STATES]
                mine = Zp[np.round(refs_r[0].t / Ts).astype(int), :6]
                errs = ("/".join(f"{rel_err(mine, r[:, ip]):.1e}" for r in refs)
                        + " (the plant's states)")
                name = f"{label}: {k}"
            else:
                errs = "/".join(f"{rel_err(xs[k], r):.1e}" for r in refs)
                name = f"{label}: {k}" + (" (auto)" if k == "dop853" else
                                          " (the previous path)")
            rows.append((name, f"{times[k] * 1e3:.1f} ms", times[k] / times["dop853"], errs))
        if peer:
            summary.append((f"sampled-data loop ({label}): peer / odin", times[peer] /
                            times["dop853"], 5))
            notes.append(f"The peer's functions against odin's generated ones at "
                         f"{peers.N_CHECK} random points (largest relative difference): "
                         + ", ".join(f"{a} {b:.1e}" for a, b in pchecks.items()) + ".")
    out.append((f"sampled-data loop (fast preset, 2 controller sub-steps), CPU time, medians of "
                f"{repeat} interleaved rounds; error = against CVODES / dop853 at "
                f"{TOL_REF:g}, every sample", rows, " ".join(notes)))


def bench_montecarlo(out, summary, n, specs, repeat):
    """Monte Carlo at the project's default settings (fast preset, 60-s runs, samples every
    dt = 0.05 s, rtol = atol = 1e-10, the integrator auto picks): odin.montecarlo.sweep's
    throughput in threads on every core (wall), and per CPU second; against the batch peers
    (bench/peers.py: numbalsoda in a numba loop, diffrax vmap) on the same draws, integration
    only, CPU time; Dask LocalCluster with 1 and 2 single-threaded workers, scaling
    efficiency = (rate with 2) / (2 x rate with 1), wall, interleaved rounds."""
    base = params.fast()
    so = base.solver
    settings = (f"fast preset, {so.t_final:g}-s runs, samples every dt = {so.dt:g} s, "
                f"rtol = atol = {so.rtol:g}, integrator "
                f"{integrate.choose(so.feedback, so.integrator, 'compiled')}")
    montecarlo.sweep(base, 64, 0, progress=False)
    walls, cpus = [], []
    for _ in range(3):
        w0, c0 = time.perf_counter(), time.process_time()
        rows = montecarlo.sweep(base, n, 0, progress=False)
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    wall, cput = float(np.median(walls)), float(np.median(cpus))
    tight = base.replace(solver={"rtol": 1e-12, "atol": 1e-12, "integrator": "cvodes"})
    nref = min(n, 400)
    ref = montecarlo.sweep(tight, nref, 0, progress=False)
    same_conv = sum(a["converged"] == b["converged"] for a, b in zip(rows, ref))
    same_t = sum((a["t_settle"] == b["t_settle"]) or (np.isnan(a["t_settle"])
                                                       and np.isnan(b["t_settle"]))
                 for a, b in zip(rows, ref))
    cores = os.cpu_count()
    table = [(f"odin.montecarlo.sweep, {n} runs, threads on {cores} cores (wall)",
              f"{n / wall:.0f} runs/s", 1.0, ""),
             ("the same per CPU second (CPU time of the process)", f"{n / cput:.0f} runs/s",
              (n / cput) / (n / wall), "")]
    summary.append((f"Monte Carlo runs/s on {cores} cores (wall; {settings})", n / wall,
                    1000))
    # the batch peers on the first m draws, against odin's batch integration of the same
    m = min(n, 256)
    draws = montecarlo.Draws(base, 0, 50.0, False)
    scen = [draws.scenario(i) for i in range(m)]
    lib = loader.library("tanh", "compiled")
    bruns, skipped, X0, P = peers.batch_peers(lib, specs["ode_of"], scen, "ode_of", core,
                                              so.rtol)
    grid, segs = core.output_grid(base), core.segments(base)
    tseg = [segs[0][0]] + [b for _, b, _, _ in segs]
    dop = integrate.dop853(lib, "ode_of")

    def odin_batch():
        xout, _, codes = dop.batch(X0, tseg, P, grid[1:], so.rtol, so.atol, so.max_num_steps,
                                   True)
        return xout[:, -1]
    contenders = {"odin dop853 batch (integration only, 1 thread)": odin_batch, **bruns}
    finals = {k: fn() for k, fn in contenders.items()}
    t_b = interleaved(contenders, repeat)
    k0 = list(contenders)[0]
    for k in contenders:
        err = max(rel_err(finals[k][i], finals[k0][i]) for i in range(m))
        table.append((f"{k}: {m} runs", f"{m / t_b[k]:.0f} runs/s (CPU)", t_b[k] / t_b[k0],
                      f"{err:.1e}" if k != k0 else ""))
    if bruns:
        best = min(bruns, key=t_b.get)
        summary.append((f"Monte Carlo: odin's sweep per CPU second / best batch peer's ({best}"
                        ", integration only, CPU)", (n / cput) / (m / t_b[best]), 5))
    note = (f"Settings: {settings}. Against CVODES at rtol = atol = 1e-12 on the first {nref} "
            f"draws: convergence flags identical in {same_conv} of {nref} runs, settling "
            f"times identical in {same_t} of {nref}. The batch rows: final states of the "
            f"same {m} draws, error = largest relative difference from odin's. Medians of 3 "
            f"sweeps (wall {', '.join(f'{w:.2f}' for w in walls)} s) and of {repeat} "
            "interleaved batch rounds."
            + "".join(f" Skipped: {k} ({why})." for k, why in skipped))
    if peers.have("dask") and peers.have("distributed"):
        note += " " + dask_scaling(base, n, repeat, table, summary)
    out.append((f"Monte Carlo at the default settings ({settings})", table, note))


def dask_scaling(base, n, repeat, table, summary):
    """Throughput of the sweep on a Dask LocalCluster of 1 and of 2 single-threaded worker
    processes (wall, medians of interleaved rounds); appends rows, returns a note."""
    from dask.distributed import Client, LocalCluster
    logging.getLogger("distributed").setLevel(logging.ERROR)   # the scheduler's INFO lines
    rates = {1: [], 2: []}
    clusters = {}
    try:
        for w in (1, 2):
            clusters[w] = LocalCluster(n_workers=w, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=logging.ERROR)
        clients = {w: Client(c) for w, c in clusters.items()}
        for w, c in clients.items():          # warm: each worker compiles/loads once
            montecarlo.sweep(base, 64 * w, 0, progress=False, scheduler=c)
        for _ in range(max(3, repeat // 2)):
            for w, c in clients.items():
                t0 = time.perf_counter()
                montecarlo.sweep(base, n, 0, progress=False, scheduler=c)
                rates[w].append(n / (time.perf_counter() - t0))
        for c in clients.values():
            c.close()
    finally:
        for c in clusters.values():
            c.close()
    r1, r2 = float(np.median(rates[1])), float(np.median(rates[2]))
    eff = r2 / (2 * r1)
    table.append((f"Dask LocalCluster, 1 worker (1 thread), {n} runs (wall)",
                  f"{r1:.0f} runs/s", 1.0, ""))
    table.append((f"Dask LocalCluster, 2 workers (1 thread each), {n} runs (wall)",
                  f"{r2:.0f} runs/s", r2 / r1, ""))
    summary.append(("Monte Carlo: Dask 1 -> 2 workers scaling efficiency", eff, 0.8))
    return (f"Dask: {len(rates[1])} interleaved rounds, rates "
            + "; ".join(f"{w} worker(s) " + ", ".join(f"{r:.0f}" for r in v)
                        for w, v in rates.items()) + " runs/s.")


def bench_sim(out, summary, repeat):
    """`python -m odin.sim` and `python -m odin sim` end to end (Section 6), with and without
    the figure: wall time of the whole process, medians of ``repeat`` interleaved rounds
    (bench/figure.py's end_to_end)."""
    sys.path.insert(0, str(ROOT / "bench"))
    import figure
    entries = (("odin.sim",), ("odin", "sim"))
    times = figure.end_to_end(repeat, entries)
    rows = []
    for e in entries:
        med = {k: float(np.median(v)) for k, v in times[e].items()}
        name = "python -m " + " ".join(e)
        rows += [(f"{name} --no-plot", f"{med['--no-plot']:.2f} s", 1.0, ""),
                 (f"{name}, with the figure (fig2.png)", f"{med['figure']:.2f} s",
                  med["figure"] / med["--no-plot"], "")]
        if e == entries[0]:
            summary.append(("python -m odin.sim with the figure / without (wall)",
                            med["figure"] / med["--no-plot"], -1.5))
    out.append((f"`odin.sim` end to end (wall time, medians of {repeat} interleaved rounds); "
                "ratio = time / the same command with --no-plot", rows, ""))


def bench_derive(out):
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "derive", d], cwd=ROOT, check=True,
                       env={**os.environ, "PYTHONHASHSEED": "0"})
        t = time.perf_counter() - t0
    out.append(("`make derive` (one run, wall time)",
                [("python -m derive (SymPy -> CasADi -> C)", f"{t:.1f} s", 1.0, "")], ""))
    return t


def show(out):
    """Print the sections of ``out`` not printed yet (each as soon as it is measured)."""
    for title, rows, note in out[show.done:]:
        print(f"\n{title}\n")
        print("| what | time | ratio | error |")
        print("|---|---|---|---|")
        for name, val, ratio, *err in rows:
            print(f"| {name} | {val} | {ratio:.3g} | {''.join(err)} |")
        if note:
            print(f"\n{note}")
    sys.stdout.flush()
    show.done = len(out)


show.done = 0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=REPEAT, help="interleaved rounds (>= 5)")
    ap.add_argument("--runs", type=int, default=1000, help="Monte Carlo runs")
    ap.add_argument("--skip", nargs="*", default=[], choices=["controller", "output", "state",
                                                              "sampled", "montecarlo", "derive",
                                                              "sim"])
    a = ap.parse_args(argv)
    load0 = os.getloadavg()
    lib = loader.library("tanh", "compiled")
    s = params.paper()
    t0 = time.perf_counter()
    specs = {sp_[0]: sp_ for sp_ in closed_loop.specs("tanh")}
    out, summary = [], []
    with tempfile.TemporaryDirectory() as d:
        if "controller" not in a.skip:
            bench_controller(lib, s, specs, out, d)
            show(out)
        for fb in ("output", "state"):
            if fb not in a.skip:
                bench_loop(lib, fb, specs, out, d, a.repeat, summary)
                show(out)
    if "sampled" not in a.skip:
        bench_sampled(out, a.repeat, specs, summary)
        show(out)
    if "montecarlo" not in a.skip:
        bench_montecarlo(out, summary, a.runs, specs, a.repeat)
        show(out)
    if "derive" not in a.skip:
        summary.append(("make derive (s, wall)", bench_derive(out), -8))
        show(out)
    if "sim" not in a.skip:
        bench_sim(out, summary, a.repeat)
        show(out)
    print("\nTargets\n\n| what | measured | target |\n|---|---|---|")
    for name, val, target in summary:
        # a negative target is an upper bound (at most -target)
        if target is None:
            tgt = ""
        elif target < 0:
            tgt = f"<= {-target}" + ("" if val <= -target else " (missed)")
        else:
            tgt = f">= {target}" + ("" if val >= target else " (missed)")
        print(f"| {name} | {val:.3g} | {tgt} |")
    print(f"\nload average (1, 5, 15 min) at the start {load0[0]:.1f} {load0[1]:.1f} "
          f"{load0[2]:.1f}, at the end "
          + " ".join(f"{v:.1f}" for v in os.getloadavg())
          + f", on {os.cpu_count()} cores; {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
