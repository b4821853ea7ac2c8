"""Animation of a run's path: the vehicle drawn at (x, y) pointing along its heading ψ, its
trail, the reference (9) and its current point, and the time.

MP4 through ffmpeg when it is installed, else a GIF through matplotlib's Pillow writer.
"""
from __future__ import annotations

import shutil

import matplotlib

matplotlib.use("Agg")
import matplotlib.animation as mpl_animation  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from . import errors, plots  # noqa: E402

FPS = 15
MAX_FRAMES = 120     # a 60-s run plays in 8 s: frames are a subsample of the output grid
# the vehicle's outline in its body frame (x forward, y starboard), in units of its length
HULL = np.array([[0.6, 0.0], [-0.4, 0.35], [-0.25, 0.0], [-0.4, -0.35], [0.6, 0.0]])


def hull(x, y, psi, length):
    """Outline of the vehicle at (x, y) m with heading psi rad: R(psi) * HULL * length."""
    c, s = np.cos(psi), np.sin(psi)
    bx, by = HULL[:, 0] * length, HULL[:, 1] * length
    return x + c * bx - s * by, y + s * bx + c * by


class _BlittedPillowWriter(mpl_animation.PillowWriter):
    """matplotlib's Pillow writer taking each frame from the canvas as last drawn: the axes,
    ticks and reference path are drawn once and only the moving artists each frame (a full
    redraw per frame costs some 0.1 s of text layout)."""

    def grab_frame(self, **savefig_kwargs):
        from PIL import Image
        w, h = self.fig.canvas.get_width_height()
        self._frames.append(Image.frombuffer("RGBA", (w, h),
                                             bytes(self.fig.canvas.buffer_rgba()),
                                             "raw", "RGBA", 0, 1))


def writer_for(fmt=None):
    """('mp4', FFMpegWriter) when ffmpeg exists (or fmt='mp4'), else ('gif', Pillow writer)."""
    if fmt is None:
        fmt = "mp4" if shutil.which("ffmpeg") else "gif"
    if fmt == "mp4":
        return "mp4", mpl_animation.FFMpegWriter(fps=FPS)
    if fmt == "gif":
        return "gif", _BlittedPillowWriter(fps=FPS)
    raise ValueError(f"animation format must be 'gif' or 'mp4': got {fmt!r}")


def save(result, stem, north_east=False, fmt=None, dpi=72):
    """Write stem.mp4 or stem.gif into stem's folder, which must exist (an OSError
    otherwise); return its path."""
    errors.check_path(stem, "animate.save: stem")
    ext, writer = writer_for(fmt)
    r = result
    t, x, y, psi = r.t, r.state("x"), r.state("y"), r.state("psi")
    xd, yd = r.state("x_d"), r.state("y_d")
    frames = np.unique(np.linspace(0, len(t) - 1, min(MAX_FRAMES, len(t))).astype(int))
    fig, a = plt.subplots(figsize=(5.5, 5.5), dpi=dpi)
    to = plots.path_axes(a, north_east)
    allx, ally = to(np.concatenate([x, xd]), np.concatenate([y, yd]))
    span = max(np.ptp(allx), np.ptp(ally), 1.0)
    pad = 0.08 * span
    cx, cy = (allx.min() + allx.max()) / 2, (ally.min() + ally.max()) / 2
    a.set_xlim(cx - span / 2 - pad, cx + span / 2 + pad)
    a.set_ylim(cy - span / 2 - pad, cy + span / 2 + pad)
    a.set_aspect("equal")
    a.grid(True, alpha=0.35)
    a.plot(*to(xd, yd), "--", color="tab:orange", lw=1, label="reference path")
    ref_dot, = a.plot([], [], "o", color="tab:orange", ms=5, label="reference now")
    trail, = a.plot([], [], color="tab:blue", lw=1.2, label="trail")
    body, = a.fill([np.nan], [np.nan], color="tab:blue", alpha=0.85, label="vehicle (heading)")
    stamp = a.text(0.02, 0.97, "", transform=a.transAxes, va="top", fontsize=9)
    a.legend(loc="upper right", fontsize=7)
    a.set_title("ODIN path" + (" (x north, y east)" if north_east else ""), fontsize=10)
    moving = (trail, body, ref_dot, stamp)
    for art in moving:
        art.set_animated(True)
    length = 0.05 * span
    path = f"{stem}.{ext}"
    canvas = fig.canvas
    with writer.saving(fig, path, dpi):
        canvas.draw()
        background = canvas.copy_from_bbox(fig.bbox)
        for k in frames:
            hx, hy = hull(x[k], y[k], psi[k], length)
            body.set_xy(np.column_stack(to(hx, hy)))
            trail.set_data(*to(x[:k + 1], y[:k + 1]))
            ref_dot.set_data(*to(xd[k:k + 1], yd[k:k + 1]))
            stamp.set_text(f"t = {t[k]:6.2f} s\nψ = {psi[k]:+.2f} rad")
            if ext == "gif":
                canvas.restore_region(background)
                for art in moving:
                    a.draw_artist(art)
            else:
                for art in moving:
                    art.set_animated(False)
            writer.grab_frame()
    plt.close(fig)
    return path
