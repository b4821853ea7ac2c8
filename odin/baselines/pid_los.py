"""The conventional controller: surge-force PI on the along-track error and a heading PID fed
by integral line-of-sight (ILOS) guidance toward the reference point.

Textbook form: T. I. Fossen, *Handbook of Marine Craft Hydrodynamics and Motion Control*, 2nd
ed., Wiley 2021: the ILOS law of its guidance chapter (Chapter 12, path following for
straight-line paths; the law is E. Børhaug, A. Pavlov, K. Y. Pettersen, "Integral LOS control
for path following of underactuated marine surface vessels in the presence of constant ocean
currents", Proc. 47th IEEE CDC, 2008, pp. 4984-4991), implemented with the forward-Euler
integral state of the MSS toolbox's ILOSpsi.m, and the PID heading autopilot with reference
feedforward of its motion-control chapter (Chapter 15). The equations below are written out
and checked here (tests/test_baselines.py), not copied:

Path frame at the reference point p_d(t) of the paper's reference model (9): tangent angle
pi_h = atan2(y_d', x_d') with (x_d', y_d') = R(psi_d) (u_d, v_d), and

    x_e =  cos(pi_h) (x - x_d) + sin(pi_h) (y - y_d)      along-track error (m, > 0: ahead)
    y_e = -sin(pi_h) (x - x_d) + cos(pi_h) (y - y_d)      cross-track error (m, > 0: left)

ILOS, heading form, with the reference's own heading psi_d (= pi_h minus the reference's
sideslip, which is known) in place of pi_h, so the integral takes only the unknown crab angle:

    psi_LOS = psi_d - atan((y_e + kappa y_int) / Delta)
    y_int[k+1] = y_int[k] + Ts Delta y_e / (Delta^2 + (y_e + kappa y_int)^2)

Surge force and yaw moment, with the reference's forces as feedforward (the reference model
is the vehicle's own model without loads, driven by tau_ud and tau_rd):

    tau_u = tau_ud - PI_u(x_e),    tau_r = tau_rd - PID_psi(ssa(psi - psi_LOS))

PI and PID are the discrete parallel form with a filtered derivative, backward Euler
(s -> (1 - z^-1)/Ts) applied to C(s) = Kp + Ki/s + Kd s/(Tf s + 1):

    I_k = I_(k-1) + Ts e_k
    D_k = Tf/(Tf + Ts) D_(k-1) + Kd/(Tf + Ts) (e_k - e_(k-1))      (e_(-1) = e_0)
    u_k = Kp e_k + Ki I_k + D_k

Only eta is measured in output feedback, so the derivative is the filtered difference of the
measured heading error; the integral actions reject the constant loads: the surge PI a
constant along-track force, the heading PID's integral a constant yaw moment, the ILOS
integral the cross-track drift a constant sway load causes.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from .. import params


def ssa(a):
    """The smallest signed angle equal to ``a`` modulo 2 pi, in [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


class PID:
    """Discrete parallel PID with a filtered derivative, backward Euler (see the module
    docstring); ``angle``: the error differences taken modulo 2 pi."""

    def __init__(self, kp, ki, kd, tf, Ts, angle=False):
        if not (params.is_real(Ts) and params.is_real(tf) and Ts > 0 and tf >= 0):
            raise params.ParameterError(f"PID: need Ts > 0 and Tf >= 0: got Ts = {Ts!r}, "
                                        f"Tf = {tf!r}")
        self.kp, self.ki, self.kd, self.tf, self.Ts, self.angle = kp, ki, kd, tf, Ts, angle
        self.I = 0.0
        self.D = 0.0
        self.e_prev = None

    def __call__(self, e):
        Ts, tf = self.Ts, self.tf
        de = 0.0 if self.e_prev is None else (
            ssa(e - self.e_prev) if self.angle else e - self.e_prev)
        self.I += Ts * e
        self.D = tf / (tf + Ts) * self.D + self.kd / (tf + Ts) * de
        self.e_prev = e
        return self.kp * e + self.ki * self.I + self.D


def path_errors(p, p_d, pi_h):
    """(along-track x_e, cross-track y_e) of the position p = (x, y) from the reference point
    p_d in the path frame of tangent angle pi_h (m)."""
    dx, dy = p[0] - p_d[0], p[1] - p_d[1]
    c, s = math.cos(pi_h), math.sin(pi_h)
    return c * dx + s * dy, -s * dx + c * dy


def ilos_heading(psi_path, y_e, y_int, delta, kappa):
    """psi_LOS = psi_path - atan((y_e + kappa y_int) / Delta) (rad)."""
    return psi_path - math.atan((y_e + kappa * y_int) / delta)


def ilos_integral_rate(y_e, y_int, delta, kappa):
    """d y_int/dt = Delta y_e / (Delta^2 + (y_e + kappa y_int)^2) (m/s)."""
    return delta * y_e / (delta ** 2 + (y_e + kappa * y_int) ** 2)


@dataclasses.dataclass(frozen=True)
class Gains:
    """Surge PI (N/m, N/(m s)), heading PID (N m/rad, N m/(rad s), N m s/rad), derivative
    filter Tf (s), ILOS look-ahead Delta (m) and integral gain kappa (dimensionless).
    Defaults: a hand design for the Section 6 vehicle (m = 187.5 kg, d_l = 468 kg/s; J = 12
    kg m^2, d_r = 30 kg m^2/s): along-track m s^2 + d_l s + kp: omega_n = 1.79 rad/s,
    damping 0.70; heading J s^2 + (d_r + kd) s + kp: omega_n = 2.0 rad/s, damping 0.92."""
    kp_u: float = 600.0
    ki_u: float = 200.0
    kp_psi: float = 50.0
    ki_psi: float = 10.0
    kd_psi: float = 15.0
    tf: float = 0.1
    delta: float = 5.0
    kappa: float = 0.5

    TUNED = ("kp_u", "ki_u", "kp_psi", "ki_psi", "kd_psi", "delta", "kappa")


class PIDLOS:
    """The conventional contender (module docstring). Reads only eta of the measurement.
    ``limits``: (tau_u_max, tau_r_max) the autopilot knows: its output is clamped there and
    the integrator of a saturated channel holds (conditional integration, the simplest
    anti-windup); None: no clamp."""
    name = "pid-los"
    extra_time = 0.0

    def __init__(self, gains: Gains = Gains(), limits=None):
        self.limits = None if limits is None else np.asarray(limits, dtype=float)
        for f in dataclasses.fields(gains):
            v = getattr(gains, f.name)
            if not (params.is_real(v) and math.isfinite(v) and 0 <= v <= params.MAX_MAGNITUDE) \
                    or (f.name == "delta" and v <= 0):
                raise params.ParameterError(f"pid-los gain {f.name} must be finite, >= 0 and at "
                                            f"most {params.MAX_MAGNITUDE:g} (delta > 0): got "
                                            f"{v!r}")
        self.gains = gains

    def start(self, ctx):
        g, Ts = self.gains, ctx.Ts
        self.ctx = ctx
        self.surge = PID(g.kp_u, g.ki_u, 0.0, g.tf, Ts)
        self.heading = PID(g.kp_psi, g.ki_psi, g.kd_psi, g.tf, Ts, angle=True)
        self.y_int = 0.0
        self.i = {n: ctx.meas_names.index(n) for n in ("x", "y", "psi")}

    def step(self, k, meas):
        g, ctx = self.gains, self.ctx
        x, y, psi = (meas[self.i[n]] for n in ("x", "y", "psi"))
        x_d, y_d, psi_d, u_d, v_d, _ = ctx.ref[k]
        c, s = math.cos(psi_d), math.sin(psi_d)
        pi_h = math.atan2(s * u_d + c * v_d, c * u_d - s * v_d) if (u_d or v_d) else psi_d
        x_e, y_e = path_errors((x, y), (x_d, y_d), pi_h)
        psi_los = ilos_heading(psi_d, y_e, self.y_int, g.delta, g.kappa)
        self.y_int += ctx.Ts * ilos_integral_rate(y_e, self.y_int, g.delta, g.kappa)
        e_u, e_r = x_e, ssa(psi - psi_los)
        tau = np.array([ctx.pre[k, 0] - self.surge(e_u), ctx.cmd[k, 2] - self.heading(e_r)])
        if self.limits is not None:
            for j, (pid, e) in enumerate(((self.surge, e_u), (self.heading, e_r))):
                if abs(tau[j]) > self.limits[j]:
                    pid.I -= ctx.Ts * e          # conditional integration: hold
                    tau[j] = math.copysign(self.limits[j], tau[j])
        self.last = dict(x_e=x_e, y_e=y_e, psi_los=psi_los, y_int=self.y_int)
        return tau
