"""Fig. 2 (odin.plots) and the process that draws it (odin.render): every panel shows the series
of the run it claims to, computed here from the Result independently of figure_data; the
process draws the very same pixels as the main process; what fails in it comes back as the
same kind of error; Ctrl-C and errors leave no process behind."""
import errno
import os
import pathlib
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from odin import core, errors, params, plots, render, sim
from odin.commands import sim as sim_cmd

ROOT = pathlib.Path(__file__).resolve().parent.parent
SHORT = ["--preset", "fast", "--t-final", "8", "--dt", "0.1"]


@pytest.fixture(scope="module")
def run8():
    return core.simulate(params.fast(t_final=8.0, dt=0.1))


def _panels(fig):
    """Axes by the letter of their title; (h) and (i) as (top, bottom) pairs."""
    by = {a.get_title()[1]: a for a in fig.axes if a.get_title().startswith("(")}
    for k in "hi":
        top = by[k]
        below = [a for a in fig.axes if a is not top and a.get_subplotspec().get_gridspec()
                 is top.get_subplotspec().get_gridspec()]
        assert len(below) == 1
        by[k] = (top, below[0])
    return by


def _labels(a):
    return [t.get_text() for t in a.get_legend().get_texts()]


def _hlines(a):
    """The y of every horizontal line of ``a`` (axhline: constant y over the axes)."""
    return sorted(float(ln.get_ydata()[0]) for ln in a.lines
                  if len(set(np.asarray(ln.get_ydata(), float))) == 1
                  and list(ln.get_xdata()) == [0, 1])


def test_every_panel_shows_its_series(run8):
    r, s = run8, run8.scenario
    fig = plots.fig2(r, plots.title(s, "preset fast"))
    p = _panels(fig)
    assert sorted(p) == list("abcdefghi")
    t = r.t
    # (a) the path of the vehicle and of the reference (9)
    (veh, ref) = p["a"].lines
    np.testing.assert_array_equal(veh.get_xdata(), r.state("x"))
    np.testing.assert_array_equal(veh.get_ydata(), r.state("y"))
    np.testing.assert_array_equal(ref.get_xdata(), r.state("x_d"))
    np.testing.assert_array_equal(ref.get_ydata(), r.state("y_d"))
    assert _labels(p["a"]) == ["vehicle", "reference"]
    # (b), (c) tracking errors; (d) the state-observer errors
    for k, want in (("b", [r.state("x") - r.state("x_d"), r.state("y") - r.state("y_d")]),
                    ("c", [r.state("psi") - r.state("psi_d"), r.series("errors", "psi_e")]),
                    ("d", [r.diag["state_tilde"][:, i] for i in range(3)])):
        assert len(p[k].lines) == len(want)
        for ln, w in zip(p[k].lines, want):
            np.testing.assert_array_equal(ln.get_xdata(), t)
            np.testing.assert_array_equal(ln.get_ydata(), w)
    assert _labels(p["b"]) == ["x − x_d", "y − y_d"]
    assert _labels(p["c"]) == ["ψ − ψ_d", "ψ_e"]
    assert _labels(p["d"]) == ["X̃₂,₁ (m/s)", "X̃₂,₂ (m/s)", "r̃ (rad/s)"]
    # (e)-(g): estimate, the true load of the reduced plant and the bounds (8)
    for k, comp in zip("efg", ("Eu", "Ev", "Er")):
        a = p[k]
        np.testing.assert_array_equal(a.lines[0].get_ydata(),
                                      r.series("tau_hat", f"tau_hat_{comp}"))
        assert _hlines(a) == sorted([getattr(s.loads, f"tau_{comp}"),
                                     getattr(s.bounds, f"tau_{comp}_min"),
                                     getattr(s.bounds, f"tau_{comp}_max")])
        assert _labels(a) == [f"τ̂_{comp}", f"true τ_{comp}", "bounds (8)"]
        assert f"τ_{comp}" in a.get_title() and f"τ_{comp}" in a.get_ylabel()
    # (h) the controls on axes of their own
    hu, hr = p["h"]
    np.testing.assert_array_equal(hu.lines[0].get_ydata(), r.series("tau", "tau_u"))
    np.testing.assert_array_equal(hr.lines[0].get_ydata(), r.series("tau", "tau_r"))
    # (i) |W| with W < 0 marked, and its integral
    iw, ii = p["i"]
    W = r.series("cost", "W")
    pos = [ln for ln in iw.lines if ln.get_label() == "W > 0"]
    np.testing.assert_array_equal(np.nan_to_num(pos[0].get_ydata()), np.where(W > 0, W, 0))
    assert _labels(iw) == ["W > 0", "−W where W < 0"]
    assert hr.get_xlabel() == ii.get_xlabel() == p["g"].get_xlabel() == "t (s)"
    assert "(zero: state feedback)" not in p["d"].get_title()


