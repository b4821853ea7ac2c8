"""The comparison's loop and baselines (odin.baselines): the loop is the project's sampled-data
loop (the paper's step function in it reproduces odin.sampled and odin.departures); the ILOS
geometry against hand-computed cases; the discrete PID against python-control's backward-Euler
discretization; the baselines converge and their integral actions reject constant loads as the
final-value argument predicts; the NMPC's first move equals an independent single-shooting
solve of its problem."""
import math

import numpy as np
import pytest
from conftest import extra_reason

from odin import params, sampled
from odin.baselines import loop, nmpc, paper, pid_los

TS = 0.05


def _scenario(t_final=10.0, line=False, **groups):
    s = params.fast(t_final=t_final, rtol=1e-10, atol=1e-10, integrator="cvodes", dt=TS)
    s = s.replace(controller={"sample_time": TS, "substeps": 5}, **groups)
    if line:   # the straight line of Section 6 only: tau_rd = 0 throughout
        s = s.replace(reference={"tau_rd_steps": ((0.0, 0.0),)})
    return s


# --- the loop is the project's loop ----------------------------------------------------------

def test_paper_in_the_loop_reproduces_odin_sampled(lib):
    s = _scenario()
    r = loop.run(s, paper.Paper(), lib)
    ref = sampled.simulate(s, lib)
    assert r.complete
    assert np.abs(r.xp - ref.x[:, :6]).max() < 1e-9
    # the reference computed ahead is the one the paper's step function advances
    assert np.abs(r.ref - ref.x[:, 6:12]).max() < 1e-12
    d = loop.diagnostics(lib, r)
    assert np.abs(d.diag["cost"] - ref.diag["cost"]).max() < 1e-6 * np.abs(
        ref.diag["cost"]).max()


def test_paper_in_the_loop_reproduces_the_departures(lib):
    s = _scenario(sensors={"sigma_x": 0.05, "sigma_y": 0.05, "sigma_psi": 0.005, "seed": 3},
                  actuators={"tau_u_max": 2100.0, "tau_r_max": 40.0, "rate_r_max": 400.0},
                  model_error={"d_l": 1.1, "m_RB": 0.9})
    r = loop.run(s, paper.Paper(), lib)
    ref = sampled.simulate(s, lib)
    assert np.abs(r.xp - ref.x[:, :6]).max() < 1e-8
    assert np.abs(r.tau_applied[:-1] - ref.tau_held[:-1]).max() < 1e-8
    assert abs(r.time_at_limit - max(ref.stats["time_at_limit_u"],
                                     ref.stats["time_at_limit_r"])) <= 1.0 / len(r.t)


# --- ILOS geometry, by hand ------------------------------------------------------------------

