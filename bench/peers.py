"""The peers of make bench: what a skilled user would write to integrate the same closed loop.

Each peer is built from the same SymPy expressions derive emits (derive.closed_loop.specs), and
its right-hand side is checked against odin's generated, compiled ode_<feedback> at random
points (check_rhs) before anything is timed: a peer that integrates another system would make
the comparison meaningless.

- numba: the right-hand side (and sympy's exact Jacobian of the same expressions) printed as
  Python and compiled by numba.njit, driven by scipy.integrate.odeint (LSODA, Fortran) and
  solve_ivp (LSODA, BDF, Radau with the Jacobian; DOP853). The integrator calls it through
  Python at every evaluation (numba's dispatcher), as those drivers always do.
- numbalsoda: LSODA and DOP853 (C/Fortran) on a numba cfunc right-hand side, the whole run
  (both segments) inside one njit function: no Python in the loop.
- CasADi: CVODES (Adams and BDF) on the closed loop as a CasADi expression (the same graph
  odin's serialized library holds), jit-compiled to C by CasADi (jit with the shell compiler,
  -O2), its Jacobian by CasADi's AD, jit-compiled too.
- JAX + diffrax: Dopri8 and Kvaerno5 (jit-compiled by XLA, float64) on the right-hand side
  lambdified to jax.numpy.

A peer whose package is missing is skipped with the reason (PEERS_SKIPPED). Every run returns
the final state (the state at t_final).
"""
import importlib.util
import os
import time

import numpy as np
import sympy as sp

# {peer: (right-hand sides, Jacobians)} of its last run, where the driver reports them (odeint,
# CVODES): the evaluations of the method-independent limit
COUNTS = {}
N_CHECK = 64              # random points of the right-hand side check
CHECK_TOL = 1e-12         # largest relative difference accepted there


def have(module):
    return importlib.util.find_spec(module) is not None


def loop_exprs(spec):
    """(x symbols, p symbols, right-hand side expressions) of a closed-loop spec (t does not
    appear in them; checked)."""
    names = [n for n, _ in spec[2]]
    xs = list(spec[2][names.index("x")][1])
    ps = list(spec[2][names.index("p")][1])
    t = list(spec[2][names.index("t")][1])
    exprs = list(spec[3][0][1])
    free = set().union(*(e.free_symbols for e in exprs))
    if free & set(t):
        raise ValueError("the right-hand side depends on t: the peers assume it does not")
    if not free <= set(xs) | set(ps):
        raise ValueError(f"symbols outside x and p: {free - set(xs) - set(ps)}")
    return xs, ps, exprs


def python_source(name, xs, ps, exprs, shape):
    """Source of ``def name(x, p, out)`` writing exprs (flattened, C order, of ``shape``) into
    out, with common subexpressions eliminated (sympy.cse) and math functions: what numba
    compiles."""
    X = [sp.Symbol(f"x_{i}") for i in range(len(xs))]
    P = [sp.Symbol(f"p_{i}") for i in range(len(ps))]
    sub = dict(zip(xs, X)) | dict(zip(ps, P))
    exprs = [sp.sympify(e).xreplace(sub) for e in exprs]
    reps, red = sp.cse(exprs, symbols=sp.numbered_symbols("c_"))
    pr = sp.printing.pycode
    used = set().union(*(e.free_symbols for e in red), *(e.free_symbols for _, e in reps))
    lines = [f"def {name}(x, p, out):"]
    lines += [f"    x_{i} = x[{i}]" for i in range(len(X)) if X[i] in used]
    lines += [f"    p_{i} = p[{i}]" for i in range(len(P)) if P[i] in used]
    lines += [f"    {s} = {pr(e, fully_qualified_modules=True)}" for s, e in reps]
    rows = shape[1] if len(shape) == 2 else None
    for k, e in enumerate(red):
        idx = f"{k // rows}, {k % rows}" if rows else f"{k}"
        lines.append(f"    out[{idx}] = {pr(e, fully_qualified_modules=True)}")
    return "\n".join(lines) + "\n"


