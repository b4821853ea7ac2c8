"""odin gains: is a gain set admissible, how fast does it converge, and better gains.

``check`` prints condition (10) and (47) with their margins, eps0 of (48), the bound (41) on
|tau_u*|, r_d^max, and the local convergence of the closed loop: the eigenvalues of its
Jacobian on the straight-line segment (an equilibrium of the error dynamics) and the Floquet
multipliers over one period on the circle (there the earth-fixed load turns relative to the
vehicle, so the error dynamics are periodic, not constant), both from the generated exact
Jacobians. ``tune`` minimizes a stated objective with IPOPT (casadi.nlpsol), with exact
sensitivities through CVODES, and writes the result as a scenario file.
"""
from __future__ import annotations

import math
import pathlib
import re
import sys

import casadi as ca
import numpy as np

from . import core, errors, loader, lyapunov, output, params, scenario as scenario_mod

# states of the error dynamics: the reference and the tau_ud prefilter do not depend on them,
# so the Jacobian is block-triangular and these rows and columns carry the tracking modes
REFERENCE_STATES = ("x_d", "y_d", "psi_d", "u_d", "v_d", "r_d", "tau_ud", "dtau_ud",
                    "ddtau_ud")


def bound_41(s):
    """|tau_u*| bounds: (41) as printed with the tau_Ev misprint fixed, and the tighter
    |tau_u*| <= |Omega| <= ||(k21 + max|tau_Eu|, k22 + max|tau_Ev|)|| + max|tau_ud|."""
    eu, ev = s.bounds.tau_El_max()
    tmax = max(abs(t) for t in s.reference.tau_ud_values())
    g = s.gains
    return g.k21 + g.k22 + eu + ev + 2 * tmax, math.hypot(g.k21 + eu, g.k22 + ev) + tmax


def r_d_max(s):
    """r_d^max = sqrt((tau_rd^max/d_r)^2 + r_d(t0)^2), below (10)."""
    trd = max(abs(v) for _, v in s.reference.tau_rd_steps)
    return math.sqrt((trd / s.vehicle.d_r) ** 2 + s.reference.nu_d0[2] ** 2)


def _error_indices(lib, mode):
    names = lib.names(f"ode_{params.SUFFIX[mode]}", "inputs", "x")
    return [i for i, n in enumerate(names) if n not in REFERENCE_STATES], names


def _on_reference(lib, s, segment, mode):
    """The closed-loop state on the reference of ``segment`` with zero errors (every estimate
    at its true load) and its parameter vector; lyapunov.LoadOutsideBoundsError (exit 2) when
    a true load is not strictly inside its bounds: then there is no such state
    (lyapunov.NO_EQUILIBRIUM)."""
    lyapunov.require_loads_inside(s, "the local convergence (the loop linearized on the "
                                     "reference)")
    L = s.true_loads()
    th = np.array([[L.tau_Eu, L.tau_Ev, L.tau_Er]])
    X, P = lyapunov.error_states(lib, s, np.zeros((1, 6)), th, segment, mode)
    return X[0], P[0]


def _dominant(lib, s, x0, p, idx, vec, k=3):
    """The mode's shape in the design's error coordinates: tracking errors (SI units),
    estimate errors (as fractions of each bound's half-width) and state-observer errors,
    normalized to the largest; the k largest. The map from states to those coordinates is
    differentiated by central differences along the eigenvector: this labels the mode, the
    eigenvalue itself is exact."""
    mode = s.solver.feedback
    D = lib.function(f"diagnostics_{params.SUFFIX[mode]}")
    dn = [n for n, _ in lib.entry["functions"][f"diagnostics_{params.SUFFIX[mode]}"]["outputs"]]
    b = s.bounds
    half = np.array([b.tau_Eu_max - b.tau_Eu_min, b.tau_Ev_max - b.tau_Ev_min,
                     b.tau_Er_max - b.tau_Er_min]) / 2

    def coords(x):
        out = D(x, p)
        return np.concatenate([np.array(out[dn.index("errors")]).ravel(),
                               np.array(out[dn.index("tau_hat")]).ravel() / half,
                               np.array(out[dn.index("state_tilde")]).ravel()])

    labels = (lib.names(f"diagnostics_{params.SUFFIX[mode]}", "outputs", "errors")
              + lib.names(f"diagnostics_{params.SUFFIX[mode]}", "outputs", "tau_hat")
              + (lib.names(f"diagnostics_{params.SUFFIX[mode]}", "outputs", "state_tilde")
                 if mode == "output" else []))
    mag = np.zeros(len(labels))
    for part in (vec.real, vec.imag):
        full = np.zeros(len(x0))
        full[idx] = part
        if not np.any(full):
            continue
        h = 1e-6 / max(np.abs(full).max(), 1e-300)
        d = (coords(x0 + h * full) - coords(x0 - h * full)) / (2 * h)
        mag += d[:len(labels)] ** 2
    mag = np.sqrt(mag)
    mag /= max(mag.max(), 1e-300)
    order = np.argsort(-mag)[:k]
    return [(labels[i], float(mag[i])) for i in order]


