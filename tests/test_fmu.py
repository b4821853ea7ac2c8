"""FMI 2.0 co-simulation FMUs (odin.fmu): valid for FMPy, co-simulated by FMPy and by OSP's
libcosim they reproduce odin.sampled (CasADi step, CVODES plant: a different implementation
of the same sampled-data loop), bad use is an fmi2Error with a message, and the FMU state can
be saved and restored."""
import json
import math
import re
import zipfile
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from conftest import extra_reason   # noqa: E402

pytest.importorskip("fmpy", reason=extra_reason("fmi", "fmpy"))
import fmpy   # noqa: E402
from fmpy.fmi1 import FMICallException   # noqa: E402
from fmpy.validation import validate_fmu   # noqa: E402

from odin import fmu, loader, params, sampled   # noqa: E402

TS = 0.05
T_FINAL = 20.0           # through the tau_rd switch at 12 s
RTOL_COSIM = 1e-6        # the agreement target, relative (scale max(1, |x|))


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    d = tmp_path_factory.mktemp("fmu")
    return fmu.build(d)


def _python(delay=0, **solver):
    s = params.paper(t_final=T_FINAL, dt=TS, rtol=1e-12, atol=1e-12, **solver)
    # the API's default substeps: the FMU's start value is the same (no setting on either side)
    return sampled.simulate(s.replace(controller={"sample_time": TS, "delay": delay}))


def _rel(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b)))


def test_validate_reports_nothing(fmus):
    for f in fmus:
        assert validate_fmu(str(f)) == [], f


def test_model_description_units_and_descriptions_from_the_manifest(fmus):
    elements = dict(loader.manifest()["elements"])
    # a mission's parameters are described by odin.mission (not derived quantities)
    from odin import mission
    elements.update({n: [u, d] for n, _, _, u, d in mission.fmu_variables(params.paper())})
    for f in fmus:
        with zipfile.ZipFile(f) as z:
            root = ET.fromstring(z.read("modelDescription.xml"))
            names = set(z.namelist())
        assert any(n.startswith("binaries/linux64/") for n in names)
        assert not any(n.endswith(".py") for n in names)   # no Python inside
        for sv in root.iter("ScalarVariable"):
            unit, meaning = elements[sv.get("name")]
            assert sv.get("description") == meaning
            real = sv.find("Real")
            if real is not None:
                assert real.get("unit") == unit, sv.get("name")
    ctl = ET.fromstring(zipfile.ZipFile(fmus[0]).read("modelDescription.xml"))
    start = {sv.get("name"): sv.find("Real").get("start") for sv in ctl.iter("ScalarVariable")
             if sv.find("Real") is not None and sv.get("causality") == "parameter"}
    s6 = params.paper().named_values()
    assert float(start["k21"]) == s6["k21"] == 1.0 and float(start["d_l"]) == 468.0


def test_fmpy_cosimulation_matches_sampled_simulation(fmus):
    t, X, U = fmu.run_fmpy(*fmus, TS, T_FINAL)
    r = _python()
    np.testing.assert_allclose(t, r.t, atol=1e-12)
    assert _rel(X, r.x[:, :6]) < RTOL_COSIM
    assert _rel(np.array(U)[:-1], r.tau_held[:-1]) < RTOL_COSIM
    assert np.ptp(np.array(X)[:, 0]) > 20   # it moved


def test_fmpy_external_reference_inputs(fmus):
    """reference_internal off: the master feeds tau_ud_cmd and tau_rd; same loop."""
    J = params.paper().vehicle.J
    t, X, _ = fmu.run_fmpy(*fmus, TS, 14.0,
                           reference=lambda tk: (1875.0, 1.33 * J if tk >= 12.0 - 1e-9 else 0.0))
    s = params.paper(t_final=14.0, dt=TS, rtol=1e-12, atol=1e-12)
    r = sampled.simulate(s.replace(controller={"sample_time": TS}))
    assert _rel(X, r.x[:, :6]) < RTOL_COSIM


def test_osp_cosimulation_matches_sampled_simulation_with_one_period_delay(fmus, tmp_path):
    """libcosim's fixed-step algorithm steps both FMUs at once and then passes values on:
    the plant gets each control one period late, which odin.sampled's delay = 1 models. The
    undelayed loop differs measurably, so the comparison can tell the two apart."""
    pytest.importorskip("libcosimpy", reason=extra_reason("fmi", "libcosimpy"))
    t, X = fmu.run_osp(*fmus, TS, T_FINAL, folder=fmus[0].parent)
    r1, r0 = _python(delay=1), _python(delay=0)
    assert _rel(X, r1.x[1:, :6]) < RTOL_COSIM
    assert _rel(X, r0.x[1:, :6]) > 1e-3


