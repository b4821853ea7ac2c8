"""make bench: the project's speed, measured side by side in one run, printed as a table.

1. One controller evaluation (controller_of): generated C in a C harness (ns per call), the
   same function in CasADi's virtual machine (serialized), and NumPy (sympy.lambdify).
2. The 60-s Section 6 simulation: the runtime (CVODES on the compiled closed loop) against
   scipy.integrate.solve_ivp (LSODA, RK45) on a NumPy right-hand side lambdified from the same
   SymPy expressions, at the same tolerance, with the difference in final state.
3. Monte Carlo throughput (60-s runs per second) on all cores.
4. `make derive` wall time.
Timings are medians of repeats; ratios are against baselines measured in the same run.
"""
import importlib.util
import os
import pathlib
import subprocess
import sys
import tempfile
import time

# the baselines need the 'bench' extra: say so instead of a ModuleNotFoundError
_MISSING = [m for m in ("scipy", "sympy") if importlib.util.find_spec(m) is None]
if _MISSING:
    sys.exit(f"make bench needs the 'bench' extra ({', '.join(_MISSING)} not installed): "
             "pip install -e '.[bench]'")

import numpy as np  # noqa: E402
import sympy as sp  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from derive import closed_loop  # noqa: E402
from odin import core, loader, montecarlo, params  # noqa: E402

TOL = 1e-10


def median_time(fn, repeat):
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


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


def bench_controller(lib, s, out):
    args = controller_inputs(lib, s)
    with tempfile.TemporaryDirectory() as d:
        exe = pathlib.Path(d) / "bench"
        gen = ROOT / "generated" / "tanh"
        obj = pathlib.Path(d) / "gen.o"
        subprocess.run(["cc", "-O2", "-c", str(gen / "odin_tanh.c"), "-o", str(obj)], check=True)
        subprocess.run(["cc", "-O2", "-Wall", "-Wextra", "-Werror",
                        f'-DBENCH_HEADER="{gen / "odin_tanh.h"}"',
                        str(ROOT / "bench" / "controller_bench.c"), str(obj), "-lm", "-o",
                        str(exe)], check=True)
        text = " ".join(f"{v:.17g}" for a in args for v in a)
        runs = [subprocess.run([str(exe), "2000000"], input=text, capture_output=True,
                               text=True, check=True).stdout.split("\n") for _ in range(5)]
    ns_c = float(np.median([float(r[0]) for r in runs]))
    c_out = np.array([float(v) for line in runs[0][1:] for v in line.split()])
    # CasADi virtual machine: the serialized SX function, mapped over many points
    fs = loader.library("tanh", "serialized").function("controller_of")
    N = 20000
    fm = fs.map(N)
    big = [np.tile(np.array(a, float)[:, None], (1, N)) for a in args]
    t_vm = median_time(lambda: fm(*big), 5) / N
    t_vm_call = median_time(lambda: fs(*args), 2000)
    vm_out = np.concatenate([np.array(o).ravel() for o in fs(*args)])
    # NumPy through sympy.lambdify of the same expressions
    spec = next(sp_ for sp_ in closed_loop.specs("tanh") if sp_[0] == "controller_of")
    syms = [x for _, xs in spec[2] for x in xs]
    exprs = [e for _, es in spec[3] for e in es]
    lam = sp.lambdify(syms, exprs, modules="numpy", cse=True)
    flat = [v for a in args for v in a]
    t_np = median_time(lambda: lam(*flat), 2000)
    vec = [np.full(N, v) for v in flat]
    t_np_vec = median_time(lambda: lam(*vec), 5) / N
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
    return ns_c


