"""odin certificate: is V4' negative definite near the reference for some rho > 0?

H(rho, phi) = d^2 V4'/de^2 at e = 0, e = col(X1e, X2e, psi_e, r_e) (26), (52), with the
estimate errors held at zero (tau~ = 0 (25); with output feedback also X2~ = 0, r~ = 0 (70)).
V4 (61) = rho1 |X1e|^2/2 + m |X2e|^2/2 + rho2 psi_e^2/2 + rho3 J r_e^2/2 and the closed loop does
not depend on rho (the weights change no control), so H(rho, phi) = H0(phi) + rho1 H1(phi)
+ rho2 H2(phi) + rho3 H3(phi) is affine in rho. H0 (the m |X2e|^2/2 term) is not zero.

Why this is the local question of Theorem 4.1: estimate errors at zero stay zero ((25) and
(70) make tau~ = 0, and X2~ = 0, r~ = 0, invariant), and the tracking errors then obey a
closed system, autonomous on the straight line and periodic in the phase phi = psi_d
(mod 2 pi) on the circle (the earth-fixed loads turn relative to the path). (C5) with
tau~ = 0 bounds V4' above by -k1*|X1e|^2 - X2e^T K2 sigma(X2e) - k2*|X2e|^2 - k3* psi_e^2
- k4* r_e^2; both sides vanish to second order at e = 0, so (C5) with k_i* > 0 implies
H(rho, phi) <= -2 diag(k1*, k1*, k2* + k21 sigma'(0), k2* + k22 sigma'(0), k3*, k4*) < 0 at every
phi. Conversely H(rho, phi) <= -t I with t > 0 for every phi makes V4 a strict local Lyapunov
function of the tracking-error system (uniformly in time on the circle), and the cascade with
the exponentially convergent estimate errors (Lemmas 3.1, 3.2) keeps the origin locally
exponentially stable.

The Hessian is taken by CasADi's automatic differentiation through the serialized generated
functions (cost_<mode> output V4_dot; diagnostics_<mode> and observer_centre_<mode> place a
closed-loop state at given errors), in path-frame coordinates for X1e, X2e (an orthogonal change
of variables, so the eigenvalues are those of the earth-frame Hessian). With output feedback V4
is (61) on the errors of the estimates (X2e from Xhat2, r_e from r_hat); with the observer
errors at zero it is the same function of the same errors as with state feedback.

A semidefinite program (cvxpy with Clarabel) maximises t subject to H(rho, phi_k) + t I <= 0 at
the sampled phases phi_k, rho >= 0. If its optimum is t <= 0 no rho works, even at the samples
alone, and ``dual_certificate`` returns matrices Z_k >= 0 that prove it, checked in exact
rational arithmetic by ``verify_certificate``. If t > 0, ``every_phase`` bounds the eigenvalues
of P^-1/2 H P^-1/2 between the samples (a derivative bound in the phase times the spacing) and
so proves, or fails to prove, V4' <= -gamma V4 to second order at every phase.
"""
from __future__ import annotations

import dataclasses
import importlib.util
import math
import sys
import textwrap
import warnings
from fractions import Fraction

import casadi as ca
import numpy as np

from . import core, errors, loader, lyapunov, params

SEGMENTS = ("line", "circle")
MODES = ("state", "output")
ERRORS = ("X1e1", "X1e2", "X2e1", "X2e2", "psi_e", "r_e")
RHO = ("rho1", "rho2", "rho3")
N_PHASES = 64          #: phases sampled on the circle in the SDP, spacing 2 pi / 64 rad
CERT_PHASES = 256      #: phases of the every-phase bound at fixed rho (every_phase)

# The work and memory of a run, estimated before it starts (check_work). Measured on 2 shared
# cores, the circle of the paper's gains (no rho: SDP, dual SDP, exact check in fractions) at
# --phases 4096 and 8192: 66.9 s and 149 s, 914 MB and 1.58 GB peak, so about 165 kB and
# 18 ms a phase above some 250 MB; a feasible case (fast, k4 = 80: SDP, six range SDPs, the
# every-phase bound) at 256 and 512 phases: 25 ms and 130 kB a phase. MAX_PHASES = 10^4 keeps a
# run near 2 GB and 4 minutes. (CLARABEL already fails on the feasible case at 1024 phases.)
MAX_PHASES = 10_000
BYTES_BASE, BYTES_PER_PHASE = 250e6, 165e3
SECONDS_PER_PHASE = 25e-3


