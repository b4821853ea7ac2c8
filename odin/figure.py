"""What Fig. 2 shows, as plain data: the figure's title and ``figure_data``, the arrays,
numbers and strings it draws (picklable, no odin types, no matplotlib). odin.plots draws from
them; odin.render sends them to the figure's own process. This module imports nothing but the
standard library at the top, as odin.render must (it is imported before NumPy)."""
from __future__ import annotations


def title(s, source=None, time_constant=None):
    """The figure's title: where the parameters come from, feedback, plant, saturation
    function, gains; with ``time_constant`` (s, the slowest closed-loop mode on the line) a
    second line saying it."""
    fb = "output feedback (Section 5)" if s.solver.feedback == "output" else \
        "state feedback (Section 4)"
    g = s.gains
    return (f"ODIN, {source + ', ' if source else ''}{fb}, {s.solver.plant} plant, "
            f"σ = {s.solver.saturation}; K₁ = {g.k11:g} I, K₂ = {g.k21:g} I, "
            f"k₃ = {g.k3:g}, k₄ = {g.k4:g}, β = {g.beta_u1:g}; observer init "
            f"{s.initial.observer_init}"
            + (f"\nslowest closed-loop time constant {time_constant:.4g} s"
               + (f": too slow to converge within {s.solver.t_final:g} s "
                  f"(try --preset fast)" if time_constant > s.solver.t_final / 5 else "")
               if time_constant is not None and time_constant > 0 else ""))


def figure_data(result, title_=None, north_east=False):
    """Everything Fig. 2 draws, as plain arrays, numbers and strings (picklable, no odin
    types): the time t (s), the path (m), the tracking errors (m, rad), the observer errors
    (m/s, rad/s), the estimates with their bounds (8) and true values (N, N m), the controls
    (40)/(65), the cost integrand W (72) when the run carries it (else the largest tracking
    error), the title and the path orientation."""
    import numpy as np
    r, s = result, result.scenario
    b, L = s.bounds, s.true_loads()
    d = {"t": r.t, "title": title_ or "ODIN closed loop", "north_east": bool(north_east),
         "feedback": s.solver.feedback,
         "x": r.state("x"), "y": r.state("y"), "x_d": r.state("x_d"), "y_d": r.state("y_d"),
         "psi_err": r.state("psi") - r.state("psi_d"), "psi_e": r.series("errors", "psi_e"),
         "tau_u": r.series("tau", "tau_u"), "tau_r": r.series("tau", "tau_r")}
    for n in ("X2_tilde1", "X2_tilde2", "r_tilde"):
        d[n] = r.series("state_tilde", n)
    for comp in ("Eu", "Ev", "Er"):
        d[f"tau_hat_{comp}"] = r.series("tau_hat", f"tau_hat_{comp}")
        d[f"tau_{comp}"] = float(getattr(L, f"tau_{comp}"))
        d[f"tau_{comp}_min"] = float(getattr(b, f"tau_{comp}_min"))
        d[f"tau_{comp}_max"] = float(getattr(b, f"tau_{comp}_max"))
    if "cost" in r.diag:
        d["W"] = r.series("cost", "W")
    else:
        d["max_error"] = np.abs(r.diag["errors"]).max(axis=1)
    if r.tau_held is not None:   # a sampled-data run: what was commanded and what the plant got
        cmd = r.tau_held if r.tau_cmd is None else r.tau_cmd
        plant = r.tau_held if r.plant_input is None else r.plant_input
        act = s.actuators
        for k, a in enumerate("ur"):
            d[f"tau_{a}_cmd"], d[f"tau_{a}_plant"] = cmd[:, k], plant[:, k]
            d[f"tau_{a}_max"] = float(getattr(act, f"tau_{a}_max"))
        if r.at_limit is not None:
            d["at_limit_u"], d["at_limit_r"] = r.at_limit[:, 0], r.at_limit[:, 1]
        from .params import departure_values
        dep = departure_values(s)
        if dep:
            d["departures"] = "departures: " + ", ".join(f"{k} = {v:g}" if isinstance(v, float)
                                                          else f"{k} = {v}"
                                                          for k, v in dep.items())
    return d