class NumbaLoop:
    """The right-hand side f(x, p, out) and Jacobian jac(x, p, out) compiled by numba, plus
    the wrappers each driver calls (odeint: f(y, t, p); solve_ivp: f(t, y, p); numbalsoda: a
    cfunc reading p from its data pointer)."""

    def __init__(self, spec, with_jac=True):
        import numba as nb
        xs, ps, exprs = loop_exprs(spec)
        n = self.n = len(xs)
        t0 = time.process_time()
        src = python_source("f_core", xs, ps, exprs, (n,))
        self.jac_seconds = None
        if with_jac:
            t1 = time.process_time()
            J = sp.Matrix(exprs).jacobian(xs)
            src += python_source("j_core", xs, ps, list(J), (n, n))
            self.jac_seconds = time.process_time() - t1
        ns = {"math": __import__("math")}
        exec(compile(src, "<numba peer>", "exec"), ns)
        f_core = nb.njit(cache=False, fastmath=False)(ns["f_core"])
        self.f_core = f_core

        @nb.njit
        def f_ode(y, t, p):
            out = np.empty(n)
            f_core(y, p, out)
            return out

        @nb.njit
        def f_ivp(t, y, p):
            out = np.empty(n)
            f_core(y, p, out)
            return out

        self.f_ode, self.f_ivp = f_ode, f_ivp
        if with_jac:
            j_core = nb.njit(ns["j_core"])
            self.j_core = j_core

            @nb.njit
            def j_ode(y, t, p):
                out = np.empty((n, n))
                j_core(y, p, out)
                return out

            @nb.njit
            def j_ivp(t, y, p):
                out = np.empty((n, n))
                j_core(y, p, out)
                return out

            self.j_ode, self.j_ivp = j_ode, j_ivp
        self.np = len(ps)
        self.build_seconds = time.process_time() - t0

    def cfunc(self):
        """The numbalsoda right-hand side: a C function (t, u, du, p) compiled by numba."""
        import numba as nb
        from numbalsoda import lsoda_sig
        n, npar, f_core = self.n, self.np, self.f_core

        @nb.cfunc(lsoda_sig)
        def rhs(t, u, du, p):
            f_core(nb.carray(u, (n,)), nb.carray(p, (npar,)), nb.carray(du, (n,)))

        return rhs

    def eval(self, x, p):
        out = np.empty(self.n)
        self.f_core(np.asarray(x, float), np.asarray(p, float), out)
        return out


def check_rhs(name, peer_f, ref_f, x0, p0, rng):
    """Largest relative difference of peer_f(x, p) from odin's ref_f(x, p) at N_CHECK random
    points around (x0, p0) (each element times a factor in [0.5, 1.5] plus a N(0, 0.1)
    offset); raises when it exceeds CHECK_TOL, so a peer is never timed on another system."""
    worst = 0.0
    for _ in range(N_CHECK):
        x = x0 * rng.uniform(0.5, 1.5, len(x0)) + rng.normal(0, 0.1, len(x0))
        p = p0 * rng.uniform(0.9, 1.1, len(p0))
        a, b = np.asarray(peer_f(x, p), float).ravel(), np.asarray(ref_f(x, p), float).ravel()
        worst = max(worst, float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1.0))))
    if not worst <= CHECK_TOL:
        raise AssertionError(f"peer {name}: its right-hand side differs from odin's by "
                             f"{worst:.2e} (> {CHECK_TOL:g}) at random points")
    return worst


def segment_times(grid, segs):
    """Output times of each segment (t0 first), as the drivers that start at t0 want them."""
    out = []
    for t0, t1, _, _ in segs:
        inner = grid[(grid > t0 + 1e-12) & (grid <= t1 + 1e-12)]
        out.append(np.concatenate([[t0], inner]))
    return out