def check_work(n_phases):
    """Refuse (ParameterError, exit 2) fewer than 4 phases, or more than MAX_PHASES with the
    estimated time and memory; call before any work."""
    if not params.is_whole(n_phases) or n_phases < 4:
        raise params.ParameterError(f"--phases must be a whole number >= 4: got {n_phases!r}")
    if n_phases > MAX_PHASES:
        phases = params.as_float(n_phases)     # any integer: --phases of 400 digits too
        t = SECONDS_PER_PHASE * phases
        took = (f"{t:.3g} s ({t / 3600:.3g} h " if math.isfinite(t) else
                f"{params.format_duration(t)} (")
        raise params.ParameterError(
            f"--phases {params.format_count(n_phases, grouped=True)} exceeds the cap of "
            f"{MAX_PHASES:,}: the SDPs and the exact check of the circle would take about "
            f"{params.format_bytes(BYTES_BASE + BYTES_PER_PHASE * phases)} of memory "
            f"({BYTES_PER_PHASE / 1e3:g} kB a phase) and about "
            f"{took}at {SECONDS_PER_PHASE * 1e3:g} ms a phase); "
            f"the default {N_PHASES} phases already space them 2 pi / {N_PHASES} rad, and "
            "every_phase bounds H between them")


# sigma^-1 of each generated saturation function, as CasADi expressions
SIGMA_INVERSE = {"tanh": ca.atanh, "algebraic": lambda y: y / ca.sqrt(1 - y * y)}


class CertificateError(errors.RunError):
    """The SDP solver failed or returned a status that proves nothing."""


def steady_reference(scenario, segment):
    """(u_d m/s, v_d m/s, r_d rad/s, tau_rd N m) at the steady state of the reference model (9)
    on a segment: r_d = tau_rd/d_r, u_d = tau_ud d_l/(d_l^2 + (m r_d)^2), v_d = -m u_d r_d/d_l."""
    v, ref = scenario.vehicle, scenario.reference
    tau_ud = ref.tau_ud0
    tau_rd = 0.0 if segment == "line" else ref.tau_rd_steps[-1][1]
    r_d = tau_rd / v.d_r
    u_d = tau_ud * v.d_l / (v.d_l ** 2 + (v.m * r_d) ** 2)
    return u_d, -v.m * u_d * r_d / v.d_l, r_d, tau_rd


def state_at_errors(lib, mode, e, psi_d, nu_d, p):
    """Closed-loop state x (ode_<mode> order) with tracking errors e = (X1e, X2e, psi_e, r_e),
    the reference at (x_d, y_d) = 0, heading psi_d (rad), velocities nu_d = (u_d, v_d, r_d),
    tau_ud = tau_ud_cmd, its derivatives 0, and every estimate at the true load (tau~ = 0; with
    output feedback Xhat2 = X2, r_hat = r). CasADi SX in, SX out (differentiable in e, psi_d, p).

    alpha_1 depends only on X1e and the reference, alpha_psi not on psi, alpha_r not on r, and
    the estimates fix xi given the measurements: three passes through diagnostics_<mode> and
    observer_centre_<mode> place the state exactly (the same order as odin.lyapunov)."""
    names = lib.names(f"ode_{params.SUFFIX[mode]}", "inputs", "x")
    pn = lib.names(f"ode_{params.SUFFIX[mode]}", "inputs", "p")
    P = {n: p[i] for i, n in enumerate(pn)}
    idx = {n: i for i, n in enumerate(names)}
    diag = lib.function(f"diagnostics_{params.SUFFIX[mode]}")
    centre = lib.function(f"observer_centre_{params.SUFFIX[mode]}")
    meas_names = lib.names(f"observer_centre_{params.SUFFIX[mode]}", "inputs", "meas")
    xi_names = lib.names(f"observer_centre_{params.SUFFIX[mode]}", "inputs", "xi")
    pc = ca.vertcat(*[P[n] for n in lib.names(f"observer_centre_{params.SUFFIX[mode]}", "inputs",
                                              "p")])
    alpha_names = lib.names(f"diagnostics_{params.SUFFIX[mode]}", "outputs", "alphas")
    sig_inv = SIGMA_INVERSE[lib.saturation]
    target = []
    for c in ("Eu", "Ev", "Er"):
        lo, hi = P[f"tau_{c}_min"], P[f"tau_{c}_max"]
        target.append(sig_inv((P[f"tau_{c}"] - (hi + lo) / 2) / ((hi - lo) / 2)))
    est_xi = [n for n in xi_names if n.startswith("xi_")]
    x = [ca.SX(0)] * len(names)

    def put(n, val):
        x[idx[n]] = val

    put("psi_d", psi_d)
    for i, n in enumerate(("u_d", "v_d", "r_d")):
        put(n, nu_d[i])
    put("tau_ud", P["tau_ud_cmd"])
    put("x", e[0])
    put("y", e[1])
    X2 = None
    for step in range(3):
        al = diag(ca.vertcat(*x), p)[1]
        A = {n: al[i] for i, n in enumerate(alpha_names)}
        if step == 0:
            X2 = [e[2] + A["alpha11"], e[3] + A["alpha12"]]
        elif step == 1:
            put("psi", e[4] + A["alpha_psi"])
        elif step == 2:
            put("r", e[5] + A["alpha_r"])
        psi = x[idx["psi"]]
        put("u", ca.cos(psi) * X2[0] + ca.sin(psi) * X2[1])
        put("v", -ca.sin(psi) * X2[0] + ca.cos(psi) * X2[1])
        if mode == "output":
            put("Xhat21", X2[0])
            put("Xhat22", X2[1])
            put("r_hat", x[idx["r"]])
        meas = ca.vertcat(*[x[idx[n]] for n in meas_names])
        xi_now = ca.vertcat(*[x[idx[n]] for n in xi_names])
        xi0 = centre(meas, xi_now, pc)
        for i, n in enumerate(xi_names):
            put(n, xi0[i])
        for n, a in zip(est_xi, target):
            put(n, x[idx[n]] + a)
    return ca.vertcat(*x)


