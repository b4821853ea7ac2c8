"""An independent reference of the design, written from the paper's equations with the
corrections of docs/errata.md and the cost of docs/cost.md.

It shares no code with derive/ and imports nothing from derive/ or odin/: every expression is
written out here by hand, and the partial derivatives that alpha_r (57) and tau_r2 (64) need are
derived by hand in closed form (control.py; tests/test_reference.py checks them against mpmath's
high-precision numerical differentiation). The time derivatives of V4 and V_Sigma along the closed
loop are taken numerically in high precision (lyapunov.py), not by the chain rule of a symbolic
expression.

Everything is evaluated with mpmath at DPS decimal digits, so the reference's own rounding error
is far below any tolerance a double-precision implementation can be held to. Parameters are
passed as a dict keyed by the element names of generated/manifest.json.

Modules: model.py (Eq. (7), (9), the tau_ud prefilter and its analytic step response, the
saturation functions of Definition 3.1), observers.py ((24), (69) and the centre
initialization), control.py ((29), (39), (40), (46), (57), (64), (65)), lyapunov.py ((27), (33),
(54), (61), (C6), the closed loop, (20) and (72)).
"""
from mpmath import mp

DPS = 40  #: decimal digits of every reference evaluation


def mpf(x):
    """A float (or anything mpmath takes) as an mpf at the current precision, exactly."""
    return mp.mpf(x)


def workdps():
    """Context in which every reference function runs."""
    return mp.workdps(DPS)