def numba_scipy_runs(nbl, x0, touts, pv, tol, jac):
    """{name: run} of odeint and solve_ivp on the numba right-hand side (Jacobian for the
    implicit methods when ``jac``)."""
    from scipy.integrate import odeint, solve_ivp
    runs = {}
    jj = " + numba Jacobian" if jac else ""

    def ode():
        x, nf, nj = x0, 0, 0
        for tout, p in zip(touts, pv):
            kw = {"Dfun": nbl.j_ode} if jac else {}
            y, info = odeint(nbl.f_ode, x, tout, args=(p,), rtol=tol, atol=tol,
                             mxstep=100000, full_output=True, **kw)
            if info["message"] != "Integration successful.":
                raise RuntimeError(f"odeint: {info['message']}")
            x = y[-1]
            nf += int(info["nfe"][-1])
            nj += int(info["nje"][-1])
        COUNTS[name] = (nf, nj)
        return x

    name = f"numba rhs{jj} + scipy odeint (LSODA)"
    runs[name] = ode

    def ivp(method):
        def run():
            x = x0
            for tout, p in zip(touts, pv):
                kw = {"jac": nbl.j_ivp} if (jac and method != "DOP853") else {}
                sol = solve_ivp(nbl.f_ivp, (tout[0], tout[-1]), x, method=method, rtol=tol,
                                atol=tol, t_eval=tout[1:], args=(p,), **kw)
                if not sol.success:
                    raise RuntimeError(f"{method}: {sol.message}")
                x = sol.y[:, -1]
            return x
        return run

    for m in ("LSODA", "BDF", "Radau", "DOP853"):
        runs[f"numba rhs{jj if m != 'DOP853' else ''} + scipy solve_ivp {m}"] = ivp(m)
    return runs


def numbalsoda_runs(nbl, x0, touts, pv, tol):
    """{name: run} of numbalsoda's LSODA and DOP853, the whole run in one njit function."""
    import numba as nb
    from numbalsoda import dop853, lsoda
    addr = nbl.cfunc().address
    T = [np.ascontiguousarray(t) for t in touts]
    P = [np.ascontiguousarray(p) for p in pv]
    ta, tb, pa, pb = T[0], T[1], P[0], P[1]
    if len(T) != 2:
        raise ValueError("numbalsoda peer written for the two segments of Section 6")

    def make(solver):
        @nb.njit
        def whole(x0):
            u1, ok1 = solver(addr, x0, ta, data=pa, rtol=tol, atol=tol, mxstep=100000)
            u2, ok2 = solver(addr, u1[-1].copy(), tb, data=pb, rtol=tol, atol=tol,
                             mxstep=100000)
            return u2[-1].copy(), ok1 and ok2

        def run():
            x, ok = whole(np.ascontiguousarray(x0, float))
            if not ok:
                raise RuntimeError("numbalsoda failed")
            return x
        return run

    return {"numbalsoda LSODA (numba cfunc, no Python in the loop)": make(lsoda),
            "numbalsoda DOP853 (numba cfunc, no Python in the loop)": make(dop853)}


def casadi_loop(lib_serialized, fname):
    """(f(t, x, p) jit-compiled by CasADi, the DAE dict) of the closed loop's expression
    graph (odin's serialized ode_<feedback>, called on SX symbols)."""
    import casadi as ca
    F = lib_serialized.function(fname)
    n = F.nnz_in(F.index_in("x"))
    npar = F.nnz_in(F.index_in("p"))
    t, x, p = ca.SX.sym("t"), ca.SX.sym("x", n), ca.SX.sym("p", npar)
    ode = F(t=t, x=x, p=p, z=ca.SX(0, 1), u=ca.SX(0, 1))["ode"]
    jit = {"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O2"]}}
    f = ca.Function("f_peer", [t, x, p], [ode], jit)
    return f, {"t": t, "x": x, "p": p, "ode": ode}, jit


def casadi_runs(lib_serialized, fname, x0, touts, pv, tol):
    """{name: run} of CVODES (Adams, BDF) on the jit-compiled closed loop: the integrators are
    built once (as a user who runs the loop many times would), each run calls them."""
    import casadi as ca
    _, dae, jit = casadi_loop(lib_serialized, fname)
    runs = {}
    for lmm in ("adams", "bdf"):
        opts = {"abstol": tol, "reltol": tol, "max_num_steps": 100000,
                "linear_multistep_method": lmm, **jit}
        integs = [ca.integrator(f"peer_{lmm}_{k}", "cvodes", dae, float(t[0]),
                                [float(v) for v in t[1:]], opts)
                  for k, t in enumerate(touts)]

        name = (f"CasADi CVODES {'Adams' if lmm == 'adams' else 'BDF'} (jit-compiled closed "
                "loop)")

        def run(integs=integs, name=name):
            x, nf, nj = x0, 0, 0
            for I, p in zip(integs, pv):
                x = np.array(I(x0=x, p=p)["xf"])[:, -1]
                st = I.stats()
                nf += int(st.get("nfevals", 0))
                nj += int(st.get("n_call_jacF", 0))
            COUNTS[name] = (nf, nj)
            return x
        runs[name] = run
    return runs