@dataclasses.dataclass
class Case:
    """One local question: preset (a name or a Scenario), feedback mode, segment."""
    preset: str
    mode: str
    segment: str

    def __str__(self):   # in messages: not the whole Scenario a scenario file gives
        what = self.preset if isinstance(self.preset, str) else "the scenario"
        return f"{what}, {self.mode} feedback, {self.segment}"


def hessian_function(lib, mode):
    """CasADi Functions of (psi_d, nu_d, p), p the ode_<mode> parameter vector, at e = 0:
    ``H``: (V4', H) and ``D``: (dH/dpsi_d, d^2H/dpsi_d^2), with H = T^T (d^2V4'/de^2) T the
    Hessian in path-frame coordinates, T = blkdiag(R(psi_d), R(psi_d), 1, 1) (R the rotation by
    psi_d): X1e = R X1e_path, X2e = R X2e_path. T is orthogonal, so H and d^2V4'/de^2 have the
    same eigenvalues; in the path frame H varies with the phase only through the direction of
    the load relative to the path, and its phase derivatives stay small."""
    e = ca.SX.sym("e", 6)
    psi_d = ca.SX.sym("psi_d")
    nu_d = ca.SX.sym("nu_d", 3)
    p = ca.SX.sym("p", len(lib.names(f"ode_{params.SUFFIX[mode]}", "inputs", "p")))
    x = state_at_errors(lib, mode, e, psi_d, nu_d, p)
    k = lib.names(f"cost_{params.SUFFIX[mode]}", "outputs", "cost").index("V4_dot")
    vdot = lib.function(f"cost_{params.SUFFIX[mode]}")(x, p)[k]
    c, s = ca.cos(psi_d), ca.sin(psi_d)
    R = ca.vertcat(ca.horzcat(c, -s), ca.horzcat(s, c))
    T = ca.diagcat(R, R, ca.SX.eye(2))
    H = ca.mtimes([T.T, ca.hessian(vdot, e)[0], T])
    H = ca.substitute(H, e, ca.DM.zeros(6))
    dH = ca.jacobian(ca.vec(H), psi_d)
    ddH = ca.jacobian(dH, psi_d)
    v0 = ca.substitute(vdot, e, ca.DM.zeros(6))
    return (ca.Function("H", [psi_d, nu_d, p], [v0, H]),
            ca.Function("D", [psi_d, nu_d, p], [ca.reshape(dH, 6, 6), ca.reshape(ddH, 6, 6)]))