def _slave(path):
    s, vr = fmu._fmpy_slave(path, "t")
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    return s, vr


def _expect_error(capsys, call, pattern):
    with pytest.raises(FMICallException, match="status 3"):
        call()
    out = capsys.readouterr().out
    assert re.search(pattern, out), out


def test_step_not_a_whole_number_of_periods(fmus, capsys):
    s, vr = _slave(fmus[0])
    s.exitInitializationMode()
    s.doStep(currentCommunicationPoint=0.0, communicationStepSize=2 * TS)   # two periods: fine
    _expect_error(capsys, lambda: s.doStep(currentCommunicationPoint=2 * TS,
                                           communicationStepSize=0.07),
                  r"\[ERROR\] fmi2DoStep: step 0.07.* is not a whole number of controller "
                  r"periods Ts = 0.05")
    s.freeInstance()


def test_nan_input(fmus, capsys):
    s, vr = _slave(fmus[0])
    s.exitInitializationMode()
    s.setReal([vr["psi"]], [math.nan])
    _expect_error(capsys, lambda: s.doStep(currentCommunicationPoint=0.0,
                                           communicationStepSize=TS),
                  r"\[ERROR\] fmi2DoStep at t = 0 s: input psi is nan")
    s.freeInstance()
    p, pv = _slave(fmus[1])
    p.exitInitializationMode()
    p.setReal([pv["tau_u"]], [math.inf])
    _expect_error(capsys, lambda: p.doStep(currentCommunicationPoint=0.0,
                                           communicationStepSize=TS),
                  r"input tau_u is inf")
    p.freeInstance()


@pytest.mark.parametrize("name, value, pattern", [
    ("k21", 2000.0, r"condition \(47\) fails: \|\|\(k21 \+ 281.25, k22 \+ 150\)\|\| = "
                    r"2286.24 N >= \|tau_ud\| = 1875 N"),
    ("tau_ud0", 200.0, r"condition \(10\) fails: \|tau_ud\| = 200 N is not > "
                       r"\|\|tau_El\^max\|\| = 318.\d+ N"),
    ("d_l", -1.0, r"parameter d_l must be positive and finite: got -1"),
    ("Ts", 0.0, r"Ts must be positive and finite: got 0 s"),
])
def test_parameter_breaking_the_design_is_an_error(fmus, capsys, name, value, pattern):
    s, vr = _slave(fmus[0])
    s.setReal([vr[name]], [value])
    _expect_error(capsys, s.exitInitializationMode, r"\[ERROR\] " + pattern)
    s.freeInstance()


def test_external_command_breaking_condition_10(fmus, capsys):
    s, vr = _slave(fmus[0])
    s.setBoolean([vr["reference_internal"]], [False])
    s.exitInitializationMode()
    s.setReal([vr["tau_ud_cmd"]], [100.0])
    _expect_error(capsys, lambda: s.doStep(currentCommunicationPoint=0.0,
                                           communicationStepSize=TS),
                  r"condition \(10\) fails: \|tau_ud\| = 100 N")
    s.freeInstance()


def test_fmu_state_get_set_and_serialize(fmus):
    """Restoring a saved state (directly, or through its serialized bytes) and stepping again
    gives the same outputs bit for bit."""
    s, vr = _slave(fmus[0])
    s.exitInitializationMode()
    outs = [vr[n] for n in ("tau_u", "tau_r", "tau_hat_Eu", "Xhat21")]

    def advance(k0, n):
        for k in range(k0, k0 + n):
            s.setReal([vr["x"], vr["y"], vr["psi"]], [-5.0 + 0.3 * k, 5.0 - 0.1 * k, 0.5])
            s.doStep(currentCommunicationPoint=k * TS, communicationStepSize=TS)
        return s.getReal(outs)

    advance(0, 10)
    saved = s.getFMUstate()
    blob = s.serializeFMUstate(saved)
    a = advance(10, 20)
    s.setFMUstate(saved)
    b = advance(10, 20)
    s.setFMUstate(s.deSerializeFMUstate(blob))
    c = advance(10, 20)
    assert a == b == c
    s.freeFMUstate(saved)
    s.freeInstance()