def jax_setup():
    """jax with float64 and one thread of XLA's CPU backend (as every other contender)."""
    os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false "
                                       "intra_op_parallelism_threads=1")
    import jax
    jax.config.update("jax_enable_x64", True)
    return jax


def jax_rhs(spec):
    """f(x, p) -> jnp array, lambdified from the expressions to jax.numpy."""
    jax = jax_setup()
    import jax.numpy as jnp
    xs, ps, exprs = loop_exprs(spec)
    lam = sp.lambdify([xs, ps], exprs, modules="jax", cse=True)

    def f(x, p):
        return jnp.stack(lam(x, p))
    return jax.jit(f)


def diffrax_runs(spec, x0, touts, pv, tol):
    """{name: run} of diffrax Dopri8 and Kvaerno5 (PID step control at rtol = atol = tol),
    the whole run (both segments) in one jit-compiled function."""
    jax = jax_setup()
    import diffrax
    import jax.numpy as jnp
    f = jax_rhs(spec)
    term = diffrax.ODETerm(lambda t, y, args: f(y, args))
    T = [jnp.asarray(t) for t in touts]
    P = [jnp.asarray(p) for p in pv]
    runs = {}
    for solver in (diffrax.Dopri8(), diffrax.Kvaerno5()):
        def whole(x, solver=solver):
            for t, p in zip(T, P):
                sol = diffrax.diffeqsolve(
                    term, solver, t0=t[0], t1=t[-1], dt0=None, y0=x, args=p,
                    saveat=diffrax.SaveAt(ts=t[1:]),
                    stepsize_controller=diffrax.PIDController(rtol=tol, atol=tol),
                    max_steps=200000, throw=False)
                x = sol.ys[-1]
            return x, sol.result
        jw = jax.jit(whole)

        def run(jw=jw, name=type(solver).__name__):
            x, res = jw(jnp.asarray(x0))
            x = np.asarray(jax.block_until_ready(x))
            if not np.all(np.isfinite(x)):
                raise RuntimeError(f"diffrax {name} failed: {res}")
            return x
        runs[f"diffrax {type(solver).__name__} (JAX jit)"] = run
    return runs


def odin_functions(lib, fname):
    """(f(x, p, t=0), J(x, p, t=0)) as NumPy arrays: odin's compiled right-hand side
    ``fname`` and its generated exact Jacobian jac_<fname>."""
    import casadi as ca
    F = lib.function(fname)
    J = ca.external(f"jac_{fname}", str(lib.path))

    def f(x, p, t=0.0):
        return np.array(F(t=t, x=x, p=p, z=[], u=[])["ode"]).ravel()

    def jac(x, p, t=0.0):
        kw = {J.name_in(i): np.zeros(J.nnz_in(i)) for i in range(J.n_in())}
        kw.update(t=t, x=x, p=p)
        return np.array(J(**kw)["jac_ode_x"])
    return f, jac