@dataclasses.dataclass
class Family:
    """The affine family H(rho, phi_k) = H[k, 0] + sum_i rho_i H[k, i] on a phase grid.

    phases: psi_d (rad) of the grid (one heading on the line); H: K x 4 x 6 x 6, symmetrised;
    affinity_residual: max |H(rho5) - (H0 + sum_i rho5_i H_i)| / max |H(rho5)| at a fifth rho;
    vdot0: max |V4'| at e = 0 over the grid (J/s), zero since e = 0 is a solution;
    context: (library, (u_d, v_d, r_d), parameter vector, indices of rho in it)."""
    case: Case
    phases: np.ndarray
    H: np.ndarray
    affinity_residual: float
    vdot0: float
    context: tuple = dataclasses.field(default=None, repr=False)

    def at(self, rho):
        """H(rho, phi_k) for every sampled phase (K x 6 x 6)."""
        c = np.concatenate([[1.0], np.asarray(rho, float)])
        return np.tensordot(c, np.moveaxis(self.H, 1, 0), axes=1)


def scenario_of(preset, mode, gains=None):
    """The preset's scenario (``preset`` a name of odin.params.PRESETS, or a Scenario) in the
    given feedback mode with optional gain overrides, validated; LoadOutsideBoundsError when a
    true load is not strictly inside its bounds."""
    if isinstance(preset, params.Scenario):
        s = preset.replace(solver={"feedback": mode})
    else:
        s = params.PRESETS[preset](feedback=mode)
    if gains:
        s = s.replace(gains=dict(gains))
    with warnings.catch_warnings():    # a load on or outside its bounds: refused below
        warnings.simplefilter("ignore", params.LoadOutsideBoundsWarning)
        params.validate(s)
    # H is taken with every estimate at its true load (tau~ = 0): a state that exists only
    # for loads strictly inside their bounds (odin.lyapunov.NO_EQUILIBRIUM)
    lyapunov.require_loads_inside(s, "H(rho, phi) at the reference with tau~ = 0")
    return s


def family(case, gains=None, n_phases=N_PHASES, lib=None):
    """H_0..H_3 of ``case`` at e = 0, by CasADi AD through the serialized generated functions,
    on the line at the Section 6 heading psi_d = eta_d0[2], on the circle at the n_phases
    phases psi_d = 2 pi k / n_phases. H at rho = 0 and at the three unit vectors gives H0..H3;
    H at a fifth rho checks the affinity."""
    check_work(n_phases)
    s = scenario_of(case.preset, case.mode, gains)
    lib = loader.library_for(s.solver.saturation, lib, backend="serialized")
    FH, _ = _hessian_function_cached(lib, case.mode)
    u_d, v_d, r_d, tau_rd = steady_reference(s, case.segment)
    fname = f"ode_{params.SUFFIX[case.mode]}"
    p = core.parameter_vector(lib, fname, s, s.reference.tau_ud0, tau_rd)
    pn = lib.names(fname, "inputs", "p")
    ir = [pn.index(n) for n in RHO]
    rhos = [np.zeros(3), *np.eye(3), np.array([3.0, 7.0, 11.0])]
    if case.segment == "line":
        phases = np.array([float(s.reference.eta_d0[2])])
    else:
        phases = 2 * np.pi * np.arange(n_phases) / n_phases
    K = len(phases)
    vds, Hr = [], []
    for rho in rhos:
        q = p.copy()
        q[ir] = rho
        vd, H = (np.array(a) for a in FH.map(K)(phases, [u_d, v_d, r_d], q))
        vds.append(np.abs(vd).max())
        Hr.append(H.reshape(6, K, 6).transpose(1, 0, 2))
    Hs = [Hr[0]] + [Hr[i] - Hr[0] for i in (1, 2, 3)]
    rec = Hs[0] + sum(rhos[4][i] * Hs[i + 1] for i in range(3))
    resid = float(np.abs(rec - Hr[4]).max() / np.abs(Hr[4]).max())
    H = np.stack([0.5 * (h + np.swapaxes(h, 1, 2)) for h in Hs], axis=1)
    return Family(case, phases, H, resid, float(max(vds)), (lib, (u_d, v_d, r_d), p, ir))