def test_odin_fmu_command(tmp_path, capsys):
    from odin import cli
    import json
    assert cli.main(["fmu", "--out", str(tmp_path), "--preset", "fast", "--gain", "k4=9"]) == 0
    out = capsys.readouterr().out.split()
    assert [p.rsplit("/", 1)[-1] for p in out] == ["odin_controller_tanh.fmu", "odin_plant.fmu",
                                                   "metadata.json"]
    assert all(validate_fmu(p) == [] for p in out[:2])
    meta = json.loads((tmp_path / "metadata.json").read_text())
    assert meta["complete"] and sorted(meta["files"]) == ["odin_controller_tanh.fmu",
                                                          "odin_plant.fmu"]
    assert meta["scenario"]["gains"]["k4"] == 9.0 and meta["scenario"]["gains"]["k21"] == 600.0
    # the start values are the scenario's: the gain given, the API's default substeps
    md = fmpy.read_model_description(out[0])
    start = {v.name: v.start for v in md.modelVariables}
    assert float(start["k4"]) == 9.0 and float(start["k21"]) == 600.0
    assert int(start["substeps"]) == params.Controller().substeps == fmu.SUBSTEPS
    assert meta["fmus"]["controller"]["substeps_start"] == params.Controller().substeps


# --- bounds (fmi2Error with a logged message, never a hang or an out-of-range cast) ---------

def test_substeps_bounded_by_the_generated_step(fmus, capsys):
    """substeps = 2^31 - 1 used to hang fmi2ExitInitializationMode (2^31 RK4 sub-steps of the
    first sample); the generated step's limit (the manifest's substeps_max) is the bound."""
    n_max = loader.manifest()["saturations"]["tanh"]["substeps_max"]
    for bad in (2 ** 31 - 1, n_max + 1, 0):
        s, vr = _slave(fmus[0])
        s.setInteger([vr["substeps"]], [bad])
        _expect_error(capsys, s.exitInitializationMode,
                      rf"\[ERROR\] substeps must be in 1\.\.{n_max} \(the generated step's "
                      rf"limit\): got {bad}")
        s.freeInstance()
    s, vr = _slave(fmus[0])
    s.setInteger([vr["substeps"]], [n_max])      # the limit itself is fine
    s.exitInitializationMode()
    s.doStep(currentCommunicationPoint=0.0, communicationStepSize=TS)
    assert all(math.isfinite(v) for v in s.getReal([vr["tau_u"], vr["tau_r"]]))
    s.freeInstance()


def test_h_plant_at_least_the_time_resolution(fmus, capsys):
    """h_plant = 1e-300 made ceil(h / h_plant) overflow the cast to long (undefined
    behaviour); it is refused at initialization."""
    for bad, shown in ((1e-300, "1e-300"), (0.0, "0"), (math.inf, "inf")):
        p, pv = _slave(fmus[1])
        p.setReal([pv["h_plant"]], [bad])
        _expect_error(capsys, p.exitInitializationMode,
                      rf"\[ERROR\] h_plant must be finite and at least 1e-09 s: got {shown} s")
        p.freeInstance()


@pytest.mark.parametrize("which, h, pattern", [
    (1, 1e12, r"fmi2DoStep: step 1e\+12 s needs 1e\+15 RK4 steps of h_plant = 0.001 s, "
              r"more than 10000000"),
    (0, 1e12, r"fmi2DoStep: step 1e\+12 s is 2e\+13 controller periods Ts = 0.05 s, more "
              r"than 1000000 in one call"),
    (1, 1e300, r"fmi2DoStep: step 1e\+300 s needs 1e\+303 RK4 steps"),
])
def test_huge_do_step_is_an_error_not_a_hang(fmus, capsys, which, h, pattern):
    """A doStep of 1e12 s used to run for days (1e15 RK4 steps of the plant); the number of
    steps is computed, and refused, before any is taken."""
    import time
    s, vr = _slave(fmus[which])
    s.exitInitializationMode()
    t0 = time.monotonic()
    _expect_error(capsys, lambda: s.doStep(currentCommunicationPoint=0.0,
                                           communicationStepSize=h), r"\[ERROR\] " + pattern)
    assert time.monotonic() - t0 < 1.0
    s.freeInstance()


# --- the scenario's reference in the FMU: held exactly, or refused ----------------------------

def _odin(argv, capsys):
    from odin import cli
    code = cli.main(argv)
    return code, capsys.readouterr()


def _start_values(path):
    return {v.name: v.start for v in fmpy.read_model_description(str(path)).modelVariables}


