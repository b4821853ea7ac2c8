"""odin.robustness: the bisection that finds where tracking is lost, and the majority rule
over seeds, on a stand-in for the closed loop whose boundary is known exactly (a departure
value is lost beyond a threshold), so no simulation runs there; and the design page's
robustness strip against the maps' published values (real runs)."""
import math

import pytest

from odin import robustness


@pytest.fixture
def threshold(monkeypatch):
    """evaluate() replaced by a loop that is lost exactly when the departure value v lies
    beyond the threshold (above for 'up', below for 'down'); make(v) returns v."""
    state = {}

    def fake_evaluate(v):
        lost = v > state["t"] if state["side"] == "up" else v < state["t"]
        return (2.0 if lost else 0.1), 0.01, lost, None
    monkeypatch.setattr(robustness, "evaluate", fake_evaluate)

    def set_(t, side):
        state.update(t=t, side=side)
        return lambda v: (lambda sd: v)
    return set_


def rows_of(grid, lost):
    return [(v, 0.0, 0.0, bool(lo), None) for v, lo in zip(grid, lost)]


def test_bisection_of_a_growing_departure(threshold):
    """Grid 1, 2, 4, 8 with the loop lost above 3: 4 geometric bisections of [2, 4] leave an
    interval of ratio 2^(1/16) whose upper end is returned."""
    make = threshold(3.0, "up")
    grid = (1.0, 2.0, 4.0, 8.0)
    b = robustness.boundary(rows_of(grid, [v > 3.0 for v in grid]), make, (0,), 4)
    assert 3.0 < b <= 3.0 * 2 ** (1 / 16)


def test_bisection_of_a_shrinking_limit_from_infinity(threshold):
    """Limits shrink along their grid (inf, 100, 50, ...). Lost below 70: geometric
    bisection of [50, 100], the lost end returned, within 2^(1/16) below 70. Lost below 120:
    the first finite value is already lost, so the search doubles from 100 (200 kept), then
    bisects [100, 200] three times."""
    make = threshold(70.0, "down")
    grid = robustness.TAU_R_MAX
    b = robustness.boundary(rows_of(grid, [v < 70.0 for v in grid]), make, (0,), 4)
    assert 70.0 * 2 ** (-1 / 16) <= b < 70.0
    make = threshold(120.0, "down")
    b = robustness.boundary(rows_of(grid, [v < 120.0 for v in grid]), make, (0,), 4)
    # doubling from 100: 200 kept -> lo = 200, then geometric in [100, 200]
    assert 120.0 * 2 ** (-1 / 8) <= b < 120.0


def test_bisection_from_zero_is_arithmetic(threshold):
    """The noise grid starts at 0 (no geometric mean): lost above 0.004 -> [0, 0.01] halved 4
    times, the upper end within 0.01/16 above the threshold."""
    make = threshold(0.004, "up")
    grid = robustness.SIGMAS
    b = robustness.boundary(rows_of(grid, [v > 0.004 for v in grid]), make, (0,), 4)
    assert 0.004 < b <= 0.004 + 0.01 / 16


def test_never_lost_and_lost_at_once(threshold):
    make = threshold(100.0, "up")
    assert robustness.boundary(rows_of((1.0, 2.0), [False, False]), make, (0,)) is None
    assert robustness.boundary(rows_of((1.0, 2.0), [True, True]), make, (0,)) == 1.0


def test_majority_over_seeds(monkeypatch):
    """Lost when more than half of the seeds are lost; the RMS values are medians."""
    outcomes = {0: (0.2, 0.01, False, None), 1: (5.0, 0.3, True, None), 2: (7.0, 0.4, True, None)}
    monkeypatch.setattr(robustness, "evaluate", lambda sd: outcomes[sd])
    pos, hdg, lost, _ = robustness._median_over_seeds(lambda sd: sd, (0, 1, 2))
    assert lost and pos == 5.0 and hdg == 0.3
    pos, hdg, lost, _ = robustness._median_over_seeds(lambda sd: sd, (0, 1))
    assert not lost and math.isclose(pos, 2.6)


# --- the robustness strip of the design page (real runs: 7 sampled-data runs, ~0.3 s) -----

STRIP_DEPARTURES = """
[sensors]
sigma_x = 0.1
sigma_y = 0.1
sigma_psi = 0.01
seed = 0
"""


def test_strip_reproduces_the_maps():
    """odin.robustness.strip on the fast preset gives the maps' published values at the same
    grid points (docs/robustness.md, computed by the maps' own sweep): 0.058 m at Ts = 0.05 s,
    0.24 m with a 2-kN surge limit, no cost from a 15-N m yaw limit, a damping error of -20 %
    lost (the map loses it below -13 %), and mass and inertia +20 % kept (never lost within
    +-30 %, 0.49 m at +30 %)."""
    from odin import params
    rows = {label: (pos, hdg, lost) for label, pos, hdg, lost in
            robustness.strip(params.fast())}
    assert list(rows) == [label for label, _ in robustness.STRIP]
    clean = rows["as set"][0]
    assert rows["Ts 0.05 s"][0] == pytest.approx(0.058, abs=5e-4)
    assert rows["tau_u limit 2000 N"][0] == pytest.approx(0.24, abs=5e-3)
    assert rows["tau_r limit 15 N m"][0] == pytest.approx(clean, rel=1e-3)
    assert rows["damping -20 %"][2] and not rows["mass, inertia +20 %"][2]
    assert clean < rows["mass, inertia +20 %"][0] < 0.49
    assert not any(rows[k][2] for k in rows if k != "damping -20 %")


def test_strip_rows_are_their_departures():
    """Each row is the run of its departure written out here as a scenario file's tables
    (the noise row; the sample-time row; the page's own sampled settings are kept)."""
    import tomllib
    from odin import params
    s = params.fast().replace(controller={"sample_time": 0.02, "substeps": 20})
    rows = robustness.strip(s)
    noisy = s.replace(**tomllib.loads(STRIP_DEPARTURES))
    assert rows[0][1] == robustness.evaluate(s)[0]
    assert rows[1][1] == robustness.evaluate(noisy)[0]
    assert rows[2][1] == robustness.evaluate(
        s.replace(controller={"sample_time": 0.05, "substeps": 50}))[0]


def test_strip_refuses_the_full_plant_and_stops_when_cancelled():
    from odin import params
    with pytest.raises(robustness.StripError, match="reduced plant"):
        robustness.strip(params.fast().replace(solver={"plant": "full"}))
    calls = []
    assert robustness.strip(params.fast(), cancelled=lambda: calls.append(1) or
                            len(calls) > 2) is None
    assert len(calls) == 3


def test_the_command_checks_out_before_any_work(tmp_path, capsys):
    """--out under a file was 'error: Not a directory' with exit 1, a file 'File exists',
    an empty path meant the current folder, and --replot created --out before failing. Each
    is now an input error naming the option, exit 2, and nothing is created."""
    from odin.commands import robustness as robustness_cmd
    f = tmp_path / "afile"
    f.write_text("")
    for out, says in ((f / "x", f"--out {f / 'x'}: {f} is a file, not a folder"),
                      (f, f"--out {f}: exists and is not a folder"),
                      ("", "argument --out: an empty path")):
        assert robustness_cmd.main(["--cost", "--out", str(out)]) == 2
        assert says in capsys.readouterr().err
    missing = tmp_path / "none"
    assert robustness_cmd.main(["--replot", "--out", str(missing)]) == 2
    assert f"--replot: no {missing / 'maps.json'}" in capsys.readouterr().err
    assert not missing.exists()