def hessian_at(case, rho, psi_d, gains=None, frame="path", lib=None):
    """H(rho, psi_d) = d^2 V4'/de^2 at e = 0 at one heading psi_d (rad) of the case's segment,
    in path-frame (``frame='path'``) or earth-frame (``'earth'``, e = (X1e, X2e earth-fixed,
    psi_e, r_e) as in diagnostics_<mode>) coordinates."""
    s = scenario_of(case.preset, case.mode, gains)
    lib = loader.library_for(s.solver.saturation, lib, backend="serialized")
    FH, _ = _hessian_function_cached(lib, case.mode)
    u_d, v_d, r_d, tau_rd = steady_reference(s, case.segment)
    fname = f"ode_{params.SUFFIX[case.mode]}"
    p = core.parameter_vector(lib, fname, s, s.reference.tau_ud0, tau_rd)
    pn = lib.names(fname, "inputs", "p")
    p[[pn.index(n) for n in RHO]] = rho
    H = np.array(FH(psi_d, [u_d, v_d, r_d], p)[1])
    H = 0.5 * (H + H.T)
    if frame == "path":
        return H
    if frame != "earth":
        raise ValueError(f"frame must be 'path' or 'earth': got {frame!r}")
    c, sn = math.cos(psi_d), math.sin(psi_d)
    T = np.eye(6)
    T[0:2, 0:2] = T[2:4, 2:4] = [[c, -sn], [sn, c]]
    return T @ H @ T.T


_F_CACHE = {}


def _hessian_function_cached(lib, mode):
    key = (lib.saturation, lib.backend, mode)
    if key not in _F_CACHE:
        _F_CACHE[key] = hessian_function(lib, mode)
    return _F_CACHE[key]


@dataclasses.dataclass
class Answer:
    """The SDP's answer for one family. t: the largest margin with H(rho, phi_k) + t I <= 0
    at every sampled phase (units of H: W per squared unit of the errors); rho: the weights
    that attain it; status: the solver's. Neither verdict rests on the solver's accuracy: "no
    rho" on the exactly checked dual certificate, "feasible" on eigenvalues at rho."""
    t: float
    rho: np.ndarray
    status: str


def _sdp(fam, solver=None):
    import cvxpy as cp   # optional extra "sdp"
    rho = cp.Variable(3, nonneg=True)
    t = cp.Variable()
    I = np.eye(6)
    cons = [fam.H[k, 0] + sum(rho[i] * fam.H[k, i + 1] for i in range(3)) + t * I << 0
            for k in range(len(fam.phases))]
    prob = cp.Problem(cp.Maximize(t), cons)
    _run(prob, fam, solver)
    return Answer(float(t.value), np.array(rho.value), prob.status)


def _run(prob, fam, solver):
    import warnings

    import cvxpy as cp
    with warnings.catch_warnings():   # an inaccurate solution shows in prob.status instead
        warnings.simplefilter("ignore", UserWarning)
        try:
            prob.solve(solver=solver or cp.CLARABEL)
        except cp.error.SolverError as exc:
            raise CertificateError(f"the SDP solver failed for {fam.case}: {exc}; nothing is "
                                   "proved; try another solver (--solver SCS)") from exc
    if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        raise CertificateError(f"the SDP solver returned {prob.status!r} for {fam.case}; "
                               "nothing is proved; try another solver (--solver SCS)")


def solve(fam, solver=None):
    """max t s.t. H(rho, phi_k) + t I <= 0 at every sampled phase, rho >= 0. t <= 0 proves that
    no rho >= 0 makes H negative definite at every phase (dual_certificate gives the proof);
    t > 0 holds at the samples, and every_phase extends it to every phase."""
    return _sdp(fam, solver)


RHO_CAP = 1e9   #: rho_i above this is reported as unbounded by feasible_ranges


def feasible_ranges(fam, t=0.0, solver=None):
    """min and max of each rho_i over {rho >= 0 : H(rho, phi_k) + t I <= 0 at every sampled
    phase, rho_i <= RHO_CAP} (the closure of the feasible set for t = 0): 3 x 2 array, a max at
    RHO_CAP meaning unbounded as far as the solver can tell; None when the set is empty."""
    import cvxpy as cp
    rho = cp.Variable(3, nonneg=True)
    I = np.eye(6)
    cons = [fam.H[k, 0] + sum(rho[i] * fam.H[k, i + 1] for i in range(3)) + t * I << 0
            for k in range(len(fam.phases))] + [rho <= RHO_CAP]
    out = np.zeros((3, 2))
    for i in range(3):
        for j, sense in enumerate((cp.Minimize, cp.Maximize)):
            prob = cp.Problem(sense(rho[i]), cons)
            try:
                _run(prob, fam, solver)
            except CertificateError:
                if prob.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
                    return None
                raise
            out[i, j] = rho.value[i]
    return out