def test_time_panels_share_t_down_each_column(run8):
    """The panels above the bottom row show no t labels of their own; their t axis is the
    bottom one's, so it spans the same run."""
    fig = plots.fig2(run8)
    p = _panels(fig)
    for above, bottom in (("d", "g"), ("b", p["h"][1]), ("e", p["h"][1]), ("c", p["i"][1]),
                          ("f", p["i"][1]), (p["h"][0], p["h"][1]), (p["i"][0], p["i"][1])):
        above = p[above] if isinstance(above, str) else above
        bottom = p[bottom] if isinstance(bottom, str) else bottom
        assert above.get_shared_x_axes().joined(above, bottom)
        assert above.get_xlabel() == "" and not any(
            t.get_visible() for t in above.get_xticklabels())
        lo, hi = bottom.get_xlim()
        assert lo <= 0.0 and hi >= run8.t[-1]


def test_no_tick_is_built_beyond_the_view(run8):
    fig = plots.fig2(run8)
    fig.canvas.draw()
    for a in fig.axes:
        for axis, (lo, hi) in ((a.xaxis, a.get_xlim()), (a.yaxis, a.get_ylim())):
            locs = axis.get_majorticklocs()
            assert len(locs) >= 2
            assert all(min(lo, hi) - 1e-6 * abs(hi - lo) <= v <= max(lo, hi) + 1e-6 * abs(hi - lo)
                       for v in locs), (a.get_title(), locs, (lo, hi))


def test_decade_labels_in_unicode():
    assert plots._decade(1e-5) == "10⁻⁵"
    assert plots._decade(1.0) == "10⁰"
    assert plots._decade(1e3) == "10³"
    assert plots._decade(1e-12) == "10⁻¹²"


def test_state_feedback_says_the_observer_errors_are_zero():
    r = core.simulate(params.fast(feedback="state", t_final=1.0, dt=0.1))
    d = render.figure_data(r)
    assert np.all(d["X2_tilde1"] == 0)
    assert "(zero: state feedback)" in _panels(plots.draw(d))["d"].get_title()


# --- the figure's process ---------------------------------------------------------------------

def _gone(pid):
    """True when no process (not even a zombie) has this pid."""
    return not pathlib.Path(f"/proc/{pid}").exists() if pathlib.Path("/proc").is_dir() else \
        pytest.skip("needs /proc")


def _pixels(path):
    from PIL import Image
    return np.asarray(Image.open(path))


def test_the_process_draws_the_same_pixels(run8, tmp_path):
    data = render.figure_data(run8, "a title")
    r = render.Renderer(fork=False)
    paths = r.draw(data, tmp_path / "p", pdf=True)
    assert paths == [str(tmp_path / "p.png"), str(tmp_path / "p.pdf")]
    assert r.returncode == 0 and _gone(r.pid)
    assert (tmp_path / "p.pdf").read_bytes().startswith(b"%PDF")
    plots.save(plots.draw(data), tmp_path / "q")
    np.testing.assert_array_equal(_pixels(tmp_path / "p.png"), _pixels(tmp_path / "q.png"))


