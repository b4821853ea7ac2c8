"""Missions (odin.mission, odin/csrc/guidance.c): the LOS geometry against hand computations,
the conditions the reference model (9) needs on every mission's inputs, the reference reaching
every acceptance circle in order, the paper's line and circle as missions, the real vehicle on
the shipped lawnmower survey, the C guidance against the Python one, and bad input."""
import dataclasses
import math
import re
import subprocess
import sys

import numpy as np
import pytest

from odin import core, guidance_c, mission, params, sampled

S = params.fast()
V = S.vehicle
U6 = 10.0 * V.m / V.d_l        # the Section 6 surge speed tau_ud / d_l = 4.006 m/s


def cfg_for(m=None, s=S):
    m = m or mission.Mission(waypoints=((0.0, 0.0), (100.0, 0.0)))
    return mission.settings(s, m)


# --- LOS geometry, by hand ------------------------------------------------------------------

def test_los_on_an_east_leg_by_hand():
    """Leg (0, 0) -> (10, 0), reference at (5, 2), heading 0, u = 1, v = 0: pi_p = 0,
    y_e = 2, beta = 0, psi_los = -atan(2/Delta); Delta = 4 gives -0.463647609 rad."""
    cfg = dict(cfg_for(), lookahead=4.0, tau_rd_max=16.0, heading_gain=18.75)
    wps = ((0.0, 0.0), (10.0, 0.0))
    _, trd = mission.guidance([5.0, 2.0, 0.0, 1.0, 0.0, 0.0], 0, wps, cfg)
    e = -0.4636476090008061            # -atan(0.5)
    assert trd == pytest.approx(16.0 * math.tanh(18.75 * e / 16.0), abs=1e-14)
    assert trd < 0                     # left of the leg: turn right (clockwise), towards it


def test_los_on_a_diagonal_leg_with_crab_and_wrapping_by_hand():
    """Leg (0, 0) -> (10, 10), reference at (0, 2): pi_p = pi/4, y_e = 2 cos(pi/4) = sqrt 2;
    u = 1, v = -0.1: beta = atan(-0.1); psi_d = 6 pi + 0.3 (several turns): the error is
    wrapped. psi_los = pi/4 + atan(0.1) - atan(sqrt(2)/5)."""
    cfg = dict(cfg_for(), lookahead=5.0, tau_rd_max=16.0, heading_gain=10.0)
    wps = ((0.0, 0.0), (10.0, 10.0))
    psi_los = math.pi / 4 + math.atan(0.1) - math.atan(math.sqrt(2) / 5)
    psi_d = 6 * math.pi + 0.3
    _, trd = mission.guidance([0.0, 2.0, psi_d, 1.0, -0.1, 0.0], 0, wps, cfg)
    e = psi_los - 0.3                  # the same angle less whole turns
    assert trd == pytest.approx(16.0 * math.tanh(10.0 * e / 16.0), abs=1e-13)


def test_los_matches_fossens_reference_implementation():
    """Fossen's MSS toolbox (GNC/LOSchi.m, for his Handbook, 2nd ed., 2021) computes, for the
    leg from (xk, yk) to (xk1, yk1): pi_p = atan2(yk1 - yk, xk1 - xk),
    y_e = -(x - xk) sin(pi_p) + (y - yk) cos(pi_p), chi_d = pi_p - atan(y_e / Delta); the
    heading law subtracts the crab angle (GNC/ALOSpsi.m: psi_d = pi_h - beta - atan(Kp y_e)),
    here beta = asin(v / U) (= atan2(v, u) for u > 0). Written out again here, in that form,
    on random legs and states."""
    rng = np.random.default_rng(7)
    for _ in range(200):
        xk, yk, xk1, yk1, x, y = rng.uniform(-100, 100, 6)
        u, v = rng.uniform(0.1, 5), rng.uniform(-1, 1)
        Delta = rng.uniform(1, 50)
        pi_p = math.atan2(yk1 - yk, xk1 - xk)
        y_e = -(x - xk) * math.sin(pi_p) + (y - yk) * math.cos(pi_p)
        chi_d = pi_p - math.atan(y_e / Delta)
        psi_d = chi_d - math.asin(v / math.hypot(u, v))
        got, ye = mission.los_heading([x, y, 0.0, u, v, 0.0], (xk, yk), (xk1, yk1), Delta)
        assert ye == pytest.approx(y_e, abs=1e-12)
        assert mission.wrap(got - psi_d) == pytest.approx(0.0, abs=1e-12)