def test_path_errors_and_los_heading_by_hand():
    # path along +x through the reference point (8, 0); vehicle at (10, 5): 2 m ahead, 5 m left
    xe, ye = pid_los.path_errors((10.0, 5.0), (8.0, 0.0), 0.0)
    assert (xe, ye) == pytest.approx((2.0, 5.0), abs=1e-15)
    # the LOS vector points back to the path at a look-ahead equal to the offset: 45 deg right
    assert pid_los.ilos_heading(0.0, ye, 0.0, 5.0, 0.0) == pytest.approx(-math.pi / 4)
    # path along +y (north-east frame turned by 90 deg): the vehicle 1 m to the right, 2 ahead
    xe, ye = pid_los.path_errors((1.0, 2.0), (0.0, 0.0), math.pi / 2)
    assert (xe, ye) == pytest.approx((2.0, -1.0), abs=1e-15)
    assert pid_los.ilos_heading(math.pi / 2, ye, 0.0, 5.0, 0.0) == pytest.approx(
        math.pi / 2 + math.atan(0.2))
    # the integral state shifts the aim as an extra cross-track offset kappa * y_int
    assert pid_los.ilos_heading(0.0, 1.0, 2.0, 4.0, 0.5) == pytest.approx(-math.atan(0.5))
    # Delta y_e / (Delta^2 + (y_e + kappa y_int)^2) = 5 * 5 / (25 + 25)
    assert pid_los.ilos_integral_rate(5.0, 0.0, 5.0, 1.0) == pytest.approx(0.5)
    assert pid_los.ssa(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert pid_los.ssa(-3 * math.pi / 2) == pytest.approx(math.pi / 2)


# --- the discrete PID against python-control --------------------------------------------------

def test_discrete_pid_is_the_backward_euler_discretization():
    control = pytest.importorskip("control", reason=extra_reason("control", "control"))
    kp, ki, kd, tf, Ts = 3.0, 1.5, 0.7, 0.2, 0.05
    # C(s) = Kp + Ki/s + Kd s/(Tf s + 1) = ((Kp Tf + Kd) s^2 + (Kp + Ki Tf) s + Ki)/(Tf s^2 + s)
    C = control.tf([kp * tf + kd, kp + ki * tf, ki], [tf, 1.0, 0.0])
    Cd = control.sample_system(C, Ts, method="backward_diff")
    rng = np.random.default_rng(0)
    e = np.concatenate([[0.0], rng.standard_normal(199)])   # e_(-1) = e_0 = 0
    t = np.arange(len(e)) * Ts
    expected = control.forced_response(Cd, t, e).outputs
    pid = pid_los.PID(kp, ki, kd, tf, Ts)
    got = np.array([pid(v) for v in e])
    assert np.abs(got - expected).max() < 1e-10 * np.abs(expected).max()


def test_pid_step_response_by_hand():
    # unit step from k = 0 (the first sample takes no derivative kick: e_(-1) = e_0):
    # u_k = Kp + Ki Ts (k + 1); with a step at k = 1 instead, D_k = Kd/(Tf+Ts) a^(k-1)
    kp, ki, kd, tf, Ts = 2.0, 0.5, 1.0, 0.1, 0.02
    pid = pid_los.PID(kp, ki, kd, tf, Ts)
    got = [pid(0.0)] + [pid(1.0) for _ in range(50)]
    a = tf / (tf + Ts)
    want = [0.0] + [kp + ki * Ts * k + kd / (tf + Ts) * a ** (k - 1) for k in range(1, 51)]
    assert np.allclose(got, want, rtol=1e-13, atol=1e-13)


# --- the baselines converge and reject constant loads -----------------------------------------

def _late(r, t0):
    return r.t >= t0 - 1e-9


def test_pid_los_converges_on_the_line_and_its_integrals_reject_the_loads(lib):
    s = _scenario(t_final=80.0, line=True)
    c = pid_los.PIDLOS()
    r = loop.run(s, c, lib)
    assert r.complete
    e = np.hypot(r.xp[:, 0] - r.ref[:, 0], r.xp[:, 1] - r.ref[:, 1])
    assert e[0] > 7.0 and e[_late(r, 70.0)].max() < 1e-3


def test_pid_los_without_integrals_keeps_the_final_value_offsets(lib):
    """Final-value argument on the line (psi_d = 0): the surge loop m x_e'' + d_l x_e' +
    kp_u x_e = (the along-track load) has the steady error tau_Eu cos(crab) / kp_u without the
    integral; the heading loop J r' = tau_r - d_r r + tau_Er with tau_r = -kp_psi psi~ holds
    psi~ = tau_Er / kp_psi (r = 0). The ILOS integral still takes the cross-track error to 0."""
    s = _scenario(t_final=80.0, line=True)
    g = pid_los.Gains(ki_u=0.0, ki_psi=0.0)
    c = pid_los.PIDLOS(g)
    r = loop.run(s, c, lib)
    L = s.loads
    psi = r.xp[-1, 2]
    # the along-track component of the earth-fixed load, on the path frame of the line (x)
    xe_ss = L.tau_Eu / g.kp_u
    assert c.last["x_e"] == pytest.approx(xe_ss, rel=0.02)
    assert pid_los.ssa(psi - c.last["psi_los"]) == pytest.approx(L.tau_Er / g.kp_psi, rel=0.02)
    assert abs(c.last["y_e"]) < 1e-3
    # the crab: the thrust's sway component cancels the sway load, tau_u sin(psi) = -tau_Ev
    assert math.sin(psi) * r.tau_cmd[-2, 0] == pytest.approx(-L.tau_Ev, rel=0.02)


# --- NMPC -------------------------------------------------------------------------------------

def _single_shooting_first_move(lib, s, ctrl, P):
    """An independent solve of the NMPC's problem: single shooting (the controls alone are the
    unknowns, the states by forward simulation) written here from the problem statement in
    odin.baselines.nmpc's docstring, IPOPT from a zero initial guess."""
    import casadi as ca
    N, h = ctrl.N, ctrl.h
    plant = __import__("odin.loader", fromlist=["library"]).library(
        lib.saturation, "serialized").function("plant")
    vals = s.named_values()
    p = [vals[n] for n in lib.names("plant", "inputs", "p")]
    x0, d = P[:6], P[6:9]
    o = 9
    pd = P[o:o + 2 * (N + 1)].reshape(N + 1, 2); o += 2 * (N + 1)
    vd = P[o:o + 2 * (N + 1)].reshape(N + 1, 2); o += 2 * (N + 1)
    rd = P[o:o + N + 1]; o += N + 1
    uref = P[o:].reshape(N, 2)
    g, w = s.gains, s.weights
    Ru, Rr = g.beta_u1 / g.k21, w.rho3 / g.k4
    q = ctrl.w
    opti = ca.Opti()
    U = opti.variable(2, N)
    x = ca.DM(x0)
    J = 0
    for i in range(N):
        u = U[:, i]
        f = lambda z: plant(z, u, p, d)   # noqa: E731
        x_prev = x
        k1 = f(x); k2 = f(x + h / 2 * k1); k3 = f(x + h / 2 * k2); k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        e1 = x[:2] - pd[i + 1]
        vel = ca.vertcat(ca.cos(x[2]) * x[3] - ca.sin(x[2]) * x[4],
                         ca.sin(x[2]) * x[3] + ca.cos(x[2]) * x[4])
        e2 = vel - vd[i + 1] + g.k11 * e1
        J += h * (q.q_p * ca.sumsqr(e1) + q.q_v * ca.sumsqr(e2) + q.q_r * (x[5] - rd[i + 1]) ** 2)
        # the feedforward at the state the control is applied from (before this step)
        ff_u = uref[i, 0] - (ca.cos(x_prev[2]) * d[0] + ca.sin(x_prev[2]) * d[1])
        J += h * (Ru * (u[0] - ff_u) ** 2 + Rr * (u[1] - (uref[i, 1] - d[2])) ** 2)
    opti.minimize(J)
    opti.set_initial(U, 0)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "tol": 1e-12})
    return np.array(opti.solve().value(U[:, 0])).ravel()