def peers(lib, lib_serialized, spec, fname, s, tol, core, rng=None):
    """({name: run returning the final state}, [(peer, reason skipped)], {peer family: largest
    right-hand side difference from odin's at random points}, notes)."""
    rng = rng or np.random.default_rng(0)
    grid, segs, x0 = core.output_grid(s), core.segments(s), core.initial_state(lib, s)
    pv = [core.parameter_vector(lib, fname, s, c, r) for _, _, c, r in segs]
    touts = segment_times(grid, segs)
    odin_f, jac_odin = odin_functions(lib, fname)     # the reference

    runs, skipped, checks, notes = {}, [], {}, []
    if have("numba") and have("scipy"):
        nbl = NumbaLoop(spec, with_jac=True)
        checks["numba right-hand side"] = check_rhs("numba", nbl.eval, odin_f, x0, pv[0], rng)

        def jac_nb(x, p):
            out = np.empty((nbl.n, nbl.n))
            nbl.j_core(np.asarray(x, float), np.asarray(p, float), out)
            return out
        checks["numba Jacobian"] = check_rhs("numba Jacobian", jac_nb, jac_odin, x0, pv[0], rng)
        notes.append(f"sympy's Jacobian of the {nbl.n} expressions took {nbl.jac_seconds:.1f} s "
                     f"(numba source and compilation {nbl.build_seconds:.1f} s)")
        runs.update(numba_scipy_runs(nbl, x0, touts, pv, tol, jac=True))
        runs["numba rhs + scipy odeint (LSODA, no Jacobian)"] = \
            numba_scipy_runs(nbl, x0, touts, pv, tol, jac=False)[
                "numba rhs + scipy odeint (LSODA)"]
        if have("numbalsoda"):
            runs.update(numbalsoda_runs(nbl, x0, touts, pv, tol))
        else:
            skipped.append(("numbalsoda", "package not installed (pip install -e '.[peers]'; "
                                          "it builds with a Fortran compiler)"))
    else:
        skipped.append(("numba + scipy, numbalsoda",
                        "numba or scipy not installed (pip install -e '.[peers]')"))
    fj, _, _ = casadi_loop(lib_serialized, fname)
    checks["CasADi jit-compiled right-hand side"] = check_rhs(
        "casadi", lambda x, p: np.array(fj(0.0, x, p)).ravel(), odin_f, x0, pv[0], rng)
    runs.update(casadi_runs(lib_serialized, fname, x0, touts, pv, tol))
    if have("jax") and have("diffrax"):
        fjax = jax_rhs(spec)
        checks["JAX right-hand side"] = check_rhs(
            "jax", lambda x, p: np.asarray(fjax(x, p)), odin_f, x0, pv[0], rng)
        runs.update(diffrax_runs(spec, x0, touts, pv, tol))
    else:
        skipped.append(("diffrax", "jax or diffrax not installed (pip install -e '.[peers]')"))
    return runs, skipped, checks, notes


def numba_function(spec):
    """numba.njit f(in_0, ..., in_m, out) of a spec (name, doc, inputs, outputs, ...): every
    input a float array, the outputs one after the other in out; with the sizes of each."""
    import numba as nb
    groups = [list(xs) for _, xs in spec[2]]
    exprs = [e for _, es in spec[3] for e in es]
    syms = [sp.Symbol(f"a{g}_{i}") for g, xs in enumerate(groups) for i in range(len(xs))]
    flat = [x for xs in groups for x in xs]
    sub = dict(zip(flat, syms))
    red_in = [sp.sympify(e).xreplace(sub) for e in exprs]
    reps, red = sp.cse(red_in, symbols=sp.numbered_symbols("c_"))
    pr = sp.printing.pycode
    args = [f"a{g}" for g in range(len(groups))]
    lines = [f"def {spec[0]}_nb({', '.join(args)}, out):"]
    used = set().union(*(e.free_symbols for e in red), *(e.free_symbols for _, e in reps))
    for g, xs in enumerate(groups):
        lines += [f"    a{g}_{i} = a{g}[{i}]" for i in range(len(xs))
                  if sp.Symbol(f"a{g}_{i}") in used]
    lines += [f"    {s} = {pr(e, fully_qualified_modules=True)}" for s, e in reps]
    lines += [f"    out[{k}] = {pr(e, fully_qualified_modules=True)}" for k, e in enumerate(red)]
    ns = {"math": __import__("math")}
    exec(compile("\n".join(lines) + "\n", f"<numba {spec[0]}>", "exec"), ns)
    return nb.njit(ns[f"{spec[0]}_nb"]), [len(xs) for xs in groups], [len(es) for _, es in
                                                                         spec[3]]


