"""What a newcomer's first run says: the paper's gains converge with a time constant of about
938 s, computed from the generated Jacobian, and the summary and the figure's title say so and
name the command that converges (--preset fast)."""
import math

import pytest

from odin import gains, loader, params, render, sim
from odin.commands import sim as sim_cmd
from odin import summary


def _slow_root(s):
    """Slow root of λ² + ((d_l + k2)/m) λ + k1 k2/m = 0: the position-error loop of (31), (51)
    linearized about the straight line per axis, with K2 σ(X2e) ≈ k2 X2e (docs/results.md).
    An independent, hand-derived check of the generated Jacobian's slowest eigenvalue."""
    v, g = s.vehicle, s.gains
    a, b = (v.d_l + g.k21) / v.m, g.k11 * g.k21 / v.m
    return (-a + math.sqrt(a * a - 4 * b)) / 2


@pytest.mark.parametrize("preset", ["paper", "fast"])
def test_time_constant_matches_the_hand_linearization(preset):
    s = params.PRESETS[preset]()
    tc = summary.time_constant(loader.library("tanh"), s)
    assert tc == pytest.approx(-1 / _slow_root(s), rel=0.02)


def test_the_paper_run_explains_its_slow_convergence(capsys, tmp_path):
    assert sim_cmd.main(["--no-plot", "--out", str(tmp_path / "sim")]) == 0
    out = capsys.readouterr().out
    assert "all tracking errors < 1e-3: not within the run" in out
    (line,) = [ln for ln in out.splitlines() if ln.startswith("slowest closed-loop")]
    tc = float(line.split(": ")[-1].removesuffix(" s"))
    assert 930 < tc < 945   # 937.6 s; -1/slow root of the hand linearization: 938.0 s
    (note,) = [ln for ln in out.splitlines() if ln.startswith("note:")]
    assert f"exp(-t / {tc:.4g} s)" in note and "--preset fast" in note


def test_a_converging_run_gets_no_note():
    assert summary.slow_mode_note(3.375, 60.0) == [
        "slowest closed-loop time constant on the line (odin gains check): 3.375 s"]
    assert len(summary.slow_mode_note(937.6, 60.0)) == 2
    assert summary.slow_mode_note(None, 60.0) == []
    assert "unstable" in summary.slow_mode_note(-10.0, 60.0)[0]


def test_the_note_does_not_explain_a_failure_or_advise_what_is_used():
    """A failed run (the sampled loop diverged at Ts = 1.2 s) was told "on the line this is
    what these gains do, not a failure"; a run on the fast preset's gains was told to use
    the fast preset."""
    assert len(summary.slow_mode_note(937.6, 60.0, failed=True)) == 1
    (_, note) = summary.slow_mode_note(5.0, 10.0, fast_gains=True)
    assert note.endswith("(odin gains check also tests the circle)"), note
    (_, note) = summary.slow_mode_note(5.0, 10.0)
    assert note.endswith("`odin sim --preset fast` (K2 = 600 I) converges within 30 s"), note


def test_the_figure_title_says_it():
    s = params.paper()
    t = render.title(s, "preset paper", 937.6)
    assert t.splitlines()[1] == ("slowest closed-loop time constant 937.6 s: too slow to "
                                 "converge within 60 s (try --preset fast)")
    assert len(render.title(s, "preset paper").splitlines()) == 1