def test_leg_command_is_the_straight_line_surge_force():
    """On a straight line (9) settles at u = tau_ud / d_l: the command of a leg of speed U
    is d_l U."""
    m = mission.Mission(waypoints=((0.0, 0.0), (100.0, 0.0), (200.0, 0.0)), speeds=(3.0, 4.0))
    cfg = mission.settings(S, m)
    assert cfg["tau_ud_cmd"] == [V.d_l * 3.0, V.d_l * 4.0]


def test_c_step_equals_python_law():
    if not guidance_c.available():
        pytest.skip("no C compiler: the C guidance is not built")
    rng = np.random.default_rng(3)
    m = mission.lawnmower(length=200, width=100, spacing=20)
    cfg = mission.settings(S, m)
    worst = 0.0
    for _ in range(500):
        leg = int(rng.integers(0, len(m.waypoints)))     # the last index is the loiter
        z = list(rng.uniform(-50, 250, 2)) + [rng.uniform(-20, 20), rng.uniform(-1, 5),
                                              rng.uniform(-1, 1), rng.uniform(-1, 1)] + [0] * 3
        py = mission.guidance(z, leg, m.waypoints, cfg)
        c = guidance_c.step(S, m, cfg, z, leg)
        worst = max(worst, abs(py[0] - c[0]), abs(py[1] - c[1]))
    assert worst <= 1e-12


# --- the steady circle of (9), closed form --------------------------------------------------

def test_loiter_radius_inverts_to_the_papers_moment():
    """The paper's circle: tau_ud = 10 m, tau_rd = 1.33 J. Its radius R by the closed form;
    the loiter moment for R is 1.33 J again."""
    R = mission.circle_radius(V, 10 * V.m, 1.33 * V.J)
    r = 1.33 * V.J / V.d_r
    u = 10 * V.m * V.d_l / (V.d_l ** 2 + (V.m * r) ** 2)
    v = -V.m * u * r / V.d_l
    assert R == pytest.approx(math.hypot(u, v) / r, rel=1e-14)    # from the steady (u, v, r)
    assert mission.loiter_tau_rd(V, 10 * V.m, R) == pytest.approx(1.33 * V.J, rel=1e-12)


# --- the conditions on every mission's inputs -------------------------------------------------

MISSIONS = {
    "lawnmower": mission.lawnmower(length=200, width=100, spacing=20),
    "racetrack": mission.racetrack(length=80, radius=20, laps=1),
    "circle": mission.circle(radius=40, points=12),
}


def _transit():
    from odin import cli
    return mission.load_scenario(cli.scenario_path("transit"))[1]


MISSIONS["transit"] = _transit()


@pytest.fixture(scope="module", params=sorted(MISSIONS))
def planned(request):
    m = MISSIONS[request.param]
    return request.param, m, mission.plan(S, m)


def test_tau_ud_satisfies_10_and_its_derivatives_are_bounded(planned):
    """At every guidance sample: |tau_ud| >= ||tau_El^max|| + varpi0 (with the margin of the
    smallest command) and |tau_ud'|, |tau_ud''| within the bounds of the prefilter's impulse
    responses (derived independently in prefilter_bounds)."""
    name, m, p = planned
    n10 = math.hypot(*S.bounds.tau_El_max())
    tau, dtau, ddtau = p.ref[:, 6], p.ref[:, 7], p.ref[:, 8]
    lo, hi = min(p.settings["tau_ud_cmd"]), max(p.settings["tau_ud_cmd"])
    assert tau.min() >= lo - 1e-9 and tau.max() <= hi + 1e-9
    assert tau.min() > n10                       # (10), varpi0 = lo - n10 > 0
    # RK4's own error is 1e-11 relative; a single step reaches the bound (it is sharp)
    assert np.abs(dtau).max() <= p.bounds["dtau_ud_max"] * (1 + 1e-9) + 1e-9
    assert np.abs(ddtau).max() <= p.bounds["ddtau_ud_max"] * (1 + 1e-9) + 1e-9
    if name == "transit":   # a speed change: the derivatives are not zero, the bound is near
        assert np.abs(dtau).max() > 0.999 * p.bounds["dtau_ud_max"]
        assert np.abs(ddtau).max() > 0.999 * p.bounds["ddtau_ud_max"]