def check_function(name, nbf, F, sizes_in, rng, centres):
    """Largest relative difference of the numba function from odin's generated F (a
    casadi.Function of the same inputs) at N_CHECK random points around ``centres`` (one
    array per input); raises above CHECK_TOL."""
    n_out = sum(F.nnz_out(i) for i in range(F.n_out()))
    worst = 0.0
    for _ in range(N_CHECK):
        args = [c * rng.uniform(0.9, 1.1, len(c)) + rng.normal(0, 0.05, len(c))
                for c in centres]
        out = np.empty(n_out)
        nbf(*[np.asarray(a, float) for a in args], out)
        res = F(*args)
        res = res if isinstance(res, (list, tuple)) else [res]
        ref = np.concatenate([np.array(o, float).ravel() for o in res])
        worst = max(worst, float(np.max(np.abs(out - ref) / np.maximum(np.abs(ref), 1.0))))
    if not worst <= CHECK_TOL:
        raise AssertionError(f"peer {name}: differs from odin's {F.name()} by {worst:.2e}")
    return worst


def sampled_peer(lib, specs, s, z0, cmd, p, env, i_meas, rng=None):
    """The sampled-data loop written the obvious way: the controller (controller_<fb>) and the
    RK4 sub-steps of its own ODEs (ctlrhs_<fb>) compiled by numba, the plant (numba) over
    each period by scipy.integrate.odeint; a Python loop over the periods. Returns (run
    returning the state z at every sample, {function: largest difference from odin's})."""
    import numba as nb
    from scipy.integrate import odeint
    rng = rng or np.random.default_rng(1)
    from odin import params
    fb = params.SUFFIX[s.solver.feedback]   # the generated functions' suffix
    c, so = s.controller, s.solver
    ctl, _, ctl_out = numba_function(specs[f"controller_{fb}"])
    rhs, _, rhs_out = numba_function(specs[f"ctlrhs_{fb}"])
    plant, _, _ = numba_function(specs["plant"])
    nxi = specs[f"controller_{fb}"][2][1][1].__len__()
    nref = 6
    im = np.asarray(i_meas)
    checks = {}
    xp0, xi0, ref0, pre0 = z0[:6], z0[6:6 + nxi], z0[6 + nxi:12 + nxi], z0[12 + nxi:15 + nxi]
    meas0 = xp0[im]
    checks["controller"] = check_function(
        "controller", ctl, lib.function(f"controller_{fb}"), None, rng,
        [meas0, xi0, ref0, np.array([*pre0, cmd[0][2]]), p])
    tau0 = np.array([1.0, 1.0])
    checks["controller ODEs"] = check_function(
        "ctlrhs", rhs, lib.function(f"ctlrhs_{fb}"), None, rng,
        [meas0, tau0, xi0, ref0, pre0, cmd[0], p])
    checks["plant"] = check_function("plant", plant, lib.function("plant"), None, rng,
                                     [xp0, tau0, p, env])
    n_ctl, n_rhs = sum(ctl_out), sum(rhs_out)
    nz = nxi + nref + 3

    @nb.njit
    def step(meas, xi, ref, pre, cmdk, p, Ts, N):
        out = np.empty(n_ctl)
        ctl(meas, xi, ref, np.array([pre[0], pre[1], pre[2], cmdk[2]]), p, out)
        tau = out[:2].copy()
        z = np.concatenate((xi, ref, pre))
        h = Ts / N
        k1, k2, k3, k4 = np.empty(n_rhs), np.empty(n_rhs), np.empty(n_rhs), np.empty(n_rhs)
        for _ in range(N):
            rhs(meas, tau, z[:nxi], z[nxi:nxi + nref], z[nxi + nref:], cmdk, p, k1)
            zz = z + h / 2 * k1
            rhs(meas, tau, zz[:nxi], zz[nxi:nxi + nref], zz[nxi + nref:], cmdk, p, k2)
            zz = z + h / 2 * k2
            rhs(meas, tau, zz[:nxi], zz[nxi:nxi + nref], zz[nxi + nref:], cmdk, p, k3)
            zz = z + h * k3
            rhs(meas, tau, zz[:nxi], zz[nxi:nxi + nref], zz[nxi + nref:], cmdk, p, k4)
            z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return tau, z

    @nb.njit
    def plant_ode(x, t, tau, p, env):
        out = np.empty(6)
        plant(x, tau, p, env, out)
        return out

    Ts, N = float(c.sample_time), int(c.substeps)
    tspan = np.array([0.0, Ts])

    def run():
        K = len(cmd) - 1
        Z = np.empty((K + 1, 6 + nz))
        Z[0] = z0
        xp, zc = z0[:6].copy(), z0[6:].copy()
        for k in range(K):
            tau, zc = step(xp[im], zc[:nxi], zc[nxi:nxi + nref], zc[nxi + nref:], cmd[k], p,
                           Ts, N)
            xp = odeint(plant_ode, xp, tspan, args=(tau, p, env), rtol=so.rtol, atol=so.atol,
                        mxstep=so.max_num_steps)[-1]
            Z[k + 1, :6], Z[k + 1, 6:] = xp, zc
        return Z
    return run, checks