def line_mode(lib, s):
    """The slowest mode of the closed loop linearized on the straight-line segment (an
    equilibrium of the error dynamics): {'rate': 1/s, 'time_constant': s, 'eigenvalue',
    'dominant': the states that dominate it}. The eigenvalue is the one of largest real part of
    the generated exact Jacobian restricted to the error coordinates."""
    mode = s.solver.feedback
    F = lib.function(f"ode_{params.SUFFIX[mode]}")
    idx, names = _error_indices(lib, mode)
    x0, p = _on_reference(lib, s, "line", mode)
    xs = ca.MX.sym("x", len(names))
    ode = F(0, xs, ca.MX(0, 1), p, ca.MX(0, 1))[0]
    A = np.array(ca.Function("A", [xs], [ca.jacobian(ode, xs)])(x0))[np.ix_(idx, idx)]
    lam, vec = np.linalg.eig(A)
    k = int(np.argmax(lam.real))
    return {"rate": float(-lam[k].real), "time_constant": float(-1 / lam[k].real),
            "eigenvalue": complex(lam[k]), "eigenvalues": [complex(z) for z in lam],
            "dominant": _dominant(lib, s, x0, p, idx, vec[:, k])}


# CVODES' step limit over the circle's period in the Floquet analysis: at k3 = 1e8 it is
# reached after about 30 s
FLOQUET_MAX_STEPS = 1000000


def local_modes(lib, s):
    """{'line': ..., 'circle': ...}: slowest time constant (s), its rate, and the states that
    dominate its mode (normalized eigenvector magnitudes)."""
    params.check_groups(s)
    mode = s.solver.feedback
    F = lib.function(f"ode_{params.SUFFIX[mode]}")
    idx, names = _error_indices(lib, mode)
    xs = ca.MX.sym("x", len(names))
    out = {"line": line_mode(lib, s)}
    # circle: Floquet multipliers of one period 2 pi / r_d
    if s.reference.tau_rd_steps[-1][1] == 0:
        out["circle"] = None   # the scenario's reference never turns
        return out
    x0, p = _on_reference(lib, s, "circle", mode)
    T = 2 * math.pi / abs(x0[names.index("r_d")])
    # forward sensitivities (the 21 columns of the monodromy matrix integrated with the state),
    # their Newton matrix the state's: without the second-order correction of the augmented
    # Jacobian they need no second derivatives, which the generated code does not carry. The
    # adjoint sweep used before stopped with CV_TOO_MUCH_WORK from k3 = 300 on (its
    # interpolation between checkpoints); this takes k3 up to 1e6 (the fast mode of k3 is a
    # lightly damped oscillation at about 1.2 sqrt(k3) rad/s that every step must resolve)
    opts = {"abstol": 1e-10, "reltol": 1e-10, "max_num_steps": FLOQUET_MAX_STEPS,
            "second_order_correction": False}
    I = ca.integrator("period", "cvodes", F, 0.0, [T], opts)
    flow = ca.Function("flow", [xs], [I(x0=xs, p=p)["xf"]], {"ad_weight": 0.0,
                                                             "ad_weight_sp": 0.0})
    try:
        M = np.array(flow.jacobian()(x0, 0))[np.ix_(idx, idx)]
    except RuntimeError as e:        # CasADi's CVODES (k3 = 1e8: CV_TOO_MUCH_WORK)
        errors.reraise_if_interrupted(e)
        said = re.search(r'CVode\w* returned "\w+"', str(e))
        last = said.group(0) if said else str(e).strip().splitlines()[-1].rstrip(".")
        raise AnalysisError(
            f"the local convergence check on the circle failed: CVODES could not integrate "
            f"one period (T = {T:.4g} s) of the closed loop and its sensitivities with this "
            f"scenario's gains and reference ({last}); the conditions above hold, and odin "
            "sim shows the run itself") from None
    mu, vec = np.linalg.eig(M)
    k = int(np.argmax(np.abs(mu)))
    rate = -math.log(abs(mu[k])) / T
    out["circle"] = {"rate": rate, "time_constant": 1 / rate, "multiplier": complex(mu[k]),
                     "multipliers": [complex(v) for v in mu],
                     "period": T, "dominant": _dominant(lib, s, x0, p, idx, vec[:, k])}
    return out


