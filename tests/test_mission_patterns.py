"""The survey patterns' geometry (odin.mission.lawnmower, racetrack, circle), by hand: a
lawnmower of a length x width box with line spacing s has its lines at y = 0, s, 2s, ... up to
the width and, when the width is not a multiple of s, one more on the box's far edge y = width;
no waypoint leaves the box, in the pattern's own frame (x0, y0, heading) too; a spacing wider
than the box is refused by name with its numbers (exit 2 from the CLI). And every pattern
parameter's default is the one docs/missions.md states."""
import inspect
import math
import pathlib
import re
import subprocess
import sys

import pytest

from odin import mission, params

S = params.fast()
DOCS = pathlib.Path(__file__).resolve().parent.parent / "docs" / "missions.md"


def _box_frame(m, x0=0.0, y0=0.0, heading=0.0):
    """The waypoints of m in the box's frame: shifted by -(x0, y0), rotated by -heading."""
    c, s = math.cos(heading), math.sin(heading)
    return [(c * (x - x0) + s * (y - y0), -s * (x - x0) + c * (y - y0)) for x, y in m.waypoints]


# (length, width, spacing, the lines' y by hand)
CASES = [
    # a multiple: 100 / 20 = 5 spacings, 6 lines, the last on the edge (the shipped survey)
    (200.0, 100.0, 20.0, [0.0, 20.0, 40.0, 60.0, 80.0, 100.0]),
    # not a multiple: 105 = 5 x 20 + 5, lines to 100 and one more on the edge at 105
    (200.0, 105.0, 20.0, [0.0, 20.0, 40.0, 60.0, 80.0, 100.0, 105.0]),
    # not a multiple: 100 = 3 x 30 + 10, lines to 90 and the edge at 100
    (150.0, 100.0, 30.0, [0.0, 30.0, 60.0, 90.0, 100.0]),
    # spacing = width: the two edges
    (80.0, 50.0, 50.0, [0.0, 50.0]),
    # a multiple that is one only up to rounding (0.3 / 0.1 = 2.9999999999999996 in floats):
    # four lines, the last exactly on the edge, no sliver of a cross leg
    (1.0, 0.3, 0.1, [0.0, 0.1, 0.2, 0.3]),
]


@pytest.mark.parametrize("length, width, spacing, lines", CASES)
def test_lawnmower_lines_cover_the_box_and_stay_in_it(length, width, spacing, lines):
    m = mission.lawnmower(length=length, width=width, spacing=spacing)
    wp = m.waypoints
    assert len(wp) == 2 * len(lines)
    for j, y in enumerate(lines):
        a, b = wp[2 * j], wp[2 * j + 1]
        # line j along the length at y, out (0 -> length) on even lines, back on odd ones
        xs = (0.0, length) if j % 2 == 0 else (length, 0.0)
        assert (a[0], b[0]) == pytest.approx(xs, abs=1e-12)
        assert a[1] == pytest.approx(y, abs=1e-12) and b[1] == pytest.approx(y, abs=1e-12)
    assert wp[-1][1] == width                            # the last line on the far edge
    for x, y in wp:                                      # no waypoint outside the box
        assert 0.0 <= x <= length and 0.0 <= y <= width
    for j in range(len(lines) - 1):                      # cross legs along x = const, <= s
        assert wp[2 * j + 1][0] == wp[2 * j + 2][0]
        assert 0.0 < wp[2 * j + 2][1] - wp[2 * j + 1][1] <= spacing * (1 + 1e-12)


def test_lawnmower_in_a_rotated_shifted_frame_stays_in_its_box():
    """Corner (50, -20), heading 0.7 rad, 200 x 105 at 20 m: in the box's own frame the lines
    are at 0, 20, ..., 100, 105 and every waypoint is inside [0, 200] x [0, 105]."""
    x0, y0, h = 50.0, -20.0, 0.7
    m = mission.lawnmower(x0=x0, y0=y0, length=200.0, width=105.0, spacing=20.0, heading=h)
    local = _box_frame(m, x0, y0, h)
    assert sorted({round(y, 9) for _, y in local}) == [0.0, 20.0, 40.0, 60.0, 80.0, 100.0,
                                                       105.0]
    for x, y in local:
        assert -1e-9 <= x <= 200.0 + 1e-9 and -1e-9 <= y <= 105.0 + 1e-9
    # the first waypoint is the corner; the first line runs along the heading
    assert m.waypoints[0] == pytest.approx((x0, y0), abs=1e-12)
    assert m.waypoints[1] == pytest.approx((x0 + 200 * math.cos(h), y0 + 200 * math.sin(h)),
                                           abs=1e-9)