@pytest.mark.parametrize("table, present, absent", [
    # the reviewer's scenario: two tau_rd switches and a tau_ud step
    ("tau_rd_steps = [[0, 0], [12, 15.96], [30, -10]]\ntau_ud_steps = [[20, 2000]]\n",
     ["reference.tau_rd_steps has 2 switches",
      "tau_rd = 0 N m from 0 s, 15.96 N m from 12 s, -10 N m from 30 s",
      "tau_rd_before, tau_rd_switch_time, tau_rd_after hold at most one",
      "reference.tau_ud_steps changes the tau_ud command once (to 2000 N at 20 s)",
      "tau_ud0 holds one constant command (1875 N)"], []),
    # a tau_ud step alone (the tau_rd schedule fits)
    ("tau_ud_steps = [[20, 2000], [40, 1900]]\n",
     ["reference.tau_ud_steps changes the tau_ud command 2 times (to 2000 N at 20 s, "
      "1900 N at 40 s)"], ["tau_rd_steps"]),
    # two tau_rd switches alone
    ("tau_rd_steps = [[0, 5], [10, 0], [20, 5]]\n",
     ["reference.tau_rd_steps has 2 switches (tau_rd = 5 N m from 0 s, 0 N m from 10 s, "
      "5 N m from 20 s)"], ["tau_ud_steps"]),
])
def test_odin_fmu_refuses_a_reference_the_fmu_cannot_hold(tmp_path, capsys, table, present,
                                                         absent):
    """The FMU used to take the first tau_rd switch and tau_ud0 only and exit 0; now nothing
    is built and the message names the key, the FMU's parameters, the scenario's numbers and
    what to do instead (exit 2, one line)."""
    f = tmp_path / "three.toml"
    f.write_text("[reference]\n" + table)
    code, cap = _odin(["fmu", "--scenario", str(f), "--out", str(tmp_path / "fm")], capsys)
    assert code == 2
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: scenario three.toml: the "
                                                   "controller FMU cannot"), cap.err
    for words in present + ["tau_ud_cmd and tau_rd", "reference_internal = false",
                            "[mission]"]:
        assert words in lines[0], (words, lines[0])
    for words in absent:
        assert words not in lines[0]
    assert not (tmp_path / "fm").exists() and cap.out == ""


def test_steps_that_change_nothing_still_fit(tmp_path, capsys):
    """A step to the value already in force is no switch: the schedule fits the parameters
    exactly (the one real switch at 12 s), and the FMU runs it as odin.sampled does."""
    f = tmp_path / "same.toml"
    f.write_text("[reference]\ntau_rd_steps = [[0, 0], [12, 15.96], [30, 15.96]]\n"
                 "tau_ud_steps = [[20, 1875]]\n")
    code, cap = _odin(["fmu", "--scenario", str(f), "--out", str(tmp_path / "fm")], capsys)
    assert code == 0, cap.err
    start = _start_values(tmp_path / "fm" / "odin_controller_tanh.fmu")
    assert (float(start["tau_rd_before"]), float(start["tau_rd_switch_time"]),
            float(start["tau_rd_after"]), float(start["tau_ud0"])) == (0.0, 12.0, 15.96, 1875.0)
    assert start["mission_internal"] == "false"



def test_odin_fmu_refuses_state_feedback(tmp_path, capsys):
    """The controller FMU is the output-feedback controller: a state-feedback scenario built
    into it would run another controller than the scenario's; nothing is built (exit 2)."""
    f = tmp_path / "sf.toml"
    f.write_text('preset = "fast"\n[solver]\nfeedback = "state"\n')
    code, cap = _odin(["fmu", "--scenario", str(f), "--out", str(tmp_path / "fm")], capsys)
    assert code == 2
    assert cap.err.startswith("error: solver.feedback = 'state': the controller FMU is the "
                              "output-feedback controller"), cap.err
    assert not (tmp_path / "fm").exists()


def test_odin_fmu_says_which_departures_it_leaves_to_the_importer(tmp_path, capsys):
    """The FMUs model neither sensor errors nor actuator limits: a scenario with them is
    built (the importing tool adds them), with a one-line warning naming the tables."""
    f = tmp_path / "dep.toml"
    f.write_text('preset = "fast"\n[controller]\nsample_time = 0.01\n'
                 "[sensors]\nsigma_x = 0.1\n[actuators]\ntau_u_max = 2500.0\n")
    code, cap = _odin(["fmu", "--scenario", str(f), "--out", str(tmp_path / "fm")], capsys)
    assert code == 0, cap.err
    assert "warning: the FMUs do not model [sensors], [actuators]" in cap.err, cap.err
    code, cap = _odin(["fmu", "--preset", "fast", "--out", str(tmp_path / "fm2")], capsys)
    assert code == 0 and "warning" not in cap.err, cap.err