def check(s, lib=None, file=None):
    """Print the admissibility report; return (ok, report dict). A scenario whose numbers
    are not finite (or not a Scenario) is refused first (params.validate_numbers): a NaN
    would pass (10) and (47)."""
    params.validate_numbers(s)
    say = lambda *a: print(*a, file=file or sys.stdout)  # noqa: E731
    t10, n10, m10 = params.condition_10(s)
    lhs, rhs, m47 = params.condition_47(s)
    ok10, ok47 = m10 > 0, m47 > 0
    eu, ev = s.bounds.tau_El_max()
    say(f"condition (10): |tau_ud| = {t10:.6g} N >= ||tau_El^max|| + varpi0 = {n10:.6g} N + "
        f"varpi0: margin varpi0 = {m10:.6g} N -> {'holds' if ok10 else 'FAILS'}")
    say(f"condition (47): ||(k21 + {eu:.6g}, k22 + {ev:.6g})|| = {lhs:.6g} N < |tau_ud| - "
        f"varpi0 = {rhs:.6g} N - varpi0: margin {m47:.6g} N -> {'holds' if ok47 else 'FAILS'}")
    report = {"condition_10_margin": m10, "condition_47_margin": m47}
    if not (ok10 and ok47):
        return False, report
    b41, tight = bound_41(s)
    say(f"eps0 of (48): Omega1^2 + Omega2^2 >= eps0^2 with eps0 = {m47:.6g} N")
    say(f"bound (41): |tau_u*| <= {b41:.6g} N (as printed, tau_Ev fixed); tighter "
        f"|tau_u*| <= |Omega| <= {tight:.6g} N")
    say(f"r_d^max = {r_d_max(s):.6g} rad/s")
    report.update(eps0=m47, bound_41=b41, bound_41_tight=tight, r_d_max=r_d_max(s))
    undefined = lyapunov.why_undefined(s)
    if undefined:   # (10), (47), (48), (41), r_d^max: gains and bounds; the linearization: loads
        say(f"local convergence, line and circle: not defined: {undefined}")
        report["local_convergence"] = f"not defined: {undefined}"
        return True, report
    lib = loader.library_for(s.solver.saturation, lib)
    modes = local_modes(lib, s)
    diverging = []
    for seg, m in modes.items():
        if m is None:
            say(f"local convergence, {seg}: no such segment (tau_rd is 0 at the end)")
            continue
        dom = ", ".join(f"{n} {w:.2f}" for n, w in m["dominant"])
        what = (f"eigenvalue {m['eigenvalue']:.6g}" if seg == "line" else
                f"Floquet multiplier {m['multiplier']:.6g} over T = {m['period']:.4g} s")
        if m["rate"] > 0:
            say(f"local convergence, {seg}: slowest time constant {m['time_constant']:.6g} s "
                f"({what}); mode dominated by {dom}")
            continue
        # a mode that does not decay: the loop leaves the reference from nearby
        grows = ("real part >= 0" if seg == "line" else
                 f"|multiplier| = {abs(m['multiplier']):.6g} >= 1: the errors grow by that "
                 "factor every period")
        say(f"local convergence, {seg}: FAILS, the loop diverges from the reference ({what}: "
            f"{grows}; growth time constant {-m['time_constant']:.6g} s); mode dominated by "
            f"{dom}")
        diverging.append(seg)
    report.update(modes=modes)
    if diverging:
        say("Theorem 4.1 also needs k3 and k4 large enough (k3* = rho2 k3 - c3 > 0, k4* = "
            "rho3 k4 - c4 > 0), which (10) and (47) do not check: raise k3 or k4")
        report["local_convergence"] = "diverges on the " + " and the ".join(diverging)
        return False, report
    return True, report


# ----------------------------------------------------------------------------- tuning
# z = (k1, k2, k3, k4): K1 = k1 I, K2 = k2 I, k3, k4; beta_u1 = beta_r1 stay fixed

