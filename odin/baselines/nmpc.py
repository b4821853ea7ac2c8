"""Nonlinear model predictive control in CasADi on the nominal plant (7).

At every sample t_k the controller solves, from the state estimate x_hat(t_k),

    min  sum_{i=1..N} h (q_p |X1e_i|^2 + q_v |X2e_i|^2 + q_r r_e,i^2)
         + sum_{i=0..N-1} h (U_i - U_ff,i)' R (U_i - U_ff,i)
    s.t. X_0 = x_hat(t_k),  X_{i+1} = RK4(f, X_i, U_i, tau_hat; h),  |U_i| <= limits (if known)

over the horizon t_k + i h, i = 0..N (multiple shooting: the states X_i and controls U_i are
the unknowns, the RK4 steps equality constraints), and applies U_0 over the period. f is the
generated plant (7) (the serialized, differentiable twin of the function the project's plant
integrator runs), with the nominal parameters and the load tau_hat held over the horizon.

- The errors are the paper's, taken along the reference the paper's design tracks:
  X1e = (x, y) - (x_d, y_d) (26); X2e = X1' - alpha1 with alpha1 = X1d' - k1 X1e, the velocity
  error of Stage 1 with the paper's K1 = k1 I (29); r_e = r - r_d. There is no term in
  psi - psi_d: the paper's cost (72) penalizes psi_e = psi - alpha_psi, the heading error
  against the heading the thrust must have, not against psi_d (with a sway load the vehicle
  must crab); a penalty on psi - psi_d would leave a position offset.
- R is the paper's at the reference: near X2e = 0, r_e = 0 its R^-1 = diag(K2bar, k4/rho3)
  (docs/cost.md), K2bar = K2/beta_u1, so R = diag(beta_u1/k21, rho3/k4) on the feedback
  part of the controls, U - U_ff with U_ff = (tau_ud - (cos psi, sin psi) . tau_hat_El,
  tau_rd - tau_hat_Er): the reference's own forces with the estimated load taken out, the
  part the paper's tau_u*, tau_r* carry outside u (its u, hence u*'Ru*, vanishes on the
  reference; an R-penalty on U - (tau_ud, tau_rd) instead would leave an offset against
  the load).
  The weights q_p, q_v, q_r are tuned (odin.compare), as the other contenders' gains are.
- Loads and, for output feedback, velocities come from an offset-free disturbance model: an
  extended Kalman filter (EKF) on z = (x, tau_E), tau_E a random walk, its prediction the same
  RK4 of the nominal plant over the sample period with the applied control, corrected by the
  measured eta (``estimator="ekf"``, the default). ``estimator="paper"`` takes them from the
  paper's observers (69) run passively beside the loop (odin.baselines.loop.Observer)
  instead: those are advanced with the measurement held over the period, as the paper's step
  function does, and the hold biases them (tau_hat_Eu = 155 N against 125 N on the Section 6
  line at Ts = 0.05 s, for the paper's own controller too), which the paper's feedback
  absorbs but an MPC that trusts the estimate carries as a position offset.

The NLP is solved by IPOPT (MUMPS) warm-started from the previous solution; its wall time per
sample is recorded by the loop and reported against Ts.
"""
from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np

from .. import loader, params


@dataclasses.dataclass(frozen=True)
class Weights:
    """Stage-cost weights: q_p (1/(m^2 s)), q_v (s/m^2), q_r (s/rad^2) on the errors, in the
    units that make each term comparable with the control term of R (1/N, s/(N m)... per s)."""
    q_p: float = 200.0
    q_v: float = 20.0
    q_r: float = 5.0

    TUNED = ("q_p", "q_v", "q_r")


U_SCALE = np.array([1000.0, 10.0])   # N, N m: the NLP's controls are U / U_SCALE