@pytest.mark.parametrize("width, spacing, shown", [
    (100.0, 1000.0, "got spacing 1000 m > width 100 m"),
    (100.0, 100.5, "got spacing 100.5 m > width 100 m"),
    (100.0, 100.0000001, "got spacing 100.0000001 m > width 100 m"),   # not shown as 100
])
def test_lawnmower_spacing_wider_than_the_box_is_refused(width, spacing, shown):
    with pytest.raises(mission.MissionError,
                       match=r"^pattern lawnmower: spacing must be at most width .*"
                             + re.escape(shown) + "$"):
        mission.lawnmower(width=width, spacing=spacing)


def test_cli_lawnmower_spacing_wider_than_the_box_is_one_line_exit_2(tmp_path):
    """The report's case: spacing 1000 m on a 100-m box flew (200, 0) -> (200, 1000), exit 0."""
    f = tmp_path / "lm.toml"
    f.write_text('[pattern]\ntype="lawnmower"\nlength=200.0\nwidth=100.0\nspacing=1000.0\n')
    p = subprocess.run([sys.executable, "-m", "odin.cli", "sim", "--preset", "fast",
                        "--mission", str(f), "--no-plot", "--out", str(tmp_path / "o")],
                       capture_output=True, text=True)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert "spacing must be at most width" in lines[0] and "1000 m > width 100 m" in lines[0]
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_lawnmower_short_last_cross_leg_is_refused_by_the_leg_conditions():
    """200 x 105 at 20 m: the last cross leg is 105 - 100 = 5 m, which the reference cannot
    fly (not more than 2 R_a = 10 m): refused naming that leg, 11 (waypoint 11 to 12)."""
    m = mission.lawnmower(length=200.0, width=105.0, spacing=20.0)
    with pytest.raises(mission.MissionError, match=r"leg 11 \(waypoint 11 to 12\) is 5 m long"):
        mission.plan(S, m)


def test_lawnmower_not_a_multiple_flies_to_the_far_edge():
    """60 x 55 at 20 m: lines at 0, 20, 40 and 55 (the last cross leg 15 m, above the 14.7 m
    of two 90-degree turns at R_min = 7.37 m); the reference reaches all 8 waypoints, the
    last at (0, 55) on the far edge."""
    m = mission.lawnmower(length=60.0, width=55.0, spacing=20.0)
    assert m.waypoints[-2:] == ((60.0, 55.0), (0.0, 55.0))
    p = mission.plan(S, m)
    assert len(p.t_reach) == len(m.waypoints) - 1 == 7


# --- the documented defaults -------------------------------------------------------------------

def _doc_defaults():
    """pattern -> {parameter: its default as the page's pattern table gives it}: each
    parameter is written `name` (DEFAULT UNIT...), DEFAULT a number or a multiple of π."""
    text = DOCS.read_text()
    out = {}
    for row in re.finditer(r"(?m)^\| `(lawnmower|racetrack|circle)` \| (.*?) \|", text):
        out[row.group(1)] = {
            name: eval(value.replace("−", "-").replace("π", "math.pi"), {"math": math})
            for name, value in re.findall(r"`(\w+)` \(([−\d.π/]+)[ );:,]", row.group(2))}
    return out


def test_every_pattern_parameter_default_is_documented():
    docs = _doc_defaults()
    assert sorted(docs) == sorted(mission.PATTERNS)
    for kind, fn in mission.PATTERNS.items():
        for name, p in inspect.signature(fn).parameters.items():
            if name == "mission":
                continue
            assert name in docs[kind], f"docs/missions.md: {kind} {name} has no default"
            assert docs[kind][name] == pytest.approx(p.default, rel=1e-12), (kind, name)


def test_the_patterns_alone_fly_the_documented_defaults():
    """By hand from the documented defaults: a lawnmower alone is 200 x 100 m at 20 m
    (6 lines, 12 waypoints), a racetrack 100-m straights 40 m apart (radius 20), a circle of
    radius 30 m about the origin starting south of it with 12 legs."""
    lm = mission.from_table({"pattern": {"type": "lawnmower"}})
    assert lm.waypoints[:2] == ((0.0, 0.0), (200.0, 0.0)) and lm.waypoints[-1] == (0.0, 100.0)
    assert len(lm.waypoints) == 12
    rt = mission.from_table({"pattern": {"type": "racetrack"}})
    xs, ys = zip(*rt.waypoints)
    assert (min(xs), max(xs), min(ys), max(ys)) == pytest.approx((-20, 120, 0, 40), abs=1e-9)
    assert len(rt.waypoints) == 1 + 2 * 4 + 2
    c = mission.from_table({"pattern": {"type": "circle"}})
    assert len(c.waypoints) == 13 and c.waypoints[0] == pytest.approx((0.0, -30.0), abs=1e-12)
    assert all(math.hypot(x, y) == pytest.approx(30.0) for x, y in c.waypoints)