def dual_certificate(fam, delta=1e-4, solver=None):
    """Z_k >= 0 with sum_k tr Z_k = 1 and sum_k tr(Z_k H_ik) >= delta (i = 1, 2, 3) that
    maximises s0 = sum_k tr(Z_k H0_k): the dual of ``solve``'s sampled program. If s0 > 0 then
    for every rho >= 0, sum_k tr(Z_k H(rho, phi_k)) >= s0 > 0, so some sampled phase has
    lambda_max(H(rho, phi_k)) >= s0: no rho works. Returns Z (K x 6 x 6) or None when s0 <= 0."""
    import cvxpy as cp
    K = len(fam.phases)
    Z = [cp.Variable((6, 6), PSD=True) for _ in range(K)]
    s = [sum(cp.trace(Z[k] @ fam.H[k, i]) for k in range(K)) for i in range(4)]
    prob = cp.Problem(cp.Maximize(s[0]), [sum(cp.trace(z) for z in Z) == 1]
                      + [s[i] >= delta for i in (1, 2, 3)])
    _run(prob, fam, solver)
    if prob.value <= 0:
        return None
    return np.array([0.5 * (z.value + z.value.T) for z in Z])


def verify_certificate(fam, Z):
    """Exact check of a dual certificate in rational arithmetic. Z_k is rebuilt as V_k V_k^T
    with V_k = Q sqrt(max(Lambda, 0)) converted exactly to fractions (so it is PSD exactly),
    scaled to sum_k tr Z_k = 1, and s_i = sum_k tr(Z_k H_ik) is computed exactly from the
    floating-point H_ik. Returns (s0, s1, s2, s3) as Fractions; the certificate holds when
    s0 > 0 and s1, s2, s3 >= 0: then lambda_max(H(rho, phi_k)) >= s0 at some sampled phase for
    every rho >= 0."""
    K = len(fam.phases)
    Vs = []
    for z in Z:
        lam, Q = np.linalg.eigh(z)
        V = Q * np.sqrt(np.clip(lam, 0, None))
        Vs.append([[Fraction(float(v)) for v in row] for row in V])
    Zs = [[[sum(V[a][c] * V[b][c] for c in range(6)) for b in range(6)] for a in range(6)]
          for V in Vs]
    tr = sum(Zk[a][a] for Zk in Zs for a in range(6))
    out = []
    for i in range(4):
        acc = Fraction(0)
        for k in range(K):
            Hk = fam.H[k, i]
            acc += sum(Zs[k][a][b] * Fraction(float(Hk[b, a])) for a in range(6)
                       for b in range(6))
        out.append(acc / tr)
    return tuple(out)


def lambda_max(fam, rho, dps=50):
    """max over the sampled phases of lambda_max(H(rho, phi_k)), by numpy.linalg.eigvalsh and
    by mpmath.eigsy at ``dps`` digits on the same matrices: (numpy, mpmath as float)."""
    import mpmath   # optional extra "sdp"
    Hs = fam.at(rho)
    npv = float(max(np.linalg.eigvalsh(h).max() for h in Hs))
    best = None
    with mpmath.workdps(dps):
        for h in Hs:
            E = mpmath.eigsy(mpmath.matrix(h.tolist()), eigvals_only=True)
            m = max(E)
            best = m if best is None or m > best else best
    return npv, float(best)


def weight_matrix(fam, rho):
    """P(rho) = diag(rho1, rho1, m, m, rho2, rho3 J) with V4 = e^T P e / 2 (61); kg, kg m^2."""
    lib, nu, p, ir = fam.context
    pn = lib.names(f"ode_{params.SUFFIX[fam.case.mode]}", "inputs", "p")
    val = dict(zip(pn, p))
    m, J = val["m_RB"] + val["m_A"], val["J_RB"] + val["J_A"]
    return np.diag([rho[0], rho[0], m, m, rho[1], rho[2] * J])