def bench_simulation(lib, s, out):
    from scipy.integrate import solve_ivp
    grid = core.output_grid(s)
    segs = core.segments(s)
    x0 = core.initial_state(lib, s)
    import casadi as ca
    F = lib.function("ode_of")
    opts = {"abstol": TOL, "reltol": TOL, "max_num_steps": s.solver.max_num_steps}

    def odin_integrate(build=False):
        x = x0
        for t0, t1, cmd, tau_rd in segs:
            tout = grid[(grid > t0 + 1e-12) & (grid <= t1 + 1e-12)].tolist()
            I = (ca.integrator("b", "cvodes", F, t0, tout, opts) if build else
                 core.segment_integrator(lib, "ode_of", t0, tout, opts))
            xf = np.array(I(x0=x, p=core.parameter_vector(lib, "ode_of", s, cmd, tau_rd))["xf"])
            x = xf[:, -1]
        return x

    odin_integrate()
    t_odin = median_time(odin_integrate, 9)
    t_build = median_time(lambda: odin_integrate(True), 5)
    x_odin = odin_integrate()
    t_full = median_time(lambda: core.simulate(s, lib), 5)
    spec = next(sp_ for sp_ in closed_loop.specs("tanh") if sp_[0] == "ode_of")
    xs = list(spec[2][1][1])
    ps = list(spec[2][3][1])
    lam = sp.lambdify([xs, ps], list(spec[3][0][1]), modules="numpy", cse=True)
    rows = []
    for method in ("LSODA", "RK45"):
        def scipy_run():
            x = x0
            for t0, t1, cmd, tau_rd in segs:
                p = core.parameter_vector(lib, "ode_of", s, cmd, tau_rd)
                tout = grid[(grid >= t0 - 1e-12) & (grid <= t1 + 1e-12)]
                sol = solve_ivp(lambda t, y: np.array(lam(y, p), float), (t0, t1), x,
                                method=method, rtol=TOL, atol=TOL, t_eval=tout)
                if not sol.success:
                    raise RuntimeError(f"{method}: {sol.message}")
                x = sol.y[:, -1]
            return x
        t0 = time.perf_counter()
        xs_ = scipy_run()
        t_m = time.perf_counter() - t0     # one run: these take seconds
        diff = np.max(np.abs(xs_ - x_odin) / np.maximum(np.abs(x_odin), 1))
        rows.append((f"scipy solve_ivp {method}, NumPy rhs (lambdify)", f"{t_m:.3f} s",
                     t_m / t_odin, diff))
    best = min(r[2] for r in rows)
    out.append((f"60-s Section 6 simulation (output feedback, rtol = atol = {TOL:g}, 1201 "
                "output samples)", [
                    ("odin: CVODES (BDF) on the compiled closed loop with exact Jacobian",
                     f"{t_odin * 1e3:.1f} ms", 1.0),
                    ("odin: the same, building the integrators too (first run)",
                     f"{t_build * 1e3:.1f} ms", t_build / t_odin),
                    ("odin: core.simulate (integration + diagnostics + cost at every sample)",
                     f"{t_full * 1e3:.1f} ms", t_full / t_odin)]
                + [(a, b, c) for a, b, c, _ in rows],
                "difference in final state against odin (relative, largest element): "
                + ", ".join(f"{r[0].split()[2]} {r[3]:.1e}" for r in rows)
                + f"; best SciPy baseline / odin = {best:.0f}x (target >= 30x)"))


def bench_montecarlo(out):
    base = params.fast()
    n = 2000
    montecarlo.sweep(base.replace(solver={"t_final": 60.0, "dt": 0.1, "rtol": 1e-8,
                                          "atol": 1e-8}), 64, 0, progress=False)
    t0 = time.perf_counter()
    montecarlo.sweep(base.replace(solver={"t_final": 60.0, "dt": 0.1, "rtol": 1e-8,
                                          "atol": 1e-8}), n, 0, progress=False)
    t = time.perf_counter() - t0
    lib = loader.library("tanh")
    one = median_time(lambda: core.simulate(base.replace(solver={"rtol": 1e-8, "atol": 1e-8,
                                                                 "dt": 0.1}), lib), 5)
    out.append((f"Monte Carlo, {n} runs of 60 s on {os.cpu_count()} cores (rtol 1e-8, "
                "samples every 0.1 s)", [
                    ("odin.montecarlo (mapped CVODES + diagnostics in C++ threads)",
                     f"{n / t:.0f} runs/s", 1.0),
                    ("core.simulate in a loop, one core", f"{1 / one:.0f} runs/s",
                     (n / t) * one)],
                "target >= 200 runs/s"))


def bench_derive(out):
    with tempfile.TemporaryDirectory() as d:
        t = median_time(lambda: subprocess.run([sys.executable, "-m", "derive", d], cwd=ROOT,
                                               check=True, env={**os.environ,
                                                                "PYTHONHASHSEED": "0"}), 1)
    out.append(("`make derive`", [("python -m derive (SymPy -> CasADi -> C)", f"{t:.1f} s",
                                   1.0)], ""))


def main():
    lib = loader.library("tanh", "compiled")
    s = params.section6()
    out = []
    bench_controller(lib, s, out)
    bench_simulation(lib, s, out)
    bench_montecarlo(out)
    bench_derive(out)
    for title, rows, note in out:
        print(f"\n{title}\n")
        print("| what | time | ratio |")
        print("|---|---|---|")
        for name, val, ratio in rows:
            print(f"| {name} | {val} | {ratio:.3g} |")
        if note:
            print(f"\n{note}")


if __name__ == "__main__":
    main()