def test_the_library_refuses_an_applied_missions_schedule():
    """fmu.build with the scenario mission.apply returns (one tau_rd step per sample) is
    refused before compiling; the mission itself goes in as build(..., mission=m)."""
    from odin import mission
    m = mission.Mission(waypoints=((0.0, 0.0), (60.0, 0.0), (60.0, 40.0)), loiter_time=5.0)
    s = params.paper().replace(controller={"sample_time": TS})
    s2, p = mission.apply(s, m)
    changes = np.nonzero(np.diff(p.tau_rd))[0] + 1     # straight legs and the loiter hold it
    switches, last = len(changes), changes[-1]
    assert switches > 100
    with pytest.raises(fmu.FMUReferenceError,
                       match=rf"reference.tau_rd_steps has {switches} switches \(tau_rd = "
                             rf"0 N m from 0 s, .*, \.\.\. {switches + 1 - 4} more \.\.\., "
                             rf"{p.tau_rd[last]:g} N m from {p.t[last]:g} s\), the FMU's"):
        fmu.controller_variables("tanh", s2)
    start = {v["name"]: v["start"] for v in fmu.controller_variables("tanh", s, m)[0]}
    assert start["mission_internal"] is True and start["n_waypoints"] == 3
    assert (start["wp_x_2"], start["wp_y_2"]) == (60.0, 40.0)


MISSION_TOML = """\
[solver]
dt = 0.05
rtol = 1e-12
atol = 1e-12

[controller]
sample_time = 0.05
substeps = 5

[mission]
waypoints = [[0.0, 0.0], [60.0, 0.0], [60.0, 40.0], [0.0, 40.0]]
loiter_time = 10.0
"""


def test_odin_fmu_embeds_a_scenarios_mission_and_flies_it_as_odin_sim(tmp_path, capsys):
    """`odin fmu --scenario` with a [mission]: the controller FMU's start values are the
    mission's (mission_internal, the waypoints, the leg speeds, the guidance settings), so a
    master that sets nothing but Ts and substeps co-simulates the mission; it matches
    `odin sim` of the same scenario (CasADi step and CVODES plant at rtol 1e-12 against the
    generated C and the plant FMU's RK4: the co-simulation tolerance RTOL_COSIM). The FMU of
    the mission's default (a 100 m leg along x) or of its first tau_rd step would miss by
    tens of metres. The metadata holds the mission, not its per-sample schedule."""
    import json
    f = tmp_path / "mission.toml"
    f.write_text(MISSION_TOML)
    code, cap = _odin(["fmu", "--scenario", str(f), "--out", str(tmp_path / "fm")], capsys)
    assert code == 0, cap.err
    code, cap = _odin(["sim", "--scenario", str(f), "--no-plot", "--out",
                       str(tmp_path / "sim")], capsys)
    assert code == 0, cap.err
    ctl, plant = (tmp_path / "fm" / n for n in ("odin_controller_tanh.fmu", "odin_plant.fmu"))
    assert validate_fmu(str(ctl)) == []
    start = _start_values(ctl)
    assert start["mission_internal"] == "true" and int(start["n_waypoints"]) == 4
    assert [float(start[f"wp_{a}_3"]) for a in "xy"] == [0.0, 40.0]
    meta = json.loads((tmp_path / "fm" / "metadata.json").read_text())
    ref = meta["scenario"]["reference"]
    assert ref["tau_rd_steps"]["from"] == "mission" and ref["tau_rd_steps"]["steps"] > 500
    assert meta["mission"]["mission"]["waypoints"][3] == [0.0, 40.0]
    c = meta["fmus"]["controller"]
    assert c["reference"]["mission_internal"] and c["Ts_start_s"] == 0.05
    r = np.load(tmp_path / "sim" / "timeseries.npz")
    names = list(r["state_names"])
    x_sim = r["state"][:, [names.index(n) for n in fmu.PLANT_OUT]]
    t_final = c["reference"]["stop_time_s"]
    assert t_final == pytest.approx(float(r["t"][-1]), abs=1e-12)
    t, X, _ = fmu.run_fmpy(ctl, plant, 0.05, t_final, substeps=int(start["substeps"]))
    np.testing.assert_allclose(t, r["t"], atol=1e-9)
    assert _rel(X, x_sim) < RTOL_COSIM
    assert np.ptp(np.array(X)[:, 1]) > 30     # it flew the legs (y from 0 to 40 m)


def _reference_of_controller(path, every, n):
    """The controller FMU alone from its start values: x_d, y_d, psi_d at samples 0, every,
    2 every, ... (doStep of `every` periods; the reference does not depend on eta)."""
    start = _start_values(path)
    Ts = float(start["Ts"])
    s, vr = _slave(path)
    try:
        s.exitInitializationMode()
        out = [s.getReal([vr["x_d"], vr["y_d"], vr["psi_d"]])]
        for k in range(0, n - every + 1, every):
            s.doStep(currentCommunicationPoint=k * Ts, communicationStepSize=every * Ts)
            out.append(s.getReal([vr["x_d"], vr["y_d"], vr["psi_d"]]))
    finally:
        s.terminate()
        s.freeInstance()
    return np.array(out)