def test_nmpc_first_move_equals_an_independent_single_shooting_solve(lib):
    s = _scenario(t_final=2.0)
    ctrl = nmpc.NMPC(N=10, h=0.1, ipopt_tol=1e-12)
    ctx = loop.context(s, lib, ctrl.extra_time)
    ctrl.start(ctx)
    meas = np.array(s.initial.eta0)
    x_hat, tau_hat = ctrl.estimate(0, meas)
    P = ctrl.parameters(ctx, 0, x_hat, tau_hat)
    u0, _ = ctrl.solve(P, x_hat, warm=False)
    want = _single_shooting_first_move(lib, s, ctrl, P)
    assert np.abs(u0 - want).max() < 1e-6 * np.abs(want).max()
    assert abs(want[0]) > 100.0   # a real move, not the trivial zero


@pytest.mark.slow
def test_nmpc_converges_offset_free_on_the_line(lib):
    """The EKF's disturbance model makes the NMPC offset-free: its load estimate converges to
    the true constant load, and the position error to the small residual of the feedforward's
    crab term (the R-penalty on d_l u_d (1 - cos psi_c) = 1.2 N at the crab angle 0.036 rad
    balances q_p |X1e|^2 at about 5 mm; with the paper's sampled observers instead, whose
    estimate is biased by 30 N at this Ts, the offset is 0.17 m)."""
    s = _scenario(t_final=40.0, line=True)
    c = nmpc.NMPC()
    r = loop.run(s, c, lib)
    assert r.complete
    e = np.hypot(r.xp[:, 0] - r.ref[:, 0], r.xp[:, 1] - r.ref[:, 1])
    L = s.loads
    assert np.abs(c.ekf.z[6:] - [L.tau_Eu, L.tau_Ev, L.tau_Er]).max() < 0.01
    assert e[0] > 7.0 and e[_late(r, 35.0)].max() < 1e-2


def test_pid_los_clamps_at_known_limits_and_holds_its_integrators(lib):
    s = _scenario(t_final=5.0)
    c = pid_los.PIDLOS(limits=(1900.0, 15.0))
    r = loop.run(s, c, lib)
    tc = r.tau_cmd[:-1]
    assert np.abs(tc[:, 0]).max() <= 1900.0 and np.abs(tc[:, 1]).max() <= 15.0
    assert (np.abs(tc[:, 1]) == 15.0).any()     # the clamp acted
    # the held integrator: with the same run unclamped, the heading integral grows larger
    c2 = pid_los.PIDLOS()
    loop.run(s, c2, lib)
    assert abs(c.heading.I) < abs(c2.heading.I)
