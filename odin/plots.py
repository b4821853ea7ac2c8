"""Figure of a run in the layout of the paper's Fig. 2, panels (a) to (i)."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def fig2(result, title=None):
    """Panels: (a) path; (b) x - x_d, y - y_d; (c) psi - psi_d and psi_e; (d) state-observer
    errors; (e)-(g) estimates with bounds and true values; (h) controls; (i) cost integrand W
    (when the run carries it)."""
    r, s = result, result.scenario
    t = r.t
    fig, ax = plt.subplots(3, 3, figsize=(14, 11))
    ax = ax.ravel()
    a = ax[0]
    a.plot(r.state("x"), r.state("y"), label="vehicle")
    a.plot(r.state("x_d"), r.state("y_d"), "--", label="reference")
    a.set_xlabel("x (m)"), a.set_ylabel("y (m)"), a.set_title("(a) path"), a.axis("equal")
    a.legend()
    a = ax[1]
    a.plot(t, r.state("x") - r.state("x_d"), label="x - x_d")
    a.plot(t, r.state("y") - r.state("y_d"), label="y - y_d")
    a.set_xlabel("t (s)"), a.set_ylabel("position error (m)"), a.set_title("(b) position errors")
    a.legend()
    a = ax[2]
    a.plot(t, r.state("psi") - r.state("psi_d"), label="psi - psi_d")
    a.plot(t, r.series("errors", "psi_e"), label="psi_e")
    a.set_xlabel("t (s)"), a.set_ylabel("heading error (rad)"), a.set_title("(c) heading errors")
    a.legend()
    a = ax[3]
    for n, lab in (("X2_tilde1", "X~2,1 (m/s)"), ("X2_tilde2", "X~2,2 (m/s)"),
                   ("r_tilde", "r~ (rad/s)")):
        a.plot(t, r.series("state_tilde", n), label=lab)
    a.set_xlabel("t (s)"), a.set_ylabel("state-observer error (m/s, rad/s)")
    a.set_title("(d) state-observer errors" + (" (zero: state feedback)"
                                                if s.solver.feedback == "sf" else ""))
    a.legend()
    b, L = s.bounds, s.true_loads()
    for k, (comp, unit) in enumerate((("Eu", "N"), ("Ev", "N"), ("Er", "N m"))):
        a = ax[4 + k]
        a.plot(t, r.series("tau_hat", f"tau_hat_{comp}"), label=f"tau^_{comp}")
        a.axhline(getattr(L, f"tau_{comp}"), color="k", ls="--", label="true")
        a.axhline(getattr(b, f"tau_{comp}_min"), color="r", ls=":", label="bounds (8)")
        a.axhline(getattr(b, f"tau_{comp}_max"), color="r", ls=":")
        a.set_xlabel("t (s)"), a.set_ylabel(f"tau_{comp} ({unit})")
        a.set_title(f"({'efg'[k]}) estimate of tau_{comp}"), a.legend()
    a = ax[7]
    a.plot(t, r.series("tau", "tau_u"), label="tau_u (N)")
    a.plot(t, r.series("tau", "tau_r"), label="tau_r (N m)")
    a.set_xlabel("t (s)"), a.set_ylabel("control (N, N m)"), a.set_title("(h) controls")
    a.legend()
    a = ax[8]
    if "cost" in r.diag:
        a.plot(t, r.series("cost", "W"))
        a.set_yscale("symlog", linthresh=1e-3)
        a.set_xlabel("t (s)"), a.set_ylabel("W (units of V_Sigma per s)"), a.set_title("(i) cost integrand W (72)")
    else:
        e = np.abs(r.diag["errors"]).max(axis=1)
        a.semilogy(t, np.maximum(e, 1e-16))
        a.set_xlabel("t (s)"), a.set_ylabel("max |error| (m, m/s, rad, rad/s)")
        a.set_title("(i) largest tracking error")
    fig.suptitle(title or "ODIN closed loop")
    fig.tight_layout()
    return fig


def save(fig, stem):
    """Save as stem.png and stem.pdf; return the paths."""
    paths = [f"{stem}.png", f"{stem}.pdf"]
    fig.savefig(paths[0], dpi=110)
    fig.savefig(paths[1])
    plt.close(fig)
    return paths