def test_tau_rd_within_its_bound(planned):
    _, m, p = planned
    assert np.abs(p.tau_rd).max() < p.settings["tau_rd_max"]


def test_reference_reaches_every_acceptance_circle_in_order(planned):
    """From the reference's positions alone: the first sample inside waypoint i's circle
    after waypoint i-1's is the recorded switch time, for every waypoint in order."""
    _, m, p = planned
    Ra = p.settings["acceptance_radius"]
    k_prev = 0
    for i, w in enumerate(m.waypoints[1:]):
        d = np.hypot(p.ref[k_prev:, 0] - w[0], p.ref[k_prev:, 1] - w[1])
        inside = np.nonzero(d <= Ra)[0]
        assert len(inside), f"waypoint {i + 1} never reached"
        k_prev += inside[0]
        assert p.t[k_prev] == pytest.approx(p.t_reach[i], abs=1e-9)
    assert len(p.t_reach) == len(m.waypoints) - 1


def test_python_and_c_guidance_agree():
    if not guidance_c.available():
        pytest.skip("no C compiler: the C guidance is not built")
    m = MISSIONS["transit"]
    pc = mission.plan(S, m, engine="c")
    pp = mission.plan(S, m, engine="python")
    assert pc.engine == "c" and pp.engine == "python"
    assert pc.t_reach == pp.t_reach and np.array_equal(pc.leg, pp.leg)
    assert np.abs(pc.ref - pp.ref).max() <= 1e-9
    assert np.abs(pc.tau_rd - pp.tau_rd).max() <= 1e-9