def rk4(f, x, u, h, n=1):
    """n classical RK4 steps of x' = f(x, u) over h (u held)."""
    dt = h / n
    for _ in range(n):
        k1 = f(x, u)
        k2 = f(x + dt / 2 * k1, u)
        k3 = f(x + dt / 2 * k2, u)
        k4 = f(x + dt * k3, u)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def reference_window(ctx, k, N, h):
    """At t_k + i h, i = 0..N: (x_d, y_d), earth-fixed reference velocity, r_d (rows), and
    (tau_ud, tau_rd) for i = 0..N-1, interpolated linearly on the sample grid."""
    tq = ctx.t[k] + h * np.arange(N + 1)
    ref = np.column_stack([np.interp(tq, ctx.t, ctx.ref[:, j]) for j in range(6)])
    pre = np.interp(tq[:-1], ctx.t, ctx.pre[:, 0])
    taurd = ctx.cmd[np.minimum(k + np.round(h * np.arange(N) / ctx.Ts).astype(int),
                               len(ctx.t) - 1), 2]
    c, s = np.cos(ref[:, 2]), np.sin(ref[:, 2])
    vel = np.column_stack([c * ref[:, 3] - s * ref[:, 4], s * ref[:, 3] + c * ref[:, 4]])
    return ref[:, :2], vel, ref[:, 5], np.column_stack([pre, taurd])