def _with(s, z):
    k1, k2, k3, k4 = (float(v) for v in z)
    return s.replace(gains={"k11": k1, "k12": k1, "k21": k2, "k22": k2, "k3": k3, "k4": k4})


OBJECTIVES = {
    "ise": "int_0^T (||X1e||^2 + psi_e^2) dt",
    "itse": "int_0^T t (||X1e||^2 + psi_e^2) dt",
}


def _integrand(objective, e2, t):
    """The objective's integrand from e2 = ||X1e||^2 + psi_e^2 sampled at times t."""
    if objective == "ise":
        return e2
    return e2 * (ca.DM(t).T if isinstance(e2, ca.MX) else t)


def build_problem(lib, s, objective="itse"):
    """Objective (OBJECTIVES, trapezoid on the output grid) of the scenario's run, as a CasADi
    function of z = (k1, k2, k3, k4), with the samples of tau_u, tau_r for the actuator
    constraints. Sensitivities come from CVODES."""
    mode = s.solver.feedback
    fname = f"ode_{params.SUFFIX[mode]}"
    F = lib.function(fname)
    names_p = lib.names(fname, "inputs", "p")
    z = ca.MX.sym("z", 4)
    gain_of = {"k11": z[0], "k12": z[0], "k21": z[1], "k22": z[1], "k3": z[2], "k4": z[3]}
    grid = core.output_grid(s)
    x = ca.MX(core.initial_state(lib, s))
    xs, ps = [x], []
    so = s.solver
    opts = {"abstol": so.atol, "reltol": so.rtol, "max_num_steps": so.max_num_steps}
    for t0, t1, cmd, tau_rd in core.segments(s):
        p_num = core.parameter_vector(lib, fname, s, cmd, tau_rd)
        p = ca.vertcat(*[gain_of.get(n, ca.MX(float(v))) for n, v in zip(names_p, p_num)])
        tout = grid[(grid > t0 + 1e-12) & (grid <= t1 + 1e-12)]
        I = ca.integrator(f"tune{len(ps)}", "cvodes", F, t0, tout.tolist(), opts)
        xf = I(x0=x, p=p)["xf"]
        xs.append(xf)
        ps += [p] * (len(tout) + (1 if not ps else 0))
        x = xf[:, -1]
    X = ca.horzcat(*xs)
    P = ca.horzcat(*ps)
    # the serialized (SX) diagnostics carry derivatives; the compiled ones carry none
    D = loader.library(lib.saturation, "serialized").function(
        f"diagnostics_{params.SUFFIX[mode]}").map(len(grid))
    out = D(X, P)
    dnames = [n for n, _ in lib.entry["functions"][f"diagnostics_{params.SUFFIX[mode]}"]["outputs"]]
    errors = out[dnames.index("errors")]
    tau = out[dnames.index("tau")]
    integrand = _integrand(objective, ca.sum1(errors[0:2, :] ** 2) + errors[4, :] ** 2, grid)
    dt = np.diff(grid)
    J = ca.sum2((integrand[:, :-1] + integrand[:, 1:]) / 2 * ca.DM(dt).T)
    return z, J, tau


def objective_value(lib, s, objective="itse"):
    """The tuning objective of a scenario, by plain simulation (no sensitivities)."""
    check_objective(objective)
    r = core.simulate(s, lib)
    e = r.diag["errors"]
    f = _integrand(objective, e[:, 0] ** 2 + e[:, 1] ** 2 + e[:, 4] ** 2, r.t)
    return float(np.sum((f[1:] + f[:-1]) / 2 * np.diff(r.t)))


KS_RHO = 200.0  # sharpness of the Kreisselmeier-Steinhauser aggregate of the actuator limits


def _ks(v, rho=KS_RHO):
    """KS aggregate (1/rho) log sum exp(rho v_k) >= max_k v_k: one smooth, conservative
    constraint for the limits at every sample (its gradient costs one adjoint sweep)."""
    m = ca.mmax(v)
    return m + ca.log(ca.sum2(ca.exp(rho * (v - m)))) / rho


class AnalysisError(errors.RunError):
    """The numerical analysis of the gains (the circle's Floquet multipliers) failed (exit 1)."""