def test_guidance_c_compiles_with_the_strict_flags(tmp_path):
    from odin import loader
    cc = loader.find_compiler()
    if cc is None:
        pytest.skip("no C compiler")
    out = subprocess.run([cc, *guidance_c.STRICT[:5], "-c", str(guidance_c.CSRC), "-o",
                          str(tmp_path / "g.o")], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "malloc" not in guidance_c.CSRC.read_text()


# --- the paper's line and circle as missions ----------------------------------------------------

def test_straight_two_waypoint_mission_is_the_papers_line():
    """(0, 0) -> (300, 0) at the Section 6 speed: tau_rd = 0 exactly, psi_d = 0, and x_d(t)
    the closed form of (9) from rest, u = U (1 - e^(-d_l t/m)),
    x = U (t - m/d_l (1 - e^(-d_l t/m)))."""
    m = mission.Mission(waypoints=((0.0, 0.0), (300.0, 0.0)), speed=U6, loiter_time=1.0)
    p = mission.plan(params.paper(), m)
    line = p.leg == 0
    assert np.all(p.tau_rd[line] == 0.0)
    on = p.ref[:len(line)][line]
    assert np.all(on[:, 2] == 0.0) and np.all(on[:, 1] == 0.0)
    t = p.t[:len(line)][line]
    a = V.d_l / V.m
    x = U6 * (t - (1 - np.exp(-a * t)) / a)
    assert np.abs(p.ref[:len(line)][line, 0] - x).max() < 1e-8
    assert p.settings["tau_ud_cmd"] == [pytest.approx(10 * V.m)]


def test_loiter_reproduces_the_papers_circle():
    """A mission whose loiter radius is the paper's circle's: the loiter moment is 1.33 J,
    and the reference ends on a circle (fitted by least squares to its last 30 s) of that
    radius about the recorded centre."""
    R = mission.circle_radius(V, 10 * V.m, 1.33 * V.J)
    m = mission.Mission(waypoints=((0.0, 0.0), (60.0, 0.0)), speed=U6, loiter_radius=R,
                        loiter_time=60.0)
    p = mission.plan(params.paper(), m)
    assert p.settings["loiter_tau_rd"] == pytest.approx(1.33 * V.J, rel=1e-12)
    late = p.t >= p.t[-1] - 30
    x, y = p.ref[late, 0], p.ref[late, 1]
    A = np.column_stack([2 * x, 2 * y, np.ones_like(x)])
    (cx, cy, c), *_ = np.linalg.lstsq(A, x ** 2 + y ** 2, rcond=None)
    assert math.sqrt(c + cx ** 2 + cy ** 2) == pytest.approx(R, abs=1e-6)
    assert (cx, cy) == pytest.approx(p.loiter_centre, abs=1e-6)


# --- the reference in the loops -----------------------------------------------------------------

def test_sampled_loop_reference_is_the_plans():
    """The sampled controller integrates (9) by the RK4 the plan uses: its reference states at
    the samples equal the plan's to rounding; the continuous loop's agree to its tolerance."""
    m = mission.Mission(waypoints=((0.0, 0.0), (60.0, 0.0), (60.0, 40.0)), loiter_time=5.0)
    s = S.replace(controller={"sample_time": 0.01, "substeps": 2}, solver={"dt": 0.01})
    s2, p = mission.apply(s, m)
    r = sampled.run(s2)
    assert r.t[-1] == pytest.approx(p.t[-1])
    names = ("x_d", "y_d", "psi_d", "u_d", "v_d", "r_d", "tau_ud", "dtau_ud", "ddtau_ud")
    got = np.column_stack([r.state(n) for n in names])
    assert np.abs(got - p.ref).max() < 1e-9
    s3, p3 = mission.apply(S, m)
    r3 = core.simulate(s3)
    k = np.searchsorted(r3.t, p3.t - 1e-12)
    assert np.abs(r3.state("x_d")[k] - p3.ref[:, 0]).max() < 1e-7


@pytest.mark.slow
def test_real_vehicle_tracks_the_shipped_lawnmower_survey(tmp_path):
    """The shipped survey (fast preset, output feedback, Ts = 10 ms, noise 0.1 m / 0.01 rad,
    limits 2500 N / 30 N m): after the first leg the tracking error ||X1e|| stays below
    0.1 m (measured 0.040 m; the noise alone gives about 0.02 m), and the real vehicle enters
    every acceptance circle too."""
    from odin import cli
    base, m = mission.load_scenario(cli.scenario_path("survey"))
    s, p = mission.apply(base, m)
    r = sampled.run(s)
    rep = mission.report(r, p)
    assert rep["summary"]["tracking_error_max_after_first_leg_m"] < 0.1
    assert rep["summary"]["waypoints_reached_by_vehicle"] == len(p.waypoints) - 1


# --- bad input ---------------------------------------------------------------------------------

@pytest.mark.parametrize("kw, pattern", [
    (dict(waypoints=((0.0, 0.0),)), r"at least two waypoints.*got 1"),
    (dict(waypoints=((0.0, 0.0), (0.0, 0.0))), r"waypoint 1 \(0, 0\) repeats waypoint 0"),
    (dict(waypoints=((0.0, 0.0), (math.nan, 1.0))), r"waypoint 1 must be two finite"),
    (dict(waypoints=((0.0, 0.0), (100.0, 0.0)), speeds=(0.5,)),
     r"leg 0 .* speed 0.5 m/s needs tau_ud = d_l U = 234 N, which breaks condition \(10\)"),
    (dict(waypoints=((0.0, 0.0), (100.0, 0.0)), speeds=(2.0,)),
     r"leg 0 .* speed 2 m/s .* breaks condition \(47\).*1157"),
    (dict(waypoints=((0.0, 0.0), (100.0, 0.0), (100.0, 12.0), (0.0, 12.0))),
     r"leg 1 \(waypoint 1 to 2\) is 12 m long, shorter than the 14.7\d* m"),
    (dict(waypoints=((0.0, 0.0), (100.0, 0.0), (0.0, 1.0))), r"waypoint 1 .* turns the path"),
    (dict(waypoints=((0.0, 0.0), (100.0, 0.0)), loiter_radius=3.0),
     r"loiter_radius 3 m is below the turn radius R_min = 7.3"),
    (dict(waypoints=((0.0, 0.0), (100.0, 0.0)), acceptance_radius=-1.0),
     r"acceptance_radius must be a positive"),
    (dict(waypoints=((0.0, 0.0), (100.0, 0.0)), guidance_period=0.0),
     r"guidance_period must be a positive"),
])
def test_bad_missions_name_the_waypoint_and_numbers(kw, pattern):
    with pytest.raises(mission.MissionError, match=pattern):
        mission.plan(S, mission.Mission(**kw))


def test_guidance_period_must_be_the_sample_time_in_the_sampled_loop():
    s = S.replace(controller={"sample_time": 0.01})
    m = mission.Mission(waypoints=((0.0, 0.0), (100.0, 0.0)), guidance_period=0.05)
    with pytest.raises(mission.MissionError, match=r"guidance_period = 0.05 s differs from "
                                                   r"controller.sample_time = 0.01 s"):
        mission.plan(s, m)
    assert mission.settings(s, dataclasses.replace(m, guidance_period=None))[
        "guidance_period"] == 0.01


@pytest.mark.parametrize("table, pattern", [
    ({"waypoints": [[0, 0], [100, 0]], "speeed": 3}, r"unknown key 'speeed'"),
    ({"pattern": {"type": "lawnmower", "spacng": 20}}, r"lawnmower: unknown parameter 'spacng'"),
    ({"pattern": {"type": "zigzag"}}, r"pattern type 'zigzag' is not one of"),
    ({"pattern": {"type": "lawnmower", "spacing": -5}}, r"spacing must be a positive.*-5"),
    ({"waypoints": [[0, 0], [100, "a"]]}, r"waypoint 1 y \(m\) must be a number"),
    ({}, r"no waypoints and no pattern"),
])
def test_bad_tables(table, pattern):
    with pytest.raises(mission.MissionError, match=pattern):
        mission.from_table(table)


def test_csv_mission(tmp_path):
    f = tmp_path / "m.csv"
    f.write_text("x,y,speed\n0,0,4\n100,0,3.5\n100,60,\n")
    m = mission.load(f)
    assert m.waypoints == ((0.0, 0.0), (100.0, 0.0), (100.0, 60.0)) and m.speeds == (4.0, 3.5)
    f.write_text("x,y\n0,0\n")
    with pytest.raises(mission.MissionError, match="at least two"):
        mission.plan(S, mission.load(f))
    f.write_text("x,y,speed\n0,0,4\n100,0,4\n")
    with pytest.raises(mission.MissionError, match="last waypoint has a speed"):
        mission.load(f)


def test_cli_bad_mission_file_is_one_line_exit_2(tmp_path):
    f = tmp_path / "m.toml"
    f.write_text("waypoints = [[0.0, 0.0], [100.0, 0.0]]\nspeeds = [1.0]\n")
    p = subprocess.run([sys.executable, "-m", "odin.sim", "--preset", "fast", "--mission",
                        str(f), "--no-plot", "--out", str(tmp_path / "o")],
                       capture_output=True, text=True)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "leg 0" in lines[0] and "condition (47)" in lines[0]


def test_cli_mission_run_writes_its_results(tmp_path):
    f = tmp_path / "m.csv"
    f.write_text("x,y\n0,0\n60,0\n60,40\n")
    out = tmp_path / "o"
    p = subprocess.run([sys.executable, "-m", "odin.sim", "--preset", "fast", "--mission",
                        str(f), "--no-plot", "--out", str(out)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "mission: 3 waypoints, 2 legs" in p.stdout
    import json
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["mission"]["summary"]["legs"] == 2
    assert (out / "mission_legs.csv").read_text().count("\n") == 3
    assert "cross_track" in (out / "mission_track.csv").read_text().splitlines()[0]
    # the tau_rd schedule is in mission_reference.csv, exactly (the metadata points to it)
    ref = np.genfromtxt(out / "mission_reference.csv", delimiter=",", names=True)
    steps = meta["scenario"]["reference"]["tau_rd_steps"]
    assert steps["file"] == "mission_reference.csv" and steps["steps"] == len(ref) - 1
    assert np.all(np.abs(ref["tau_rd"][:-1]) < meta["mission"]["settings"]["tau_rd_max"])


# --- the controller FMU with the mission as parameters ------------------------------------------

@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    pytest.importorskip("fmpy", reason="the FMU tests need FMPy (pip install -e '.[fmi]')")
    from odin import fmu, loader
    if loader.find_compiler() is None:
        pytest.skip("no C compiler: the FMUs cannot be built")
    return fmu.build(tmp_path_factory.mktemp("fmu"))


FMU_MISSION = mission.Mission(waypoints=((0.0, 0.0), (60.0, 0.0), (60.0, 40.0), (0.0, 40.0)),
                              loiter_time=10.0)
FMU_S = params.paper().replace(controller={"sample_time": 0.05, "substeps": 5})


def test_fmu_reference_flies_the_mission_as_the_python_guidance(fmus):
    """The controller FMU alone (its reference does not depend on the measurement): with the
    mission as parameters, its reference outputs x_d, y_d, psi_d at every sample equal the
    Python plan's to 1e-9 (the same guidance, the same RK4)."""
    from odin import fmu
    reals, ints, bools = mission.fmu_parameters(FMU_S, FMU_MISSION)
    p = mission.plan(FMU_S, FMU_MISSION)
    C, cv = fmu._fmpy_slave(fmus[0], "controller")
    try:
        C.setupExperiment(startTime=0.0)
        C.enterInitializationMode()
        for n, v in reals.items():
            C.setReal([cv[n]], [v])
        for n, v in ints.items():
            C.setInteger([cv[n]], [v])
        for n, v in bools.items():
            C.setBoolean([cv[n]], [v])
        C.setReal([cv["x"], cv["y"], cv["psi"]], [-5.0, 5.0, 0.5])
        C.exitInitializationMode()
        got = [C.getReal([cv["x_d"], cv["y_d"], cv["psi_d"]])]
        Ts = FMU_S.controller.sample_time
        for k in range(len(p.t) - 1):
            C.doStep(currentCommunicationPoint=k * Ts, communicationStepSize=Ts)
            got.append(C.getReal([cv["x_d"], cv["y_d"], cv["psi_d"]]))
    finally:
        C.terminate()
        C.freeInstance()
    got = np.array(got)
    # after k steps the outputs hold the reference at t_k (k = 0: the initial one)
    assert np.abs(got - p.ref[:, :3]).max() < 1e-9
    assert np.ptp(got[:, 1]) > 30     # it flew the legs


def test_fmu_cosimulation_with_the_mission_matches_the_sampled_loop(fmus):
    """FMPy co-simulation of the two FMUs, the mission as parameters, against odin.sampled
    on the scenario odin.mission.apply makes (CVODES plant against the plant FMU's RK4: the
    project's co-simulation tolerance 1e-6)."""
    from odin import fmu
    reals, ints, bools = mission.fmu_parameters(FMU_S, FMU_MISSION)
    s2, p = mission.apply(FMU_S.replace(solver={"dt": 0.05, "rtol": 1e-12, "atol": 1e-12}),
                          FMU_MISSION)
    r = sampled.simulate(s2)
    ints = dict(ints)
    substeps = ints.pop("substeps")
    t, X, U = fmu.run_fmpy(fmus[0], fmus[1], 0.05, float(p.t[-1]), substeps=substeps,
                           real=reals, integer=ints, boolean=bools)
    X = np.array(X)
    assert np.max(np.abs(X - r.x[:, :6]) / np.maximum(1.0, np.abs(r.x[:, :6]))) < 1e-6
    assert np.ptp(X[:, 1]) > 30


def test_fmu_refuses_a_leg_speed_breaking_10(fmus, capsys):
    from fmpy.fmi1 import FMICallException
    from odin import fmu
    reals, ints, bools = mission.fmu_parameters(FMU_S, FMU_MISSION)
    reals["leg_speed_1"] = 0.5      # d_l 0.5 = 234 N < ||tau_El^max|| = 318.75 N
    C, cv = fmu._fmpy_slave(fmus[0], "controller")
    try:
        C.setupExperiment(startTime=0.0)
        C.enterInitializationMode()
        for n, v in reals.items():
            C.setReal([cv[n]], [v])
        C.setInteger([cv["n_waypoints"]], [ints["n_waypoints"]])
        C.setBoolean([cv["mission_internal"]], [True])
        with pytest.raises(FMICallException):
            C.exitInitializationMode()
    finally:
        C.freeInstance()


@pytest.mark.slow
def test_montecarlo_and_gains_check_fly_a_scenario_files_mission(tmp_path):
    """Every command that reads --scenario applies its [mission] (odin.cli.scenario): a
    two-run Monte Carlo on the shipped transit converges, and gains check reads the mission's
    tau_rd schedule (its r_d^max)."""
    p = subprocess.run([sys.executable, "-m", "odin", "montecarlo", "--scenario", "transit",
                        "-n", "2", "--no-plot", "--out", str(tmp_path / "mc")],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    rows = (tmp_path / "mc" / "summary.csv").read_text().splitlines()
    assert len(rows) == 3 and all(",True," in r for r in rows[1:]), rows
    g = subprocess.run([sys.executable, "-m", "odin", "gains", "check", "--scenario", "transit",
                        "--out", str(tmp_path / "g")], capture_output=True, text=True)
    assert g.returncode == 0, g.stderr
    from odin import cli
    _, plan = mission.apply(*mission.load_scenario(cli.scenario_path("transit")))
    # r_d^max below (10) from the largest |tau_rd| the mission's schedule holds
    assert f"r_d^max = {np.abs(plan.tau_rd).max() / V.d_r:.6g} rad/s" in g.stdout


@pytest.mark.parametrize("reference", [{"tau_rd_steps": ((0.0, 0.0),)},      # a straight line
                                       {"tau_ud0": 6000.0}])                 # 12.8 m/s
def test_the_fmus_mission_starts_for_a_reference_that_cannot_fly_the_placeholder_leg(reference):
    """odin fmu on a scenario with no mission refused it with errors about a mission nobody
    gave (tau_rd_max not given; loiter_radius below the turn radius): the mission parameters'
    starts are then those of the paper's reference on the same vehicle."""
    s = params.paper().replace(reference=reference)
    leg = mission.Mission(waypoints=((0.0, 0.0), (100.0, 0.0)))
    with pytest.raises(mission.MissionError):
        mission.settings(s, leg)
    got = mission.fmu_variables(s)
    assert got == mission.fmu_variables(s.replace(reference=params.paper().reference))
    starts = {n: v for n, _, v, _, _ in got}
    assert starts["mission_internal"] is False
    cfg = mission.settings(params.paper(), leg)
    assert (starts["guidance_tau_rd_max"], starts["loiter_tau_rd"], starts["leg_speed_0"]) == (
        cfg["tau_rd_max"], cfg["loiter_tau_rd"], cfg["speeds"][0])


def test_the_fmus_mission_starts_follow_a_reference_that_can_fly_the_leg():
    s = params.paper().replace(reference={"tau_ud0": 1500.0})
    cfg = mission.settings(s, mission.Mission(waypoints=((0.0, 0.0), (100.0, 0.0))))
    starts = {n: v for n, _, v, _, _ in mission.fmu_variables(s)}
    assert starts["leg_speed_0"] == cfg["speeds"][0] != mission.settings(
        params.paper(), mission.Mission(waypoints=((0.0, 0.0), (100.0, 0.0))))["speeds"][0]


@pytest.mark.parametrize("tg, engine", [(1e7, "auto"), (1e10, "auto"), (1e10, "python")])
def test_a_guidance_period_whose_rk4_work_is_beyond_the_cap_is_refused(tg, engine):
    """guidance_period = 1e7 s asked for ceil(1e7 / 0.005) = 2e9 RK4 sub-steps a sample and
    hung; 1e10 s overflowed the C guidance's int ('refused its input (waypoints 3 ...')."""
    W = ((0.0, 0.0), (200.0, 0.0), (200.0, 200.0))
    nsub = math.ceil(tg / mission.RK4_H_CONTINUOUS)
    with pytest.raises(mission.MissionError, match=re.escape(
            f"mission: guidance_period = {tg:g} s takes {nsub:.4g} RK4 sub-steps of at most "
            "0.005 s a guidance sample")) as e:
        mission.apply(params.fast(), mission.Mission(waypoints=W, guidance_period=tg),
                      engine=engine)
    assert "more than 1e+07; use a shorter guidance_period" in str(e.value)


def test_a_tiny_guidance_period_prints_its_sample_count_short():
    W = ((0.0, 0.0), (200.0, 0.0))
    with pytest.raises(mission.MissionError, match=r"mission: up to 2e302 guidance samples \(") as e:
        mission.apply(params.fast(), mission.Mission(waypoints=W, guidance_period=1e-300))
    import re      # the count in three digits, not the 303 of the integer
    assert not re.search(r"[0-9]{20}", str(e.value)), str(e.value)


def test_a_plan_check_names_the_file_that_set_the_mission(tmp_path, capsys):
    """'error: mission: acceptance_radius must be ...' did not say which file; a leg of 1e-10
    m was 'a leg of length 0'."""
    from odin import cli
    f = tmp_path / "s.toml"
    f.write_text('preset = "fast"\n[mission]\nwaypoints = [[0.0, 0.0], [100.0, 0.0]]\n'
                 'acceptance_radius = 0.0\n')
    assert cli.main(["sim", "--scenario", str(f), "--no-plot", "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err == (f"error: {f}: [mission] acceptance_radius must be a "
                                       "positive finite number at most 1e15: got 0\n")
    m = tmp_path / "m.toml"
    m.write_text("waypoints = [[0.0, 0.0], [1e-10, 0.0]]\n")
    assert cli.main(["sim", "--mission", str(m), "--no-plot", "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err == (f"error: --mission {m}: waypoint 1 (1e-10, 0) repeats "
                                       "waypoint 0: a leg of length 1e-10 m, below 1e-9 m\n")