class NMPC:
    """The NMPC contender (module docstring). ``limits``: (tau_u_max, tau_r_max) the
    controller knows and keeps (None: unconstrained, as the paper's design)."""
    name = "nmpc"

    def __init__(self, weights: Weights = Weights(), N=20, h=0.1, limits=None, rk4_steps=1,
                 ipopt_tol=1e-6, max_iter=100, estimator="ekf"):
        if estimator not in ("ekf", "paper"):
            raise params.ParameterError(f"nmpc estimator must be 'ekf' or 'paper': got {estimator!r}")
        self.estimator = estimator
        for f in dataclasses.fields(weights):
            v = getattr(weights, f.name)
            if not (params.is_real(v) and math.isfinite(v) and 0 <= v <= params.MAX_MAGNITUDE):
                raise params.ParameterError(f"nmpc weight {f.name} must be finite, >= 0 and at "
                                            f"most {params.MAX_MAGNITUDE:g}: got {v}")
        if not (isinstance(N, int) and N >= 1 and params.is_real(h) and h > 0):
            raise params.ParameterError(f"nmpc horizon: need N >= 1 intervals of h > 0 s: got N = {N}, "
                             f"h = {h}")
        self.w, self.N, self.h, self.limits = weights, N, float(h), limits
        self.rk4_steps, self.tol, self.max_iter = rk4_steps, ipopt_tol, max_iter
        self.extra_time = N * h
        self.failures = 0
        self.iterations = []

    # --- the problem ------------------------------------------------------------------------
    def model(self, lib, s):
        """x' = f(x, tau, tau_hat) of the nominal plant (7), an SX function."""
        plant = loader.library(lib.saturation, "serialized").function("plant")
        values = s.named_values()
        p = np.array([values[n] for n in lib.names("plant", "inputs", "p")])
        x, u, d = ca.SX.sym("x", 6), ca.SX.sym("u", 2), ca.SX.sym("d", 3)
        return ca.Function("f", [x, u, d], [plant(x, u, p, d)])

    def weights_R(self, s):
        g, w = s.gains, s.weights
        return np.array([g.beta_u1 / g.k21, w.rho3 / g.k4])

    def build(self, lib, s):
        """The multiple-shooting NLP: unknowns (X_0, U_0, X_1, ..., U_{N-1}, X_N), parameters
        (x_hat, tau_hat, p_d (N+1, 2), X1d' (N+1, 2), r_d (N+1), U_ref (N, 2))."""
        N, h, q = self.N, self.h, self.w
        f = self.model(lib, s)
        R = self.weights_R(s)
        k1 = s.gains.k11   # K1 = k1 I (the comparison keeps k11 = k12)
        P = ca.SX.sym("P", 6 + 3 + 2 * (N + 1) + 2 * (N + 1) + (N + 1) + 2 * N)
        x0, d = P[:6], P[6:9]
        o = 9
        pd = ca.reshape(P[o:o + 2 * (N + 1)], 2, N + 1); o += 2 * (N + 1)
        vd = ca.reshape(P[o:o + 2 * (N + 1)], 2, N + 1); o += 2 * (N + 1)
        rd = P[o:o + N + 1]; o += N + 1
        uref = ca.reshape(P[o:o + 2 * N], 2, N)
        X = [ca.SX.sym(f"X{i}", 6) for i in range(N + 1)]
        U = [ca.SX.sym(f"U{i}", 2) for i in range(N)]
        fs = lambda x, u: f(x, u * U_SCALE, d)   # noqa: E731
        J, g = 0, [X[0] - x0]
        for i in range(N):
            g.append(rk4(fs, X[i], U[i], h, self.rk4_steps) - X[i + 1])
            du = U[i] * U_SCALE - self.feedforward(X[i], uref[:, i], d)
            J += h * (R[0] * du[0] ** 2 + R[1] * du[1] ** 2)
            J += h * self.stage(X[i + 1], pd[:, i + 1], vd[:, i + 1], rd[i + 1], k1)
        w = []
        for i in range(N):
            w += [X[i], U[i]]
        w.append(X[N])
        nlp = {"x": ca.vertcat(*w), "p": P, "f": J, "g": ca.vertcat(*g)}
        opts = {"ipopt": {"print_level": 0, "tol": self.tol, "max_iter": self.max_iter,
                          "warm_start_init_point": "yes", "mu_init": 1e-3, "sb": "yes"},
                "print_time": False}
        self.solver = ca.nlpsol("nmpc", "ipopt", nlp, opts)
        nw = 6 * (N + 1) + 2 * N
        lbw, ubw = np.full(nw, -np.inf), np.full(nw, np.inf)
        if self.limits is not None:
            lim = np.asarray(self.limits, dtype=float) / U_SCALE
            for i in range(N):
                j = 8 * i + 6
                lbw[j:j + 2], ubw[j:j + 2] = -lim, lim
        self.lbw, self.ubw = lbw, ubw
        self.ng = 6 * (N + 1)
        return self.solver

    @staticmethod
    def feedforward(x, uref, d):
        """U_ff = (tau_ud - (cos psi, sin psi) . tau_hat_El, tau_rd - tau_hat_Er): the
        reference's forces with the estimated earth-fixed load taken out, what holds the
        reference when the errors are zero (up to the crab's d_l u_d (1 - cos))."""
        return ca.vertcat(uref[0] - (ca.cos(x[2]) * d[0] + ca.sin(x[2]) * d[1]),
                          uref[1] - d[2])

    def stage(self, x, pd, vd, rd, k1):
        c, s_ = ca.cos(x[2]), ca.sin(x[2])
        X1e = x[:2] - pd
        X1dot = ca.vertcat(c * x[3] - s_ * x[4], s_ * x[3] + c * x[4])
        X2e = X1dot - vd + k1 * X1e
        q = self.w
        return q.q_p * ca.sumsqr(X1e) + q.q_v * ca.sumsqr(X2e) + q.q_r * (x[5] - rd) ** 2

    def parameters(self, ctx, k, x_hat, tau_hat):
        pd, vd, rd, uref = reference_window(ctx, k, self.N, self.h)
        return np.concatenate([x_hat, tau_hat, pd.ravel(), vd.ravel(), rd, uref.ravel()])

    # --- the contender ---------------------------------------------------------------------
    def start(self, ctx):
        self.ctx = ctx
        self.build(ctx.lib, ctx.scenario)
        if self.estimator == "ekf":
            self.ekf = EKF(self.model(ctx.lib, ctx.scenario), ctx)
        self.w0 = None
        self.lam_x = self.lam_g = None
        self.failures = 0
        self.iterations = []

    def estimate(self, k, meas):
        ctx = self.ctx
        if self.estimator == "ekf":
            z = self.ekf.update(meas)
            return z[:6].copy(), z[6:].copy()
        tau_hat, nu = ctx.observer.estimates(k, meas)
        m = dict(zip(ctx.meas_names, meas))
        return np.array([m["x"], m["y"], m["psi"], *nu]), tau_hat

    def solve(self, P, x_hat, warm=True):
        """Solve the NLP at parameters P; returns U_0 (N, N m) and the solution vector."""
        N = self.N
        if self.w0 is None or not warm:
            w0 = np.zeros(6 * (N + 1) + 2 * N)
            for i in range(N + 1):
                w0[8 * i:8 * i + 6] = x_hat
            b = len(P) - 2 * N
            for i in range(N):
                w0[8 * i + 6:8 * i + 8] = P[b + 2 * i:b + 2 * i + 2] / U_SCALE
            args = {}
        else:
            w0 = self.w0
            args = {"lam_x0": self.lam_x, "lam_g0": self.lam_g}
        sol = self.solver(x0=w0, p=P, lbx=self.lbw, ubx=self.ubw, lbg=0, ubg=0, **args)
        st = self.solver.stats()
        if not st["success"]:
            self.failures += 1
        self.iterations.append(st.get("iter_count", 0))
        w = np.array(sol["x"]).ravel()
        self.w0, self.lam_x, self.lam_g = w, sol["lam_x"], sol["lam_g"]
        return w[6:8] * U_SCALE, w

    def step(self, k, meas):
        x_hat, tau_hat = self.estimate(k, meas)
        P = self.parameters(self.ctx, k, x_hat, tau_hat)
        u, _ = self.solve(P, x_hat)
        if self.estimator == "ekf":
            self.ekf.predict(u, self.limits)
        return u