def test_odin_fmu_survey_flies_the_lawnmower_with_small_metadata(tmp_path, capsys):
    """The shipped survey (12 waypoints, Ts = 0.01 s): the FMU used to get the default two
    waypoints and metadata.json 1.8 MB of tau_rd steps. Its reference now equals the
    scenario's plan at every 100th sample through the loiter (the same guidance and RK4 in
    C: 1e-9 m, as tests/test_mission.py), and metadata.json is a few kB."""
    import json
    from odin import cli, mission
    code, cap = _odin(["fmu", "--scenario", "survey", "--out", str(tmp_path)], capsys)
    assert code == 0, cap.err
    assert (tmp_path / "metadata.json").stat().st_size < 20_000
    meta = json.loads((tmp_path / "metadata.json").read_text())
    s, m = mission.load_scenario(cli.scenario_path("survey"))
    p = mission.plan(s, m)
    assert meta["scenario"]["reference"]["tau_rd_steps"]["steps"] == len(p.tau_rd)
    assert meta["mission"]["t_reach"] == p.t_reach
    start = _start_values(tmp_path / "odin_controller_tanh.fmu")
    assert int(start["n_waypoints"]) == len(m.waypoints) == 12
    assert float(start["Ts"]) == 0.01 and int(start["substeps"]) == 10
    got = _reference_of_controller(tmp_path / "odin_controller_tanh.fmu", 100, len(p.t) - 1)
    assert np.abs(got - p.ref[::100, :3][:len(got)]).max() < 1e-9
    assert np.ptp(got[:, 1]) > 90       # across the 100 m box


def test_odin_fmu_transit_a_continuous_mission_at_its_guidance_period(tmp_path, capsys):
    """The shipped transit has a continuous controller: the FMU (sampled-data, Ts = the
    mission's guidance period 0.05 s, the default) runs the guidance at each sample as the
    continuous loop's plan does at its guidance samples, and integrates (9) with the plan's
    RK4 sub-steps (substeps = 10: h = 0.005 s). So the plan of that sampled scenario is the
    continuous plan, and the FMU's reference equals it to 1e-9 m (with substeps = 1, as
    before, they differed by RK4's error: 1.3e-6 m). odin fmu says that the FMU flies the
    sampled loop, and which."""
    from odin import cli, mission
    code, cap = _odin(["fmu", "--scenario", "transit", "--out", str(tmp_path)], capsys)
    assert code == 0, cap.err
    assert ("its loop is continuous and the controller FMU is sampled-data: it starts at "
            "Ts = 0.05 s (the mission's guidance period) with substeps = 10, the loop `odin sim "
            "--sample-time 0.05 --substeps 10` flies") in cap.err
    s, m = mission.load_scenario(cli.scenario_path("transit"))
    assert s.controller.sample_time is None
    p_cont = mission.plan(s, m)
    p_fmu = mission.plan(fmu.mission_scenario(s, m), m)
    assert p_fmu.t_reach == p_cont.t_reach and np.array_equal(p_fmu.leg, p_cont.leg)
    assert np.abs(p_fmu.ref[:, :3] - p_cont.ref[:, :3]).max() < 1e-12
    start = _start_values(tmp_path / "odin_controller_tanh.fmu")
    assert float(start["Ts"]) == fmu.TS_START == p_cont.settings["guidance_period"]
    assert int(start["substeps"]) == 10 == p_cont.settings["rk4_substeps"]
    meta = json.loads((tmp_path / "metadata.json").read_text())
    assert meta["fmus"]["controller"]["substeps_start"] == 10
    got = _reference_of_controller(tmp_path / "odin_controller_tanh.fmu", 20, len(p_fmu.t) - 1)
    assert np.abs(got - p_cont.ref[::20, :3][:len(got)]).max() < 1e-9


@pytest.mark.parametrize("name, bad, shown", [
    ("tau_rd_switch_time", math.nan, "nan"), ("tau_rd_before", -math.inf, "-inf"),
    ("x_d0", math.nan, "nan"), ("psi_d0", math.inf, "inf"), ("r_hat0", math.nan, "nan")])
def test_a_start_that_is_not_finite_is_named(fmus, capsys, name, bad, shown):
    """A NaN tau_rd_switch_time ran with fmi2OK and never switched; a NaN x_d0 was 'a NaN or
    infinite input ... the commands or a parameter'."""
    s, vr = _slave(fmus[0])
    s.setReal([vr[name]], [bad])
    _expect_error(capsys, s.exitInitializationMode,
                  rf"\[ERROR\] parameter {name} must be finite: got {shown}")
    s.freeInstance()