def test_an_oserror_in_the_process_comes_back_as_that_oserror(run8, tmp_path):
    stem = tmp_path / "no such folder" / "fig2"
    r = render.Renderer(fork=False)
    with pytest.raises(FileNotFoundError) as e:
        r.draw(render.figure_data(run8), stem)
    assert e.value.errno == errno.ENOENT and "no such folder" in str(e.value.filename)
    assert _gone(r.pid)


def test_a_defect_in_the_process_is_a_render_error_with_its_traceback(run8, tmp_path):
    data = render.figure_data(run8)
    del data["tau_u"]
    r = render.Renderer(fork=False)
    with pytest.raises(render.RenderError, match="KeyError: 'tau_u'") as e:
        r.draw(data, tmp_path / "fig2")
    assert "Traceback" in "".join(e.value.__notes__) and "plots.py" in "".join(e.value.__notes__)
    assert _gone(r.pid)


def test_a_process_that_hangs_is_ended_after_the_timeout(tmp_path, monkeypatch):
    """A process that never answers (stopped here) costs DRAW_TIMEOUT, not the run, also when
    the request (a 60-s run: more than a pipe's buffer) cannot even be written: draw raises
    RenderTimeout (odin.sim then draws in place) and the process is killed and reaped."""
    import pickle
    data = render.figure_data(core.simulate(params.fast(t_final=60.0)))
    assert len(pickle.dumps(data)) > 1 << 17
    monkeypatch.setattr(render, "DRAW_TIMEOUT", 0.5)
    for fork in (False, True):
        r = render.Renderer(fork=fork)
        os.kill(r.pid, signal.SIGSTOP)
        t0 = time.monotonic()
        with pytest.raises(render.RenderTimeout, match="no answer within 0.5 s"):
            r.draw(data, tmp_path / "fig2")
        assert time.monotonic() - t0 < 5.0
        assert _gone(r.pid) and not (tmp_path / "fig2.png").exists()


def test_a_process_that_died_gives_way_to_drawing_in_place(run8, tmp_path, monkeypatch):
    """A process killed before it answers (out of memory, a signal) is RenderDied; odin sim
    then draws the figure in this process and the run lands complete."""
    r = render.Renderer(fork=False)
    os.kill(r.pid, signal.SIGKILL)
    with pytest.raises(render.RenderDied, match="ended"):
        r.draw(render.figure_data(run8), tmp_path / "x")
    dead = render.Renderer(fork=False)
    os.kill(dead.pid, signal.SIGKILL)
    monkeypatch.setattr(render, "take", lambda: dead)
    assert errors.run(sim_cmd.main, SHORT + ["--out", str(tmp_path / "o")]) == 0
    assert (tmp_path / "o" / "fig2.png").exists() and _gone(dead.pid)


