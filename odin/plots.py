"""Figure of a run in the layout of the paper's Fig. 2, panels (a) to (i).

(h) splits into τ_u and τ_r on their own axes (their scales differ by 40), (i) into |W| on a
log axis (marked where W < 0) and ∫₀ᵗ W dt on a linear one.
"""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib import ticker  # noqa: E402
import numpy as np  # noqa: E402

NEGATIVE = "tab:red"   # colour of the samples where W < 0


def title(s, source=None):
    """One line for the figure: where the parameters come from, feedback, plant, sigma, gains."""
    fb = "output feedback (Section 5)" if s.solver.feedback == "of" else \
        "state feedback (Section 4)"
    g = s.gains
    return (f"ODIN, {source + ', ' if source else ''}{fb}, {s.solver.plant} plant, "
            f"σ = {s.solver.sigma}; $K_1$ = {g.k11:g} I, $K_2$ = {g.k21:g} I, "
            f"$k_3$ = {g.k3:g}, $k_4$ = {g.k4:g}, β = {g.beta_u1:g}; observer init "
            f"{s.initial.observer_init}")


def path_axes(a, north_east=False):
    """Label a path axis; with ``north_east`` x (north) is drawn up and y (east) right.
    Returns the function that maps (x, y) to the drawn (horizontal, vertical)."""
    if north_east:
        a.set_xlabel("$y$ east (m)"), a.set_ylabel("$x$ north (m)")
        return lambda x, y: (y, x)
    a.set_xlabel("$x$ (m)"), a.set_ylabel("$y$ (m)")
    return lambda x, y: (x, y)


def _finish(a, xlabel="$t$ (s)", ylabel=None, title_=None, legend=True):
    # few ticks: drawing the figure is mostly laying out tick labels (~5 ms each)
    a.xaxis.set_major_locator(ticker.MaxNLocator(6, steps=[1, 2, 5, 10]))
    if a.get_yscale() == "log":
        a.yaxis.set_major_locator(ticker.LogLocator(numticks=6))
        a.yaxis.set_minor_locator(ticker.NullLocator())
    else:
        a.yaxis.set_major_locator(ticker.MaxNLocator(6, steps=[1, 2, 2.5, 5, 10]))
    a.set_xlabel(xlabel)
    if ylabel:
        a.set_ylabel(ylabel)
    if title_:
        a.set_title(title_, fontsize=10)
    a.grid(True, alpha=0.35)
    if legend:
        a.legend(fontsize=8)