def batch_peers(lib, spec, scenarios, fname, core, tol):
    """{name: run returning the final states of every scenario} of the batch peers on the
    Monte Carlo's draws: numbalsoda LSODA in a numba loop over the runs (no Python in the
    loop), diffrax Dopri8 vmapped over the runs (one jit-compiled batch). Integration only:
    no diagnostics. Skipped (absent) when the package is missing."""
    runs, skipped = {}, []
    s0 = scenarios[0]
    grid, segs = core.output_grid(s0), core.segments(s0)
    touts = segment_times(grid, segs)
    X0 = np.array([core.initial_state(lib, s) for s in scenarios])
    P = np.array([[core.parameter_vector(lib, fname, s, c, r) for _, _, c, r in segs]
                  for s in scenarios])
    if have("numba") and have("numbalsoda"):
        import numba as nb
        from numbalsoda import lsoda
        nbl = NumbaLoop(spec, with_jac=False)
        addr = nbl.cfunc().address
        ta, tb = touts

        @nb.njit
        def loop(X0, P):
            out = np.empty_like(X0)
            ok = True
            for k in range(X0.shape[0]):
                u1, ok1 = lsoda(addr, X0[k].copy(), ta, data=P[k, 0].copy(), rtol=tol,
                                atol=tol, mxstep=100000)
                u2, ok2 = lsoda(addr, u1[-1].copy(), tb, data=P[k, 1].copy(), rtol=tol,
                                atol=tol, mxstep=100000)
                out[k] = u2[-1]
                ok = ok and ok1 and ok2
            return out, ok

        def run_nbl():
            x, ok = loop(X0, P)
            if not ok:
                raise RuntimeError("numbalsoda failed on a run")
            return x
        runs["numbalsoda LSODA, numba loop over the runs (1 thread)"] = run_nbl
    else:
        skipped.append(("numbalsoda batch", "numba or numbalsoda not installed"))
    if have("jax") and have("diffrax"):
        jax = jax_setup()
        import diffrax
        import jax.numpy as jnp
        f = jax_rhs(spec)
        term = diffrax.ODETerm(lambda t, y, args: f(y, args))
        T = [jnp.asarray(t) for t in touts]

        def one(x, p2):
            for t, p in zip(T, (p2[0], p2[1])):
                sol = diffrax.diffeqsolve(
                    term, diffrax.Dopri8(), t0=t[0], t1=t[-1], dt0=None, y0=x, args=p,
                    saveat=diffrax.SaveAt(t1=True),
                    stepsize_controller=diffrax.PIDController(rtol=tol, atol=tol),
                    max_steps=200000, throw=False)
                x = sol.ys[-1]
            return x
        jb = jax.jit(jax.vmap(one))
        Xj, Pj = jnp.asarray(X0), jnp.asarray(P)

        def run_jax():
            return np.asarray(jax.block_until_ready(jb(Xj, Pj)))
        runs["diffrax Dopri8, jax.vmap over the runs (JAX jit, 1 XLA thread)"] = run_jax
    else:
        skipped.append(("diffrax batch", "jax or diffrax not installed"))
    return runs, skipped, X0, P