def every_phase(fam, rho, n_phases=CERT_PHASES):
    """Decay rate of V4 at fixed rho over every phase of the circle (every phase = the one
    heading on the line): S(phi) = P^-1/2 H(rho, phi) P^-1/2 (P = weight_matrix), so that
    V4' <= lambda_max(S) V4 to second order near e = 0. Weyl's inequality gives
    lambda_max(S(phi)) <= lambda_max(S(phi_k)) + |phi - phi_k| sup |S'|_2 on the n_phases grid
    phi_k (spacing h), and sup |S'|_2 <= max_k |S'(phi_k)|_2 + h max_k |S''(phi_k)|_2 (Taylor's
    (h/2) sup |S''|, with a factor 2 on the sampled maximum of |S''|, the one estimate taken
    from samples). S' and S'' by CasADi AD in the phase. Returns (gamma_sampled, gamma_all, h)
    with gamma = -lambda_max, in 1/s: gamma_all > 0 proves V4' <= -gamma_all V4 to second order,
    hence H(rho, phi) < 0, at every phase."""
    if not np.all(np.asarray(rho) > 0):
        raise ValueError(f"every_phase needs rho > 0 (V4 positive definite): got {rho}")
    P = weight_matrix(fam, rho)
    W = np.diag(1 / np.sqrt(np.diag(P)))
    if fam.case.segment != "circle":
        lm = float(max(np.linalg.eigvalsh(W @ h @ W).max() for h in fam.at(rho)))
        return -lm, -lm, 0.0
    lib, nu, p, ir = fam.context
    FH, FD = _hessian_function_cached(lib, fam.case.mode)
    q = p.copy()
    q[ir] = rho
    phases = 2 * np.pi * np.arange(n_phases) / n_phases
    h = 2 * np.pi / n_phases

    def scaled(a):
        a = np.array(a).reshape(6, n_phases, 6).transpose(1, 0, 2)
        return W @ (0.5 * (a + np.swapaxes(a, 1, 2))) @ W

    S = scaled(FH.map(n_phases)(phases, nu, q)[1])
    dS, ddS = (scaled(a) for a in FD.map(n_phases)(phases, nu, q))
    lm = float(np.linalg.eigvalsh(S).max())
    L = float(np.linalg.norm(dS, 2, axis=(1, 2)).max()
              + h * np.linalg.norm(ddS, 2, axis=(1, 2)).max())
    return -lm, -(lm + h / 2 * L), h


def r_e_diagonal(fam):
    """e_r^T H(rho, phi) e_r = rho3 * 2 (J k3 - d_r - beta_r1 k4) (the r_e diagonal comes only
    from rho3 J r_e r_e' with d(r_e')/d(r_e) = -(d_r + beta_r1 k4)/J + k3, (67) with (65)):
    returns the four coefficients (H0..H3)[5, 5], max over the phases."""
    return fam.H[:, :, 5, 5].max(axis=0)


def certify(case, gains=None, n_phases=N_PHASES, solver=None, lib=None,
            cert_phases=CERT_PHASES):
    """The whole answer for one case, as a dict: family, SDP answer, eigenvalue checks at its
    rho, the decay rate of V4 at its rho over every phase, and, when no rho works, the dual
    certificate with its exact check (s0, s1, s2, s3)."""
    fam = family(case, gains, n_phases, lib)
    ans = solve(fam, solver)
    row = {"case": case, "family": fam, "answer": ans,
           "lambda_max": lambda_max(fam, ans.rho), "r_e_diagonal": r_e_diagonal(fam),
           "every_phase": None, "t_all": None}
    if np.all(ans.rho > 0):   # V4 is positive definite: its decay rate is defined
        row["every_phase"] = every_phase(fam, ans.rho, cert_phases)
        gamma_all = row["every_phase"][1]
        if gamma_all > 0:
            row["t_all"] = gamma_all * float(np.diag(weight_matrix(fam, ans.rho)).min())
    if ans.t > 0:
        row["ranges"] = feasible_ranges(fam, 0.0, solver)
    if ans.t <= 0:
        Z = dual_certificate(fam, solver=solver)
        row["Z"] = Z
        row["s"] = None if Z is None else verify_certificate(fam, Z)
    return row


CSV_COLUMNS = ("preset", "feedback", "segment", "margin_t", "rho1", "rho2", "rho3",
               "lmax_numpy", "lmax_mpmath", "gamma_sampled", "gamma_all", "H3_re_re", "answer")


if __name__ == "__main__":
    errors.not_a_command("odin.certificate", "odin certificate")