def test_a_surge_command_of_the_other_sign_is_refused(fmus, capsys):
    """tau_ud_cmd = -1875 N with tau_ud0 = 1875 N ran with fmi2OK: the prefilter took tau_ud
    through 0 and the reference reversed (x_d to -54 m)."""
    s, vr = _slave(fmus[0])
    s.setBoolean([vr["reference_internal"]], [False])
    s.setReal([vr["tau_ud_cmd"]], [-1875.0])
    _expect_error(capsys, s.exitInitializationMode,
                  r"\[ERROR\] tau_ud_cmd = -1875 N at t = 0 s has the other sign than tau_ud0 "
                  r"= 1875 N")
    s.freeInstance()
    s, vr = _slave(fmus[0])            # the same sign is fine; a later change of sign is not
    s.setBoolean([vr["reference_internal"]], [False])
    s.setReal([vr["tau_ud_cmd"]], [1875.0])
    s.exitInitializationMode()
    s.doStep(currentCommunicationPoint=0.0, communicationStepSize=TS)
    s.setReal([vr["tau_ud_cmd"]], [-2000.0])
    _expect_error(capsys, lambda: s.doStep(currentCommunicationPoint=TS,
                                           communicationStepSize=TS),
                  r"\[ERROR\] tau_ud_cmd = -2000 N at t = 0.05 s has the other sign")
    s.freeInstance()


@pytest.mark.parametrize("speed, shown", [(-4.0, "-4"), (0.0, "0"), (math.nan, "nan"),
                                         (1e300, r"1e\+300")])
def test_a_mission_leg_speed_that_is_not_positive_is_refused(fmus, capsys, speed, shown):
    """leg_speed_1 = -4 ran with fmi2OK and the mission's reference flew off backwards."""
    s, vr = _slave(fmus[0])
    s.setBoolean([vr["mission_internal"]], [True])
    s.setReal([vr["leg_speed_0"]], [speed])
    _expect_error(capsys, s.exitInitializationMode,
                  rf"\[ERROR\] leg_speed_0 must be positive and at most 1e\+15: got {shown} "
                  "m/s")
    s.freeInstance()


@pytest.mark.parametrize("name, bad, pattern", [
    ("wp_x_1", 1e300, r"waypoint 1 must be finite and at most 1e\+15 m in magnitude: got "
                      r"\(1e\+300, 0\)"),
    ("wp_y_0", -1e16, r"waypoint 0 must be finite and at most 1e\+15 m in magnitude: got "
                      r"\(0, -1e\+16\)"),
    ("acceptance_radius", 1e300, r"acceptance_radius must be positive and at most 1e\+15: "
                                 r"got 1e\+300"),
    ("lookahead", 1e300, r"lookahead must be positive and at most 1e\+15: got 1e\+300"),
    ("heading_gain", 1e16, r"heading_gain must be positive and at most 1e\+15: got 1e\+16"),
    ("guidance_tau_rd_max", 1e300, r"guidance_tau_rd_max must be positive and at most "
                                   r"1e\+15: got 1e\+300"),
    ("lookahead", math.nan, r"lookahead must be positive and at most 1e\+15: got nan")])
def test_a_mission_parameter_beyond_the_magnitude_cap_is_refused(fmus, capsys, name, bad,
                                                                  pattern):
    """wp_x_1 = 1e300, acceptance_radius, lookahead, heading_gain or guidance_tau_rd_max =
    1e300 initialized and stepped with fmi2OK, where odin sim refuses a mission number beyond
    1e15 (docs/deployment.md)."""
    s, vr = _slave(fmus[0])
    s.setBoolean([vr["mission_internal"]], [True])
    s.setReal([vr["wp_x_0"], vr["wp_y_0"], vr["wp_x_1"], vr["wp_y_1"]], [0.0, 0.0, 100.0, 0.0])
    s.setReal([vr[name]], [bad])
    _expect_error(capsys, s.exitInitializationMode, r"\[ERROR\] " + pattern)
    s.freeInstance()


@pytest.mark.parametrize("name, bad, shown", [("m_RB", 1e300, r"1e\+300"),
                                              ("rho1", 1e300, r"1e\+300"),
                                              ("psi_d0", 1e300, r"1e\+300")])