class _Progress(ca.Callback):
    """IPOPT's iteration callback: calls ``report(k, J, z)`` once per iteration with the
    objective in its own units (the NLP sees J / |J0|)."""

    def __init__(self, report, scale, nx, ng):
        ca.Callback.__init__(self)
        self.report, self.scale, self.nx, self.ng, self.k = report, scale, nx, ng, 0
        self.construct("tune_progress", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        n = ca.nlpsol_out(i)
        if n == "f":
            return ca.Sparsity.scalar()
        if n in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if n in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        self.report(self.k, float(arg[ca.nlpsol_out().index("f")]) * self.scale,
                    np.array(arg[ca.nlpsol_out().index("x")]).ravel())
        self.k += 1
        return [0]


# the box of the search over z = (k1, k2, k3, k4); the upper bound of k2 is |tau_ud| (47)
Z_LOWER = (0.05, 1.0, 0.5, 0.5)
Z_UPPER = (5.0, None, 50.0, 100.0)


def varpi0_limit(s):
    """The margins varpi0 for which some gains of the search satisfy (47): (47) asks
    ||(k2 + max|tau_Eu|, k2 + max|tau_Ev|)|| < |tau_ud| - varpi0, whose left side grows with
    k2 >= 0 and is smallest at the smallest k2 searched (Z_LOWER[1]); so varpi0 must be below
    |tau_ud| - ||(k2_min + max|tau_Eu|, k2_min + max|tau_Ev|)||. Returns (that limit,
    |tau_ud| (the smallest value of the schedule), the smallest left side). (47) with
    varpi0 > 0 implies (10)."""
    eu, ev = s.bounds.tau_El_max()
    tud = min(abs(t) for t in s.reference.tau_ud_values())
    lhs = math.hypot(Z_LOWER[1] + eu, Z_LOWER[1] + ev)
    return tud - lhs, tud, lhs


def check_varpi0(s, varpi0, option="varpi0"):
    """Refuse (ParameterError, exit 2) a margin varpi0 no gains of the search can keep in
    (47), before IPOPT runs."""
    limit, tud, lhs = varpi0_limit(s)
    if not varpi0 < limit:
        eu, ev = s.bounds.tau_El_max()
        raise params.ParameterError(
            f"{option} = {varpi0:g} N: no gains satisfy (47) with this margin. (47) asks "
            f"||(k21 + {eu:.6g}, k22 + {ev:.6g})|| < |tau_ud| - varpi0 = {tud:.6g} N - varpi0, "
            f"and its left side is at least ||({Z_LOWER[1]:g} + {eu:.6g}, {Z_LOWER[1]:g} + "
            f"{ev:.6g})|| = {lhs:.6g} N at the smallest K2 the tuning searches "
            f"(k2 >= {Z_LOWER[1]:g}); so varpi0 must be below {tud:.6g} - {lhs:.6g} = "
            f"{limit:.6g} N" + ("" if limit > 0 else
                                " (not positive: with these bounds and tau_ud no varpi0 > 0 "
                                "works; (10) itself needs |tau_ud| > ||tau_El^max||)"))


def check_objective(objective, option="objective"):
    """Refuse (ParameterError) an objective that is not one of OBJECTIVES' names."""
    if not (isinstance(objective, str) and objective in OBJECTIVES):
        raise params.ParameterError(f"{option} must be one of {', '.join(sorted(OBJECTIVES))}:"
                                    f" got {objective!r}")


# IPOPT's max_iter is a C int
MAX_ITER = 2 ** 31 - 1


def check_tune(s, tau_u_max, tau_r_max, varpi0, max_iter, objective,
               option=lambda name: name):
    """Refuse (ParameterError) what ``tune`` cannot take, before IPOPT runs: limits and
    margin that are not positive finite numbers, an iteration limit that is not a whole
    number 1 .. MAX_ITER, an unknown objective, then the scenario (params.validate) and a
    margin no gains of the search can keep (check_varpi0). ``option(name)`` names an argument in the
    messages (the command line's --tau-u-max)."""
    for name, v in (("tau_u_max", tau_u_max), ("tau_r_max", tau_r_max), ("varpi0", varpi0)):
        if not (params.is_real(v) and math.isfinite(v) and v > 0):
            raise params.ParameterError(f"{option(name)} must be positive and finite: got "
                                        f"{float(v) if params.is_real(v) else repr(v)}")
    if not (params.is_whole(max_iter) and 1 <= max_iter <= MAX_ITER):
        raise params.ParameterError(f"{option('max_iter')} must be 1 .. {MAX_ITER} (IPOPT's "
                                    f"iteration limit is a 32-bit integer): got {max_iter!r}")
    check_objective(objective, option("objective"))
    params.validate(s)
    check_varpi0(s, varpi0, option("varpi0"))


def tune(s, tau_u_max, tau_r_max, varpi0, lib=None, max_iter=60, objective="itse",
         verbose=False, progress=None):
    """Minimize J over (k1, k2, k3, k4) subject to (47) with margin varpi0, beta >= 2 (kept at
    the scenario's values), |tau_u| <= tau_u_max and |tau_r| <= tau_r_max at every output
    sample (each aggregated into one KS constraint). Start: the scenario's gains. IPOPT is
    silent unless ``verbose``; ``progress(k, J, z)`` is called at every iteration.
    Returns (tuned scenario, solver stats). What it cannot take is refused first
    (check_tune)."""
    check_tune(s, tau_u_max, tau_r_max, varpi0, max_iter, objective)
    tau_u_max, tau_r_max, varpi0 = float(tau_u_max), float(tau_r_max), float(varpi0)
    lib = loader.library_for(s.solver.saturation, lib)
    z, J, tau = build_problem(lib, s, objective)
    eu, ev = s.bounds.tau_El_max()
    tud = min(abs(t) for t in s.reference.tau_ud_values())
    g47 = ca.sqrt((z[1] + eu) ** 2 + (z[1] + ev) ** 2) - (tud - varpi0)
    g_u = _ks((tau[0, :] / tau_u_max) ** 2 - 1)
    g_r = _ks((tau[1, :] / tau_r_max) ** 2 - 1)
    # reverse mode through CVODES: forward sensitivities would need second derivatives of the
    # generated closed loop
    Fz = ca.Function("Fz", [z], [J, ca.vertcat(g47, g_u, g_r)],
                     {"ad_weight": 1.0, "ad_weight_sp": 1.0})
    z0 = _z0(s)
    J0 = float(Fz(z0)[0])
    zz = ca.MX.sym("z", 4)
    Jz, gz = Fz(zz)
    opts = {"ipopt.max_iter": max_iter, "ipopt.hessian_approximation": "limited-memory",
            "ipopt.tol": 1e-6}
    if not verbose:   # print_level 0 alone still prints IPOPT's banner; sb suppresses it
        opts.update({"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes"})
    if progress is not None:
        cb = _Progress(progress, abs(J0), 4, 3)
        opts["iteration_callback"] = cb
    solver = ca.nlpsol("tune", "ipopt", {"x": zz, "f": Jz / abs(J0), "g": gz}, opts)
    # box: the admissible K2 is bounded by (47) itself
    lbz = list(Z_LOWER)
    ubz = [tud if u is None else u for u in Z_UPPER]
    sol = solver(x0=z0, lbx=lbz, ubx=ubz, lbg=[-np.inf] * 3, ubg=[0.0] * 3)
    stats = solver.stats()
    zt = np.array(sol["x"]).ravel()
    return _with(s, zt), {"status": stats["return_status"], "iterations": stats["iter_count"],
                          "objective_start": J0, "objective": float(sol["f"]) * abs(J0),
                          "z": zt.tolist()}


def table_row(s, lib=None):
    """Measured numbers of a scenario for the README table."""
    lib = loader.library_for(s.solver.saturation, lib)
    undefined = lyapunov.why_undefined(s)
    modes = {"line": None, "circle": None} if undefined else local_modes(lib, s)
    r = core.simulate(s, lib)
    big = np.abs(r.diag["errors"]).max(axis=1)
    above = np.nonzero(big >= 1e-3)[0]
    t3 = (r.t[above[-1] + 1] if above[-1] + 1 < len(r.t) else None) if len(above) else 0.0
    peak = np.abs(r.diag["tau"]).max(axis=0)
    if undefined:   # no equilibrium to linearize about; the run itself is well defined
        tau_line = tau_circle = None
    else:
        tau_line = modes["line"]["time_constant"]
        tau_circle = modes["circle"]["time_constant"] if modes["circle"] else float("nan")
    return {"tau_line": tau_line, "tau_circle": tau_circle,
            "time_constants_not_defined": undefined,
            "t_1e-3": t3,
            "peak_tau_u": float(peak[0]), "peak_tau_r": float(peak[1]),
            "objective": objective_value(lib, s)}


def _z0(s):
    g = s.gains
    return [g.k11, g.k21, g.k3, g.k4]


if __name__ == "__main__":
    errors.not_a_command("odin.gains", "odin gains")