class EKF:
    """Extended Kalman filter on z = (x (6), tau_E (3)): x by the nominal plant (7) under the
    held control (RK4, 1-ms steps over the sample period), tau_E a random walk; measured eta
    (and nu for state feedback), the heading innovation taken modulo 2 pi. Process noise:
    the loads' random walk SIGMA_LOAD (N/sqrt(s), N m/sqrt(s)) and a small velocity noise;
    measurement noise: per measured channel the larger of SIGMA_MEAS (m, rad, m/s, rad/s),
    the filter's design floor, and the scenario's white-noise [sensors] sigma, as an engineer
    sets R from the sensor's data sheet (the bias and the drift are not in its model). With
    the floor alone on the noise scenario (sigma 0.1 m against 0.01 m) the filter trusted
    the noise and NMPC tracked 2.8 times worse than the paper's design; told the sensor, it
    tracks about as well."""
    SIGMA_LOAD = (20.0, 20.0, 2.0)
    SIGMA_VEL = (0.05, 0.05, 0.02)
    SIGMA_MEAS = (0.01, 0.01, 0.001, 0.01, 0.01, 0.001)

    def __init__(self, f, ctx):
        Ts = ctx.Ts
        n = max(1, int(math.ceil(Ts / 0.001 - 1e-9)))
        z, u = ca.SX.sym("z", 9), ca.SX.sym("u", 2)
        x1 = rk4(lambda x, uu: f(x, uu, z[6:]), z[:6], u, Ts, n)
        z1 = ca.vertcat(x1, z[6:])
        self.F = ca.Function("ekf_f", [z, u], [z1, ca.jacobian(z1, z)])
        self.im = [("x", "y", "psi", "u", "v", "r").index(m) for m in ctx.meas_names]
        self.H = np.eye(9)[self.im]
        sn = ctx.scenario.sensors
        sheet = (sn.sigma_x, sn.sigma_y, sn.sigma_psi, sn.sigma_u, sn.sigma_v, sn.sigma_r)
        sigma = np.maximum(self.SIGMA_MEAS, sheet)
        self.Rm = np.diag(sigma[self.im] ** 2)
        self.Q = np.diag([1e-8] * 3 + [v ** 2 * Ts for v in self.SIGMA_VEL]
                         + [v ** 2 * Ts for v in self.SIGMA_LOAD])
        s = ctx.scenario
        lo, hi = s.bounds.lo_hi()
        i = s.initial
        self.z = np.array([*i.eta0, 0.0, 0.0, 0.0] + [(a + b) / 2 for a, b in zip(lo, hi)])
        # the initial load uncertainty: the bounds (8) as +-2 sigma; velocities +-2 m/s
        self.P = np.diag([1e-4] * 3 + [1.0] * 3 + [((b - a) / 4) ** 2 for a, b in zip(lo, hi)])

    def update(self, y):
        H = self.H
        innov = np.asarray(y, dtype=float) - H @ self.z
        if 2 in self.im:
            j = self.im.index(2)
            innov[j] = (innov[j] + math.pi) % (2 * math.pi) - math.pi
        S = H @ self.P @ H.T + self.Rm
        K = np.linalg.solve(S, H @ self.P).T
        self.z = self.z + K @ innov
        I_KH = np.eye(9) - K @ H
        self.P = I_KH @ self.P @ I_KH.T + K @ self.Rm @ K.T   # Joseph form
        return self.z

    def predict(self, u, limits=None):
        if limits is not None:
            u = np.clip(u, -np.asarray(limits), np.asarray(limits))
        z1, A = self.F(self.z, u)
        A = np.array(A)
        self.z = np.array(z1).ravel()
        self.P = A @ self.P @ A.T + self.Q
