"""The sampled-data controller: one step of period Ts from the measurement at t_k.

At t_k the controller reads the measurement y_k (eta_k, and nu_k for state feedback), computes
from its own states (observer xi_k, reference model (9) state, tau_ud prefilter state) the
controls tau_k = (tau_u*, tau_r*) of (40), (65) and holds them on [t_k, t_k + Ts) (zero-order
hold). Over the period it integrates its own ODEs (ctlrhs_<mode> of derive/closed_loop.py):

    xi'  = observer (24) or (69) with y = y_k and tau = tau_k held,
    ref' = reference model (9) with tau_ud from the prefilter and tau_rd held,
    pre' = prefilter (s + omega_ud)^3 tau_ud = omega_ud^3 tau_ud_cmd,

by N = ``substeps`` steps of classical fourth-order Runge-Kutta (RK4) of length h = Ts/N.

Orders. Against the exact solution of these held-input ODEs the step is of order 4 in h
(global error O(h^4) over a fixed time). The reference and the prefilter see no measurement,
so they follow the continuous reference to O(h^4). The loop as a whole (plant continuous,
controls held, observers fed the held measurement) differs from the continuous closed loop by
O(Ts): the zero-order hold makes it first order in Ts, whatever N.

Sub-steps as an input: for each binary digit b of N that is set, the step runs a fold of 2^b
sub-steps (CasADi ``fold``, one plain C loop in the generated code), skipped by a
short-circuiting ``if_else`` when the digit is clear, so any whole N in 1..N_MAX costs N RK4
sub-steps and a test per digit (not N_MAX iterations). Ts <= 0, N outside 1..N_MAX or not a
whole number give NaN outputs: the step never silently integrates only part of a period.
"""
import casadi as ca

# Largest number of sub-steps one step can take (Ts/N_MAX is the finest sub-step).
N_MAX = 256


def substep(rhs, name):
    """One RK4 step of length h of the controller-side ODEs z' = g(z; y_k, tau_k, cmd, p),
    z = (xi, ref, pre):
        k1 = g(z), k2 = g(z + h/2 k1), k3 = g(z + h/2 k2), k4 = g(z + h k3),
        z+ = z + h/6 (k1 + 2 k2 + 2 k3 + k4)."""
    meas, tau, xi, ref, pre, cmd, p = rhs.sx_in()
    h = ca.SX.sym("h")
    nx, nr = xi.numel(), ref.numel()
    z = ca.vertcat(xi, ref, pre)

    def g(zz):
        out = rhs(meas, tau, zz[:nx], zz[nx:nx + nr], zz[nx + nr:], cmd, p)
        return ca.vertcat(*out)

    k1 = g(z)
    k2 = g(z + h / 2 * k1)
    k3 = g(z + h / 2 * k2)
    k4 = g(z + h * k3)
    zn = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function(name, [h, meas, tau, xi, ref, pre, cmd, p],
                       [zn[:nx], zn[nx:nx + nr], zn[nx + nr:]],
                       ["h", "meas", "tau", "xi", "ref", "pre", "cmd", "p"],
                       ["xi_next", "ref_next", "pre_next"])


def step(controller, sub, name, n_max=N_MAX):
    """One sample period: tau_k = controller(y_k, xi_k, ref_k, (pre_k, tau_rd), p) held, then
    ``substeps`` RK4 sub-steps of length Ts/substeps. Returns tau_k, tau_hat_k and the
    controller states at t_k + Ts."""
    meas = ca.MX.sym("meas", controller.size1_in(0))
    xi = ca.MX.sym("xi", controller.size1_in(1))
    ref = ca.MX.sym("ref", controller.size1_in(2))
    pre = ca.MX.sym("pre", 3)
    cmd = ca.MX.sym("cmd", 3)
    p = ca.MX.sym("p", controller.size1_in(4))
    Ts = ca.MX.sym("Ts")
    N = ca.MX.sym("substeps")
    tauref = ca.vertcat(pre, cmd[2])
    tau, _, tau_hat = controller(meas, xi, ref, tauref, p)

    # N sub-steps as the binary digits of N: for each bit b of N that is set, a fold of 2^b
    # sub-steps (a plain C loop), skipped by a short-circuiting if_else when the bit is clear.
    # The sub-step is autonomous (held inputs), so this is the same N applications of it, in
    # the same order of operations, as one loop of N; it costs N sub-steps and n_bits tests.
    nx, nr = xi.numel(), ref.numel()
    zc = ca.MX.sym("z", nx + nr + 3)
    ctx = ca.MX.sym("ctx", 1 + meas.numel() + 2 + 3 + p.numel())
    h_ = ctx[0]
    k = 1
    m_ = ctx[k:k + meas.numel()]
    k += meas.numel()
    tau_ = ctx[k:k + 2]
    cmd_ = ctx[k + 2:k + 5]
    p_ = ctx[k + 5:]
    stepped = ca.vertcat(*sub(h_, m_, tau_, zc[:nx], zc[nx:nx + nr], zc[nx + nr:], cmd_, p_))
    body = ca.Function(f"{name}_substep", [zc, ctx], [stepped])
    context = ca.vertcat(Ts / N, meas, tau, cmd, p)
    zN = ca.vertcat(xi, ref, pre)
    n_bits = max(1, int(n_max).bit_length())
    for b in range(n_bits):
        block = body.fold(2 ** b)
        run = block(zN, context)
        run = run[-1] if isinstance(run, list) else run
        bit = ca.fmod(ca.floor(N / 2 ** b), 2) == 1
        zN = ca.if_else(bit, run, zN, True)
    valid = ca.logic_and(ca.logic_and(Ts > 0, N >= 1),
                         ca.logic_and(N <= n_max, ca.floor(N) == N))
    nan = ca.MX(float("nan"))

    def guard(e):
        return ca.if_else(valid, e, nan * ca.MX.ones(e.sparsity()))

    return ca.Function(name, [Ts, N, meas, xi, ref, pre, cmd, p],
                       [guard(tau), guard(tau_hat), guard(zN[:nx]), guard(zN[nx:nx + nr]),
                        guard(zN[nx + nr:])],
                       ["Ts", "substeps", "meas", "xi", "ref", "pre", "cmd", "p"],
                       ["tau", "tau_hat", "xi_next", "ref_next", "pre_next"])