def test_a_parameter_beyond_the_magnitude_cap_is_refused(fmus, capsys, name, bad, shown):
    """psi_d0 = 1e300 gave tau_r = 4.2e301 N m with fmi2OK; m_RB and rho1 = 1e300 were taken,
    where odin sim refuses anything beyond 1e15 in magnitude."""
    s, vr = _slave(fmus[0])
    s.setReal([vr[name]], [bad])
    _expect_error(capsys, s.exitInitializationMode,
                  rf"\[ERROR\] parameter {name} must be at most 1e\+15 in magnitude: got {shown}")
    s.freeInstance()


@pytest.mark.parametrize("name, bad, pattern", [
    ("m_RB", 1e300, r"parameter m_RB must be positive, finite and at most 1e\+15: got 1e\+300"),
    ("d_r", -2.0, r"parameter d_r must be positive, finite and at most 1e\+15: got -2"),
    ("tau_Eu", 1e300, r"load tau_Eu must be finite and at most 1e\+15 in magnitude: got "
                      r"1e\+300"),
    ("tau_Er", -1e16, r"load tau_Er must be finite and at most 1e\+15 in magnitude: got "
                      r"-1e\+16"),
    ("u0", 1e300, r"initial state u0 must be finite and at most 1e\+15 in magnitude: got "
                  r"1e\+300"),
    ("psi0", math.nan, r"initial state psi0 must be finite and at most 1e\+15 in magnitude: "
                       r"got nan")])
def test_a_plant_number_beyond_the_magnitude_cap_is_refused(fmus, capsys, name, bad, pattern):
    """tau_Eu = 1e300 gave plant states near 1e300 with fmi2OK, where odin sim refuses
    anything beyond 1e15 in magnitude."""
    p, pv = _slave(fmus[1])
    p.setReal([pv[name]], [bad])
    _expect_error(capsys, p.exitInitializationMode, r"\[ERROR\] " + pattern)
    p.freeInstance()


def test_a_plant_number_at_the_magnitude_cap_is_taken(fmus):
    """The cap is odin sim's: 1e15 itself is a number odin sim takes. At rest, heading 0, with
    only tau_Eu = F acting, surge is m u' = F - d_l u: x(t) = x0 + (F/d_l)(t - (m/d_l)(1 -
    exp(-d_l t/m))), m = m_RB + m_A."""
    start = {k: float(v) for k, v in _start_values(fmus[1]).items()
             if k in ("m_RB", "m_A", "d_l")}
    p, pv = _slave(fmus[1])
    names = ["tau_Eu", "tau_Ev", "tau_Er", "x0", "y0", "psi0", "u0", "v0", "r0"]
    p.setReal([pv[n] for n in names], [1e15, 0, 0, -1e15, 0, 0, 0, 0, 0])
    p.exitInitializationMode()
    p.setReal([pv["tau_u"], pv["tau_r"]], [0.0, 0.0])
    p.doStep(currentCommunicationPoint=0.0, communicationStepSize=TS)
    m, d = start["m_RB"] + start["m_A"], start["d_l"]
    moved = (1e15 / d) * (TS - (m / d) * -math.expm1(-d * TS / m))
    assert moved > 1e9
    assert p.getReal([pv["x"]])[0] + 1e15 == pytest.approx(moved, rel=1e-6)
    p.freeInstance()


@pytest.mark.parametrize("which, name, bad, shown", [(1, "tau_u", 1e300, r"1e\+300"),
                                                     (1, "tau_r", -2e15, r"-2e\+15"),
                                                     (0, "psi", 1e16, r"1e\+16")])
def test_an_input_beyond_the_magnitude_cap_is_refused(fmus, capsys, which, name, bad, shown):
    """tau_u = 1e300 into the plant ran with fmi2OK (states near 1e298 after one step)."""
    s, vr = _slave(fmus[which])
    s.exitInitializationMode()
    s.setReal([vr[name]], [bad])
    _expect_error(capsys, lambda: s.doStep(currentCommunicationPoint=0.0,
                                           communicationStepSize=TS),
                  rf"\[ERROR\] fmi2DoStep at t = 0 s: input {name} must be at most 1e\+15 in "
                  rf"magnitude: got {shown}")
    s.freeInstance()


@pytest.mark.parametrize("name, bad, pattern", [
    ("Ts", 1e300, r"Ts must be at most 1e\+15 s: got 1e\+300 s"),
    ("omega_ud", 1e16, r"omega_ud must be at most 1e\+15 1/s: got 1e\+16 1/s")])
def test_a_period_or_rate_beyond_the_magnitude_cap_is_refused(fmus, capsys, name, bad, pattern):
    """Ts = 1e300 was taken at initialization and the first doStep said "the loop diverged"."""
    s, vr = _slave(fmus[0])
    s.setReal([vr[name]], [bad])
    _expect_error(capsys, s.exitInitializationMode, r"\[ERROR\] " + pattern)
    s.freeInstance()
