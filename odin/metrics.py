"""What a run achieved, defined once: convergence and settling, the robustness columns.

``settling`` is the one definition of "converged" every summary uses (odin sim's summary, the
Monte Carlo rows of continuous and sampled runs): every tracking error below the tolerance
from some sample on, to the end of the run. A NaN error counts as above the tolerance, so a
run that went non-finite is never converged.
"""
from __future__ import annotations

import math

import numpy as np

TOL_TEXT = "1e-3"       # converged: every tracking error below this (m, m/s, rad, rad/s)
TOL = float(TOL_TEXT)   # from then on; TOL_TEXT is how summaries print it


def settling(t, e_max, tol=TOL):
    """(converged, t_settle s): e_max is the largest |tracking error| at each time of t.
    t_settle is the first sample from which every later e_max is below tol: 0 when it always
    is, NaN when it is not at the end (not converged)."""
    e_max = np.asarray(e_max, float)
    above = np.nonzero(~(e_max < tol))[0]      # NaN counts as above
    if len(above) == 0:
        return True, 0.0
    if above[-1] + 1 < len(e_max):
        return True, float(t[above[-1] + 1])
    return False, math.nan


def bound_excursion(lo, hi, values):
    """Largest distance (>= 0) by which ``values`` (rows x 3) leave [lo, hi] (N or N m); NaN
    when a value is NaN."""
    values = np.asarray(values, float)
    return excursion(lo, hi, values.min(axis=0), values.max(axis=0))


def excursion(lo, hi, smallest, largest):
    """Largest distance (>= 0) by which values whose smallest and largest (per column) are
    ``smallest`` and ``largest`` leave [lo, hi]; NaN when any of them is NaN (Python's
    max(0.0, nan) is 0.0: a NaN estimate would read as no excursion); never -0.0."""
    return float(np.max([0.0, np.max(np.asarray(lo) - smallest),
                         np.max(largest - np.asarray(hi))])) + 0.0


def robustness(r) -> dict:
    """The robustness columns of a run (odin.core.Result): RMS position error
    sqrt(mean(X1e1^2 + X1e2^2)) (m) and RMS heading error (rad) over the second half of the
    run, peak |tau_u| (N), |tau_r| (N m) of the actuator output, the fraction of samples at an
    actuator limit, the largest excursion of the true load outside (8) (N or N m), the
    largest |tau_hat - tau_E| over the second half."""
    e = r.diag["errors"]
    late = r.t >= r.t[-1] / 2 - 1e-9
    s = r.scenario
    lo, hi = s.bounds.lo_hi()
    L = r.loads
    held = r.tau_held if r.tau_held is not None else r.diag["tau"]
    peak = np.nanmax(np.abs(held), axis=0)
    st = r.stats
    return dict(rms_position=float(np.sqrt(np.mean(e[late, 0] ** 2 + e[late, 1] ** 2))),
                rms_heading=float(np.sqrt(np.mean(e[late, 4] ** 2))),
                peak_tau_u=float(peak[0]), peak_tau_r=float(peak[1]),
                time_at_limit=float(max(st.get("time_at_limit_u", 0.0),
                                        st.get("time_at_limit_r", 0.0))),
                max_load_excursion=bound_excursion(lo, hi, L),
                max_estimate_error=float(np.abs(r.diag["tau_hat"][late] - L[late]).max()))


def summary_row(r, tol=TOL) -> dict:
    """One Monte Carlo summary row of a run (odin.montecarlo's columns): converged and the
    settling time (``settling``), the final largest error, the largest excursion of an
    estimate outside its bounds (8), the peak controls, and the robustness columns."""
    e = np.abs(r.diag["errors"]).max(axis=1)
    conv, t_settle = settling(r.t, e, tol)
    lo, hi = r.scenario.bounds.lo_hi()
    row = dict(converged=conv, t_settle=t_settle, final_max_error=float(e[-1]),
               max_bound_excursion=bound_excursion(lo, hi, r.diag["tau_hat"]),
               status="ok")
    row.update(robustness(r))
    return row