def test_a_missing_matplotlib_says_what_to_do(run8, tmp_path, monkeypatch, capsys):
    fake = tmp_path / "fake"
    (fake / "matplotlib").mkdir(parents=True)
    (fake / "matplotlib" / "__init__.py").write_text(
        "raise ModuleNotFoundError(\"No module named 'matplotlib'\", name='matplotlib')\n")
    monkeypatch.setenv("PYTHONPATH", str(fake))
    r = render.Renderer(fork=False)
    with pytest.raises(errors.RunError, match=r"needs matplotlib.*pip install matplotlib, or "
                                              r"run with --no-plot"):
        r.draw(render.figure_data(run8), tmp_path / "fig2")
    # in this process (odin sim without the early process) the same error
    import odin
    monkeypatch.delattr(odin, "plots")
    monkeypatch.delitem(sys.modules, "odin.plots")
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(errors.RunError, match="needs matplotlib"):
        render.draw_here(render.figure_data(run8), tmp_path / "fig2")
    # odin sim: exit 1, one line saying what to do, the previous results unchanged
    out = tmp_path / "out"
    out.mkdir()
    (out / "metadata.json").write_text("{}")
    rc = errors.run(sim_cmd.main, SHORT[:2] + ["--t-final", "0.5", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 1 and err.startswith("error: the figure needs matplotlib") and \
        "--no-plot" in err and "Traceback" not in err
    assert [f.name for f in out.iterdir()] == ["metadata.json"]
    assert not [f for f in tmp_path.iterdir() if ".tmp-" in f.name]


def test_an_unused_process_is_ended_and_reaped():
    r = render.Renderer(fork=False)
    r.close()
    assert r.returncode is not None and _gone(r.pid)
    r.close()                                    # idempotent


def test_no_plot_never_starts_the_process(monkeypatch, tmp_path):
    started = []
    monkeypatch.setattr(render, "Renderer", lambda *a, **k: started.append(1) or object())
    monkeypatch.setattr(render, "_EARLY", [])
    for argv in (["--no-plot"], ["--out", "x", "--no-pl"], ["--help"], ["-h"], ["--version"]):
        render.start_early(argv)
    assert not started and render.take() is None
    render.start_early(["--out", "x"])
    assert started == [1] and render.take() is not None and render.take() is None
    # and odin sim --no-plot builds none either
    assert errors.run(sim_cmd.main, SHORT[:2] + ["--t-final", "0.5", "--no-plot", "--out",
                                             str(tmp_path / "o")]) == 0
    assert started == [1]


def test_odin_sim_starts_the_process_before_the_runtime(tmp_path):
    """The console script (odin.console) starts the figure's process for `odin sim`, before
    CasADi and odin.cli are imported, and the command then draws with it (not in place)."""
    probe = textwrap.dedent("""
        import sys
        from odin import console, render
        start, draw_here = render.start_early, render.draw_here
        def spy(argv):
            print("runtime imported at the start:", "casadi" in sys.modules or
                  "odin.cli" in sys.modules)
            return start(argv)
        def no(*a, **k):
            raise AssertionError("drawn in place")
        render.start_early, render.draw_here = spy, no
        sys.exit(console.main(sys.argv[1:]))
    """)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = tmp_path / "o"
    p = subprocess.run([sys.executable, "-c", probe, "sim", *SHORT, "--out", str(out)],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert "runtime imported at the start: False" in p.stdout
    assert (out / "fig2.png").exists()


def _sim(tmp_path, out, *extra):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-m", "odin.sim", *SHORT, "--out", str(out),
                             *extra], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def test_python_m_odin_sim_draws_in_its_process_the_figure_odin_sim_draws(tmp_path):
    """python -m odin.sim forks the figure's process at its top; in this process sim_cmd.main
    draws in place: the same figure, pixel for pixel."""
    p = _sim(tmp_path, tmp_path / "forked")
    out, err = p.communicate(timeout=120)
    assert p.returncode == 0, err
    assert "fig2.png" in out and not err
    assert errors.run(sim_cmd.main, SHORT + ["--out", str(tmp_path / "here")]) == 0
    np.testing.assert_array_equal(_pixels(tmp_path / "forked" / "fig2.png"),
                                  _pixels(tmp_path / "here" / "fig2.png"))


def _children(pid):
    try:
        text = pathlib.Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(c) for c in text.split()]


@pytest.mark.skipif(not pathlib.Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
def test_ctrl_c_while_the_figure_is_drawn_replaces_nothing_and_leaves_no_process(tmp_path):
    out = tmp_path / "out"
    assert errors.run(sim_cmd.main, SHORT + ["--no-plot", "--out", str(out)]) == 0
    before = {f.name: f.read_bytes() for f in out.iterdir()}
    p = _sim(tmp_path, out)
    deadline = time.monotonic() + 60
    kids = []
    # wait until the run is inside its output set (its staging folder exists) with its process
    while time.monotonic() < deadline and p.poll() is None:
        kids = _children(p.pid)
        if kids and any(".out.tmp-" in f.name for f in tmp_path.iterdir()):
            break
        time.sleep(0.005)
    assert kids, "the figure's process was not started"
    os.kill(p.pid, signal.SIGINT)              # the main process only, as the test of cleanup
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert err.startswith("interrupted:") and "Traceback" not in err
    assert all(_gone(k) for k in kids)         # killed and reaped before the main one ended
    assert {f.name: f.read_bytes() for f in out.iterdir()} == before
    assert not [f for f in tmp_path.iterdir() if ".tmp-" in f.name]
