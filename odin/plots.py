"""Figure of a run in the layout of the paper's Fig. 2, panels (a) to (i).

(h) splits into τ_u and τ_r on their own axes (their scales differ by 40), (i) into |W| on a
log axis (marked where W < 0) and ∫₀ᵗ W dt on a linear one.

Drawn with matplotlib's object-oriented API (``matplotlib.figure.Figure`` on an Agg canvas, no
pyplot) and, wherever DejaVu Sans has the glyphs, Unicode text rather than mathtext: laying
out and drawing text is most of the figure's cost. ``fig2`` draws from a Result;
``odin.render.figure_data`` takes from it the arrays and numbers the figure shows and ``draw``
draws from those alone, so that ``odin.render.Renderer`` can draw in a process of its own
(started before the run, it imports matplotlib while the main process simulates).
"""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
from matplotlib import ticker  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
import numpy as np  # noqa: E402

from . import errors  # noqa: E402

# plain data and the title (no matplotlib): also what odin.render's process is sent
from .figure import figure_data, title  # noqa: E402,F401

NEGATIVE = "tab:red"   # colour of the samples where W < 0
# zlib level of fig2.png: Pillow's default 6 takes 1.5x as long for a 10 % smaller file
PNG = {"compress_level": 1}
_SUP = str.maketrans("0123456789-", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻")


def path_axes(a, north_east=False):
    """Label a path axis; with ``north_east`` x (north) is drawn up and y (east) right.
    Returns the function that maps (x, y) to the drawn (horizontal, vertical)."""
    if north_east:
        a.set_xlabel("y east (m)"), a.set_ylabel("x north (m)")
        return lambda x, y: (y, x)
    a.set_xlabel("x (m)"), a.set_ylabel("y (m)")
    return lambda x, y: (x, y)


def _decade(v, pos=None):
    """Label of a decade tick, 10⁻⁵, in Unicode (LogFormatterSciNotation writes mathtext)."""
    e = np.log10(v) if v > 0 else np.nan
    return "10" + f"{int(round(e)):d}".translate(_SUP) if np.isfinite(e) else ""


class _InView:
    """A locator without the ticks beyond the view, for which matplotlib would still build
    (invisible) tick objects: building and laying out ticks is most of the figure's cost."""

    def __call__(self):
        lo, hi = sorted(self.axis.get_view_interval())
        tol = 1e-9 * (hi - lo)
        return [v for v in super().__call__() if lo - tol <= v <= hi + tol]


class _Linear(_InView, ticker.MaxNLocator):
    pass


class _Log(_InView, ticker.LogLocator):
    pass


def _style_axes(a, xlabel="t (s)", ylabel=None, title_=None, legend=True):
    a.xaxis.set_major_locator(_Linear(4, steps=[1, 2, 5, 10]))
    if a.get_yscale() == "log":
        a.yaxis.set_major_locator(_Log(numticks=6))
        a.yaxis.set_minor_locator(ticker.NullLocator())
        a.yaxis.set_major_formatter(ticker.FuncFormatter(_decade))
    else:
        a.yaxis.set_major_locator(_Linear(5, steps=[1, 2, 2.5, 5, 10]))
    if xlabel:
        a.set_xlabel(xlabel)
    if ylabel:
        a.set_ylabel(ylabel)
    if title_:
        a.set_title(title_, fontsize=10, y=1.0)   # placed: no search above tick labels
    a.grid(True, alpha=0.35)
    if legend:
        a.legend(fontsize=8)


def fig2(result, title_=None, north_east=False):
    """Fig. 2 of a Result: ``draw(figure_data(result, title_, north_east))``."""
    return draw(figure_data(result, title_, north_east))


def draw(d):
    """Panels: (a) path; (b) x − x_d, y − y_d; (c) ψ − ψ_d and ψ_e; (d) state-observer errors;
    (e)–(g) estimates with bounds and true values; (h) τ_u and τ_r on their own axes; (i) the
    cost integrand W (72): |W| on a log axis, red where W < 0, and ∫₀ᵗ W dt (when the run
    carries W, else the largest tracking error). ``d``: figure_data. The time panels of a
    column share their t axis, labelled at the bottom of the column."""
    t = d["t"]
    fig = Figure(figsize=(14, 11.5))
    FigureCanvasAgg(fig)
    # fixed margins: tight_layout would lay every tick label out once more (~0.5 s)
    gs = fig.add_gridspec(3, 3, left=0.06, right=0.985, bottom=0.05, top=0.93, wspace=0.28,
                          hspace=0.3)
    a = fig.add_subplot(gs[0, 0])
    to = path_axes(a, d["north_east"])
    a.plot(*to(d["x"], d["y"]), label="vehicle")
    a.plot(*to(d["x_d"], d["y_d"]), "--", label="reference")
    a.axis("equal")
    _style_axes(a, a.get_xlabel(), None, "(a) path")
    # the bottom axes of each column of time panels; those above share their t axis
    h = gs[2, 1].subgridspec(2, 1, hspace=0.08)
    hu, hr = fig.add_subplot(h[0]), fig.add_subplot(h[1])
    i = gs[2, 2].subgridspec(2, 1, hspace=0.08)
    top, bottom = (fig.add_subplot(i[0]), fig.add_subplot(i[1])) if "W" in d else \
        (None, fig.add_subplot(gs[2, 2]))
    g = fig.add_subplot(gs[2, 0])
    column = {0: g, 1: hr, 2: bottom}

    def above(row, col):
        ax = fig.add_subplot(gs[row, col], sharex=column[col])
        ax.tick_params(labelbottom=False)
        return ax

    a = above(0, 1)
    a.plot(t, d["x"] - d["x_d"], label="x − x_d")
    a.plot(t, d["y"] - d["y_d"], label="y − y_d")
    _style_axes(a, None, "position error (m)", "(b) position errors")
    a = above(0, 2)
    a.plot(t, d["psi_err"], label="ψ − ψ_d")
    a.plot(t, d["psi_e"], label="ψ_e")
    _style_axes(a, None, "heading error (rad)", "(c) heading errors")
    a = above(1, 0)
    for n, lab in (("X2_tilde1", "X̃₂,₁ (m/s)"), ("X2_tilde2", "X̃₂,₂ (m/s)"),
                   ("r_tilde", "r̃ (rad/s)")):
        a.plot(t, d[n], label=lab)
    _style_axes(a, None, "state-observer error (m/s, rad/s)",
            "(d) state-observer errors" + (" (zero: state feedback)"
                                           if d["feedback"] == "state" else ""))
    for k, (comp, unit) in enumerate((("Eu", "N"), ("Ev", "N"), ("Er", "N m"))):
        a = g if k == 2 else above(1, k + 1)
        sym = f"τ_{comp}"
        a.plot(t, d[f"tau_hat_{comp}"], label=f"τ̂_{comp}")
        a.axhline(d[f"tau_{comp}"], color="k", ls="--", label=f"true {sym}")
        a.axhline(d[f"tau_{comp}_min"], color="r", ls=":", label="bounds (8)")
        a.axhline(d[f"tau_{comp}_max"], color="r", ls=":")
        _style_axes(a, "t (s)" if k == 2 else None, f"{sym} ({unit})",
                f"({'efg'[k]}) estimate of {sym}")
    hu.sharex(hr)
    hu.tick_params(labelbottom=False)
    if "tau_u_plant" in d:
        _controls_sampled(hu, hr, t, d)
    else:
        hu.plot(t, d["tau_u"], color="tab:blue")
        hr.plot(t, d["tau_r"], color="tab:orange")
        _style_axes(hu, None, "τᵤ* (N)", "(h) controls (40), (65)", legend=False)
        _style_axes(hr, ylabel="τᵣ* (N m)", legend=False)
    if "W" in d:
        W = d["W"]
        iw, ii = top, bottom
        iw.sharex(ii)
        tiny = np.finfo(float).tiny
        iw.semilogy(t, np.where(W > 0, W, np.nan).clip(tiny), color="tab:green",
                    label="W > 0")
        if (W < 0).any():
            iw.semilogy(t, np.where(W < 0, -W, np.nan), color=NEGATIVE, lw=2,
                        label="−W where W < 0")
        iw.tick_params(labelbottom=False)
        peak = np.abs(W).max()
        if peak > 0:   # below 1e-15 of its peak W is round-off (a sum of terms of either sign)
            iw.set_ylim(max(peak * 1e-15, np.abs(W[W != 0]).min()), peak * 3)
        _style_axes(iw, None, "|W| (log)", "(i) cost integrand W (72)")
        cum = np.concatenate([[0.0], np.cumsum((W[1:] + W[:-1]) / 2 * np.diff(t))])
        ii.plot(t, cum, color="tab:green")
        ii.axhline(0.0, color="k", lw=0.6)
        _style_axes(ii, ylabel="∫₀ᵗ W dt", legend=False)
        ii.text(0.98, 0.45, "= 2β (V_Σ(0) − V_Σ(t))", ha="right",
                transform=ii.transAxes, fontsize=8)
    else:
        a = bottom
        a.semilogy(t, np.maximum(d["max_error"], 1e-16))
        _style_axes(a, ylabel="max |error| (m, m/s, rad, rad/s)",
                title_="(i) largest tracking error", legend=False)
    fig.suptitle(d["title"] + ("\n" + d["departures"] if "departures" in d else ""),
                 fontsize=10)
    return fig


def _controls_sampled(hu, hr, t, d):
    """(h) of a sampled-data run: the held command (steps) and what the plant received (after
    magnitude limit, rate limit and lag), the magnitude limits dashed, the samples at a limit
    shaded."""
    for a, ax, unit, colour in (("u", hu, "N", "tab:blue"), ("r", hr, "N m", "tab:orange")):
        ax.step(t, d[f"tau_{a}_cmd"], where="post", color=colour, alpha=0.45, lw=1,
                label="commanded (held)")
        ax.plot(t, d[f"tau_{a}_plant"], color=colour, lw=1.4, label="at the plant")
        lim = d[f"tau_{a}_max"]
        if np.isfinite(lim):
            ax.axhline(lim, color="r", ls=":", lw=0.8, label="magnitude limit")
            ax.axhline(-lim, color="r", ls=":", lw=0.8)
        at = d.get(f"at_limit_{a}")
        if at is not None and np.any(at):
            ax.fill_between(t, 0, 1, where=at.astype(bool), step="post", color="r",
                            alpha=0.12, lw=0, transform=ax.get_xaxis_transform(),
                            label="at a limit")
    _style_axes(hu, None, "τᵤ (N)", "(h) controls: commanded and at the plant")
    _style_axes(hr, ylabel="τᵣ (N m)", legend=np.isfinite(d["tau_r_max"]))


def save(fig, stem, pdf=False, dpi=100):
    """Save as stem.png (and stem.pdf with ``pdf``) into stem's folder, which must exist (an
    OSError otherwise); return the paths."""
    errors.check_path(stem, "plots.save: stem")
    paths = [f"{stem}.png"] + ([f"{stem}.pdf"] if pdf else [])
    for p in paths:
        fig.savefig(p, dpi=dpi, **({"pil_kwargs": PNG} if p.endswith(".png") else {}))
    return paths


def _figure(w, h):
    fig = Figure(figsize=(w, h))
    FigureCanvasAgg(fig)
    return fig


def _labels(a, xlabel, ylabel, title_, legend=True):
    """Labels, title, grid and legend of an axis whose scale chooses its own ticks (log,
    symlog, equal aspect): _style_axes' locators are for linear and log axes."""
    a.set_xlabel(xlabel)
    a.set_ylabel(ylabel)
    a.set_title(title_, fontsize=10, y=1.0)
    a.grid(True, alpha=0.35)
    if legend:
        a.legend(fontsize=8)


def gains_check_figure(modes, title_):
    """`odin gains check`: (a) the eigenvalues of the linearized error dynamics on the straight
    line, (b) the Floquet multipliers of one period on the circle with the unit circle, (c) the
    time constant of every mode (1/s of decay: -1/Re(lambda), -T/ln|mu|), the slowest marked.
    ``modes``: odin.gains.local_modes."""
    fig = _figure(14, 4.6)
    ax = fig.subplots(1, 3)
    fig.subplots_adjust(left=0.06, right=0.98, bottom=0.13, top=0.84, wspace=0.3)
    line, circle = modes.get("line"), modes.get("circle")
    taus = []
    if line is not None:
        lam = np.array(line["eigenvalues"])
        ax[0].plot(lam.real, lam.imag, "x", color="tab:blue", label="eigenvalues")
        ax[0].plot([line["eigenvalue"].real], [line["eigenvalue"].imag], "o", mfc="none",
                   color="r", ms=10, label=f"slowest: τ = {line['time_constant']:.4g} s")
        ax[0].axvline(0.0, color="k", lw=0.6)
        ax[0].set_xscale("symlog", linthresh=1e-3)
        _labels(ax[0], "Re λ (1/s)", "Im λ (1/s)", "(a) straight line: eigenvalues")
        taus.append(("line", np.sort(-1.0 / lam.real)[::-1]))
    if circle is not None:
        mu = np.array(circle["multipliers"])
        phi = np.linspace(0, 2 * np.pi, 361)
        ax[1].plot(np.cos(phi), np.sin(phi), color="k", lw=0.6, label="|μ| = 1")
        ax[1].plot(mu.real, mu.imag, "x", color="tab:orange", label="multipliers")
        ax[1].plot([circle["multiplier"].real], [circle["multiplier"].imag], "o", mfc="none",
                   color="r", ms=10, label=f"slowest: τ = {circle['time_constant']:.4g} s")
        ax[1].axis("equal")
        _labels(ax[1], "Re μ", "Im μ", f"(b) circle: Floquet multipliers, T = "
                                        f"{circle['period']:.4g} s")
        with np.errstate(divide="ignore"):
            taus.append(("circle", np.sort(-circle["period"] / np.log(np.abs(mu)))[::-1]))
    for name, t in taus:
        ax[2].semilogy(np.arange(1, len(t) + 1), np.where(t > 0, t, np.nan), "o-", ms=4,
                       label=name)
    _style_axes(ax[2], "mode (slowest first)", "time constant (s)", "(c) time constants",
            legend=bool(taus))
    fig.suptitle(title_, fontsize=10)
    return fig


def gains_tune_figure(start, tuned, history, objective, title_):
    """`odin gains tune`: (a) ‖X1e‖ and (b) |ψ_e| of the start and the tuned gains over the
    run (log), (c) the objective at each IPOPT iteration. ``start``, ``tuned``: Results;
    ``history``: (iteration, objective) pairs."""
    fig = _figure(14, 4.6)
    ax = fig.subplots(1, 3)
    fig.subplots_adjust(left=0.06, right=0.98, bottom=0.13, top=0.84, wspace=0.3)
    for r, label, style in ((start, "start", "--"), (tuned, "tuned", "-")):
        n1 = np.hypot(r.series("errors", "X1e1"), r.series("errors", "X1e2"))
        ax[0].semilogy(r.t, np.maximum(n1, 1e-16), style, label=label)
        ax[1].semilogy(r.t, np.maximum(np.abs(r.series("errors", "psi_e")), 1e-16), style,
                       label=label)
    _style_axes(ax[0], ylabel="‖X1e‖ (m)", title_="(a) position error")
    _style_axes(ax[1], ylabel="|ψ_e| (rad)", title_="(b) heading error")
    if history:
        k, f = zip(*history)
        ax[2].plot(k, f, "o-", ms=4)
    _style_axes(ax[2], "IPOPT iteration", objective, "(c) objective", legend=False)
    ax[2].xaxis.set_major_locator(_Linear(5, integer=True))
    fig.suptitle(title_, fontsize=10)
    return fig


def lyapunov_figure(samples, title_):
    """`odin lyapunov`: the sampled V̇4 against the bound the theory claims (V̇4 < 0), over
    ‖X1e‖, one panel per segment: each scale and case a colour, the points above 0 (where the
    claim fails) drawn over the rest. ``samples``: (scale, segment, case, ‖X1e‖, V̇4)."""
    segs = sorted({s[1] for s in samples}, key=("line", "circle").index)
    fig = _figure(6.5 * max(len(segs), 1), 4.8)
    ax = np.atleast_1d(fig.subplots(1, max(len(segs), 1)))
    fig.subplots_adjust(left=0.09, right=0.98, bottom=0.12, top=0.84, wspace=0.25)
    for a, seg in zip(ax, segs):
        for scale, s, case, r, vd in samples:
            if s != seg:
                continue
            neg = vd < 0
            frac = neg.mean()
            a.plot(r[neg], vd[neg], ".", ms=2, alpha=0.5,
                   label=f"scale {scale:g}, {case}: V̇4 < 0 at {frac:.1%}")
            if (~neg).any():
                a.plot(r[~neg], vd[~neg], ".", ms=3, color="r")
        a.axhline(0.0, color="k", lw=1.0, label="bound V̇4 = 0 (red: above it)")
        a.set_xscale("log")
        a.set_yscale("symlog", linthresh=1e-6)
        _labels(a, "‖X1e‖ (m)", "V̇4 (J/s)", f"{seg}: sampled V̇4", legend=False)
        a.legend(fontsize=7, markerscale=4)
    fig.suptitle(title_, fontsize=10)
    return fig