def fig2(result, title_=None, north_east=False):
    """Panels: (a) path; (b) x − x_d, y − y_d; (c) ψ − ψ_d and ψ_e; (d) state-observer errors;
    (e)–(g) estimates with bounds and true values; (h) τ_u and τ_r on their own axes; (i) the
    cost integrand W (72): |W| on a log axis, red where W < 0, and ∫₀ᵗ W dt (when the run
    carries W, else the largest tracking error)."""
    r, s = result, result.scenario
    t = r.t
    fig = plt.figure(figsize=(14, 11.5))
    # fixed margins: tight_layout would lay every tick label out once more (~0.5 s)
    gs = fig.add_gridspec(3, 3, left=0.06, right=0.985, bottom=0.05, top=0.93, wspace=0.28,
                          hspace=0.3)
    ax = [fig.add_subplot(gs[i // 3, i % 3]) for i in range(7)]
    a = ax[0]
    to = path_axes(a, north_east)
    a.plot(*to(r.state("x"), r.state("y")), label="vehicle")
    a.plot(*to(r.state("x_d"), r.state("y_d")), "--", label="reference")
    a.axis("equal")
    _finish(a, a.get_xlabel(), None, "(a) path")
    a = ax[1]
    a.plot(t, r.state("x") - r.state("x_d"), label="$x - x_d$")
    a.plot(t, r.state("y") - r.state("y_d"), label="$y - y_d$")
    _finish(a, ylabel="position error (m)", title_="(b) position errors")
    a = ax[2]
    a.plot(t, r.state("psi") - r.state("psi_d"), label=r"$\psi - \psi_d$")
    a.plot(t, r.series("errors", "psi_e"), label=r"$\psi_e$")
    _finish(a, ylabel="heading error (rad)", title_="(c) heading errors")
    a = ax[3]
    for n, lab in (("X2_tilde1", r"$\tilde{X}_{2,1}$ (m/s)"),
                   ("X2_tilde2", r"$\tilde{X}_{2,2}$ (m/s)"), ("r_tilde", r"$\tilde{r}$ (rad/s)")):
        a.plot(t, r.series("state_tilde", n), label=lab)
    _finish(a, ylabel="state-observer error (m/s, rad/s)",
            title_="(d) state-observer errors" + (" (zero: state feedback)"
                                                  if s.solver.feedback == "sf" else ""))
    b, L = s.bounds, s.true_loads()
    for k, (comp, unit) in enumerate((("Eu", "N"), ("Ev", "N"), ("Er", "N m"))):
        a = ax[4 + k]
        sym = r"\tau_{" + comp + "}"
        a.plot(t, r.series("tau_hat", f"tau_hat_{comp}"), label=rf"$\hat{{\tau}}_{{{comp}}}$")
        a.axhline(getattr(L, f"tau_{comp}"), color="k", ls="--", label=f"true ${sym}$")
        a.axhline(getattr(b, f"tau_{comp}_min"), color="r", ls=":", label="bounds (8)")
        a.axhline(getattr(b, f"tau_{comp}_max"), color="r", ls=":")
        _finish(a, ylabel=f"${sym}$ ({unit})", title_=f"({'efg'[k]}) estimate of ${sym}$")
    h = gs[2, 1].subgridspec(2, 1, hspace=0.08)
    hu, hr = fig.add_subplot(h[0]), fig.add_subplot(h[1])
    hu.sharex(hr)
    hu.plot(t, r.series("tau", "tau_u"), color="tab:blue")
    hr.plot(t, r.series("tau", "tau_r"), color="tab:orange")
    hu.tick_params(labelbottom=False)
    _finish(hu, "", r"$\tau_u^*$ (N)", "(h) controls (40), (65)", legend=False)
    _finish(hr, ylabel=r"$\tau_r^*$ (N m)", legend=False)
    if "cost" in r.diag:
        W = r.series("cost", "W")
        i = gs[2, 2].subgridspec(2, 1, hspace=0.08)
        iw, ii = fig.add_subplot(i[0]), fig.add_subplot(i[1])
        iw.sharex(ii)
        tiny = np.finfo(float).tiny
        iw.semilogy(t, np.where(W > 0, W, np.nan).clip(tiny), color="tab:green",
                    label="$W > 0$")
        if (W < 0).any():
            iw.semilogy(t, np.where(W < 0, -W, np.nan), color=NEGATIVE, lw=2,
                        label="$-W$ where $W < 0$")
        iw.tick_params(labelbottom=False)
        peak = np.abs(W).max()
        if peak > 0:   # below 1e-15 of its peak W is round-off (a sum of terms of either sign)
            iw.set_ylim(max(peak * 1e-15, np.abs(W[W != 0]).min()), peak * 3)
        _finish(iw, "", "$|W|$ (log)", "(i) cost integrand $W$ (72)")
        cum = np.concatenate([[0.0], np.cumsum((W[1:] + W[:-1]) / 2 * np.diff(t))])
        ii.plot(t, cum, color="tab:green")
        ii.axhline(0.0, color="k", lw=0.6)
        _finish(ii, ylabel=r"$\int_0^t W\,dt$", legend=False)
        ii.text(0.98, 0.45, r"$= 2\beta\,(V_\Sigma(0) - V_\Sigma(t))$", ha="right",
                transform=ii.transAxes, fontsize=8)
    else:
        a = fig.add_subplot(gs[2, 2])
        e = np.abs(r.diag["errors"]).max(axis=1)
        a.semilogy(t, np.maximum(e, 1e-16))
        _finish(a, ylabel="max |error| (m, m/s, rad, rad/s)",
                title_="(i) largest tracking error", legend=False)
    fig.suptitle(title_ or "ODIN closed loop", fontsize=10)
    return fig


def save(fig, stem, pdf=False, dpi=100):
    """Save as stem.png (and stem.pdf with ``pdf``); return the paths."""
    paths = [f"{stem}.png"] + ([f"{stem}.pdf"] if pdf else [])
    for p in paths:
        fig.savefig(p, dpi=dpi)
    plt.close(fig)
    return paths
