"""The Python API given what a hurried caller gives it (docs/reliability.md, "The Python
API"): threads, NumPy numbers, wrong shapes and names, a library of another saturation. Each
expected value comes from the sequential run, the docs or a count by hand."""
import pathlib
import re
import subprocess
import sys

import numpy as np
import pytest
from conftest import needs_extra

from odin import compare, core, errors, loader, mission, montecarlo, params, scenario

ROOT = pathlib.Path(__file__).resolve().parents[1]

THREADS = """
from concurrent.futures import ThreadPoolExecutor
import numpy as np
from odin import core, params
s = params.fast(t_final=30.0, feedback="state")           # auto: CVODES
ref = core.simulate(s)
with ThreadPoolExecutor(4) as ex:      # 32 runs long enough to overlap on a loaded machine
    rs = list(ex.map(core.simulate, [s] * 32))
print(max(float(np.abs(r.x - ref.x).max()) for r in rs))
"""


def test_cvodes_runs_from_threads_equal_the_sequential_run():
    """State-feedback runs (CVODES) on four threads shared one cached CasADi integrator:
    a segfault, a corrupted heap, or states 4 km off without an error. In a process of its
    own, since the failure was a crash."""
    p = subprocess.run([sys.executable, "-c", THREADS], cwd=ROOT, capture_output=True,
                       text=True, timeout=240)
    assert p.returncode == 0 and p.stdout.strip() == "0.0", (p.returncode, p.stdout,
                                                            p.stderr[-2000:])


def test_a_results_names_are_its_own():
    """Sorting a Result's state_names reordered the library's own list: the next run put its
    initial state into the wrong slots (x(0.25 s) = 317 m instead of -4.78 m)."""
    s = params.fast(t_final=1.0)
    first = core.simulate(s)
    x = first.state("x").copy()
    first.state_names.sort()
    first.diag_names["errors"].reverse()
    again = core.simulate(s)
    assert np.array_equal(again.state("x"), x)
    with pytest.raises(errors.InputError, match=r"Result.state\('X'\): no such state; the "
                                                r"states are .*\bx\b"):
        again.state("X")
    with pytest.raises(errors.InputError, match=r"Result.series\('nope', ...\): no such "
                                                r"output; the outputs are .*errors"):
        again.series("nope", "x")


def test_a_library_of_another_saturation_is_refused():
    """core.simulate(s, lib=loader.library('algebraic')) for a tanh scenario ran the
    algebraic controller (68 m away) while the metadata said tanh."""
    s = params.fast(t_final=1.0)
    for run in (core.simulate, lambda s, lib: __import__("odin.sampled").sampled.simulate(
            s.replace(controller={"sample_time": 0.05}), lib)):
        with pytest.raises(errors.InputError, match="lib is the library of saturation "
                                                    "'algebraic', the scenario's "
                                                    "solver.saturation is 'tanh'"):
            run(s, lib=loader.library("algebraic"))


def test_a_mission_checks_the_controller_before_it_plans():
    """substeps 10^5 planned for 44 s (10^6: minutes, deaf to Ctrl-C) before the run refused
    it; d_l = 0 was a ZeroDivisionError inside the plan."""
    import time
    m = mission.Mission(waypoints=((0.0, 0.0), (100.0, 0.0), (100.0, 40.0)))
    t0 = time.monotonic()
    with pytest.raises(params.ParameterError, match="controller.substeps = 100000 exceeds "
                                                    "the generated step's maximum 256"):
        mission.apply(params.fast().replace(controller={"sample_time": 0.01,
                                                        "substeps": 10 ** 5}), m)
    assert time.monotonic() - t0 < 5
    with pytest.raises(params.ParameterError, match="vehicle.d_l must be positive"):
        mission.apply(params.fast().replace(vehicle={"d_l": 0.0}), m)
    with pytest.raises(params.ParameterError, match="controller.sample_time .* must be a "
                                                    "positive finite number"):
        mission.apply(params.fast().replace(controller={"sample_time": 0.0}), m)


@pytest.mark.parametrize("kw, says", [
    (dict(speeds=(3.0, 3.0), speed=2.0), "give speeds (one per leg) or speed (every leg), "
                                          "not both"),
    (dict(speeds=4.0), "speeds must be a list of numbers"),
    (dict(speed="4"), "speed must be a positive finite number at most 1e15: got '4'"),
    (dict(loiter_radius=True), "loiter_radius must be a positive finite number at most 1e15: "
                                "got True"),
    (dict(waypoints=(0, 0, 100, 0)), "waypoint 0 must be two finite numbers"),
])
def test_a_mission_refuses_by_name(kw, says):
    m = mission.Mission(**{"waypoints": ((0.0, 0.0), (100.0, 0.0), (100.0, 40.0)), **kw})
    with pytest.raises(mission.MissionError, match=re.escape(says)):
        mission.apply(params.fast(), m)


def test_a_mission_takes_numpy_waypoints_and_refuses_an_unknown_engine():
    W = [(0.0, 0.0), (100.0, 0.0), (100.0, 40.0)]
    s = params.fast()
    as_tuples, _ = mission.apply(s, mission.Mission(waypoints=tuple(W)), engine="python")
    as_array, _ = mission.apply(s, mission.Mission(waypoints=np.array(W)), engine="python")
    assert as_array == as_tuples
    with pytest.raises(mission.MissionError, match="engine must be 'auto', 'c' or 'python': "
                                                   "got 'C'"):
        mission.apply(s, mission.Mission(waypoints=tuple(W)), engine="C")
    with pytest.raises(mission.MissionError, match=r"pattern type \['circle'\] is not one"):
        mission.from_table({"pattern": {"type": ["circle"]}})


B = params.fast(t_final=3.0, dt=0.1).replace(controller={"sample_time": 0.01})


@pytest.mark.parametrize("kw, says", [
    # a range outside the departure tables, a negative noise: both runs said 'ok'
    (dict(ranges=(("gains", "k21", 1e6, 2e6),)), "'gains' is not a departure table"),
    (dict(ranges=(("sensors", "sigma_x", -1.0, -0.5),)), "sensors.sigma_x must be >= 0"),
    (dict(ranges=(("sensors", "foo", 0.0, 1.0),)), "has no numeric key 'foo'"),
    (dict(ranges=(("sensors", "sigma_x", 1.0, 0.0),)), "needs finite lo <= hi"),
    (dict(n=2.5), "n must be a whole number >= 1: got 2.5"),
    (dict(n=-3), "n must be a whole number >= 1: got -3"),      # returned [] silently
    (dict(chunk=0), "chunk must be a whole number >= 1: got 0"),
    (dict(seed=-1), "seed must be a whole number in"),
    (dict(radius=float("nan")), "radius must be a number in"),
])
def test_a_sweep_checks_its_arguments(kw, says):
    args = dict(n=2, seed=0, progress=False)
    args.update(kw)
    with pytest.raises(params.ParameterError, match=says):
        montecarlo.sweep(B, **args)


@pytest.mark.parametrize("changes, says", [
    (dict(gainz={}), "Scenario.replace: unknown group 'gainz'; the groups are vehicle"),
    (dict(gains={"k99": 1.0}), "gains.k99 is not a parameter; gains has beta_r1"),
    (dict(gains=5), "Scenario.replace: gains must be a dict of its fields or a Gains: got int"),
    (dict(gains=params.Weights()), "gains must be a dict of its fields or a Gains: got "
                                   "Weights"),
])
def test_replace_names_what_it_does_not_know(changes, says):
    with pytest.raises(params.ParameterError, match=says):
        params.fast().replace(**changes)
    with pytest.raises(params.ParameterError, match="solver.tfinal is not a parameter"):
        params.fast(tfinal=3.0)


@pytest.mark.parametrize("changes, says", [
    (dict(gains={"k21": "600"}), "gains.k21 must be a number: got '600'"),
    (dict(solver={"rtol": "1"}), "solver.rtol must be a number: got '1'"),
    (dict(initial={"r_hat0": "1"}), "initial.r_hat0 must be a number: got '1'"),
    (dict(initial={"eta0": 1.0}), "initial.eta0 must be 3 numbers: got 1.0"),
    (dict(reference={"tau_rd_steps": (0.0, 10.0)}), r"reference.tau_rd_steps must be "
                                                    r"\(time, value\) pairs"),
    (dict(reference={"tau_rd_steps": ((0.0, 10.0, 1.0),)}), "must be \\(time, value\\) pairs"),
])
def test_validation_names_a_wrong_type_or_shape(changes, says):
    """A string in a number's field passed the number checks (TypeError later, or CasADi's
    'Wrong number or type of arguments'); a number or a triple where a schedule of pairs
    goes was a TypeError or ValueError from unpacking."""
    with pytest.raises(params.ParameterError, match=says):
        params.validate(params.fast(t_final=2.0).replace(**changes))


def test_numpy_numbers_and_arrays_are_taken_as_python_ones():
    """np.int64, np.float32 and arrays were refused as 'must be a number' (np.float64 was
    taken): the same run as with Python floats and tuples. Both schedules, the empty default
    of tau_ud_steps too, take lists of pairs."""
    s = params.fast(t_final=1.0)
    plain = s.replace(gains={"k21": 600.0, "k22": 600.0}, initial={"eta0": (-5.0, 5.0, 0.5)},
                      reference={"tau_rd_steps": ((0.0, 0.0), (1.0, 10.0)),
                                 "tau_ud_steps": ((0.5, 4000.0),)})
    numpy = s.replace(gains={"k21": np.int64(600), "k22": np.float32(600.0)},
                      initial={"eta0": np.array([-5, 5, 0.5])},
                      reference={"tau_rd_steps": [[0, 0], [1, 10]],
                                 "tau_ud_steps": np.array([[0.5, 4000.0]])})
    assert numpy == plain and type(numpy.gains.k21) is float
    assert np.array_equal(core.simulate(numpy).x, core.simulate(plain).x)
    assert s.replace(reference={"tau_ud_steps": [[10, 500.0]]}).reference.tau_ud_steps == \
        ((10.0, 500.0),)


def test_the_section6_values_refill_from_the_vehicle():
    """bounds=None (and loads, reference) is filled from the vehicle by Scenario, as before."""
    s = params.paper().replace(vehicle={"m_RB": 200.0})
    assert s.replace(bounds=None).bounds == params.Scenario(vehicle=s.vehicle).bounds
    with pytest.raises(params.ParameterError, match="gains must be a dict"):
        s.replace(gains=None)


def test_a_scenarios_own_dict_reads_back():
    """scenario.from_dict(s.as_dict()) refused the tuples of its own fields."""
    s = params.fast(t_final=7.0).replace(initial={"eta0": (1.0, 2.0, 0.3)})
    assert scenario.from_dict(s.as_dict()) == s
    with pytest.raises(scenario.ScenarioFileError, match="a scenario is a table"):
        scenario.from_dict(None)


def test_a_sampled_run_that_ends_before_t_final_says_so():
    """t_final = 3 s with Ts = 0.7 s ends at 2.8 s, the fourth whole period; it did so
    silently."""
    from odin import sampled
    s = params.fast(t_final=3.0).replace(controller={"sample_time": 0.7})
    with pytest.warns(params.UnusedSettingWarning, match="the run ends at 2.8 s, the last "
                                                         "whole period"):
        r = sampled.simulate(s)
    assert r.t[-1] == pytest.approx(2.8)


def test_every_public_entry_refuses_a_library_of_another_saturation():
    """The same check at the baselines' loop, compare's run and the certificate (each had
    its own `lib or loader.library(...)`); the linear analysis in the test below."""
    from odin import certificate
    from odin.baselines import loop
    other = loader.library("algebraic")
    says = "lib is the library of saturation 'algebraic'"
    b = compare.base(t_final=1.0)
    with pytest.raises(errors.InputError, match=says):
        compare.run_one(compare.CONTENDERS["paper"], compare.CONTENDERS["paper"].start, b,
                        lib=other)
    with pytest.raises(errors.InputError, match=says):
        certificate.family(certificate.Case("fast", "state", "line"), lib=other)
    spec = compare.CONTENDERS["pid-los"]
    ctrl, s = spec.make(spec.start, b, False)
    with pytest.raises(errors.InputError, match=says):
        loop.run(s, ctrl, other)


@needs_extra("control", "control")
def test_the_linear_analysis_refuses_a_library_of_another_saturation():
    """The same check in the linear analysis (odin.linear needs python-control)."""
    from odin import linear
    with pytest.raises(errors.InputError, match="lib is the library of saturation 'algebraic'"):
        linear.error_dynamics(params.fast(), lib=loader.library("algebraic"))


def test_a_mission_on_a_short_base_is_planned_to_its_own_duration():
    """The mission sets t_final: a base of 0.05 s with Ts = 0.1 s was refused for a duration
    the mission replaces."""
    m = mission.Mission(waypoints=((0.0, 0.0), (100.0, 0.0), (100.0, 40.0)))
    s, plan = mission.apply(params.fast(t_final=0.05).replace(controller={"sample_time": 0.1}),
                            m)
    assert s.solver.t_final == plan.t[-1] > 60


def test_the_certificate_validates_before_it_asks_for_the_loads():
    """A load in text or NaN was a TypeError or 'lies outside its bounds [nan, ...]'."""
    from odin import certificate
    for bad, says in (("100", "loads.tau_Eu must be a number: got '100'"),
                      (float("nan"), "loads.tau_Eu must be finite: got nan")):
        with pytest.raises(params.ParameterError, match=re.escape(says)):
            certificate.scenario_of(params.fast().replace(loads={"tau_Eu": bad}), "state")


def test_compare_refuses_by_name():
    with pytest.raises(params.ParameterError, match="compare: no scenario 'Nominal'; the "
                                                    "scenarios are nominal"):
        compare.scenario_of("Nominal", compare.base())
    with pytest.raises(params.ParameterError, match="Ts must be a positive finite number"):
        compare.base(Ts=0.0)
    from odin.baselines import pid_los
    with pytest.raises(params.ParameterError, match="pid-los gain"):
        pid_los.PIDLOS(pid_los.Gains(delta=0.0))
    assert np.isnan(compare.settling_time([], [], 0.1))


@pytest.mark.parametrize("groups, says", [
    ({"initial": {"r_hat0": (1.0,)}}, "initial.r_hat0 must be a number: got (1.0,)"),
    ({"vehicle": {"m_RB": (1.0,)}}, "vehicle.m_RB must be a number: got (1.0,)"),
    ({"solver": {"dt": (0.1,)}}, "solver.dt must be a number: got (0.1,)"),
    ({"gains": {"k4": (1.0, 2.0)}}, "gains.k4 must be a number: got (1.0, 2.0)"),
    ({"reference": {"eta_d0": ((1.0,), 0.0, 0.0)}},
     "reference.eta_d0[0] must be a number: got (1.0,)"),
])
def test_a_tuple_where_a_number_goes_is_refused_by_validation(groups, says):
    """A 1-tuple in a scalar field passed validation, then failed inside numpy ('setting an
    array element with a sequence') or CasADi; one in a triple passed too."""
    s = params.fast(t_final=1.0).replace(**groups)
    with pytest.raises(params.ParameterError) as e:
        params.validate(s)
    assert str(e.value) == says
    with pytest.raises(params.ParameterError):
        core.simulate(s)


@pytest.mark.parametrize("groups, says", [
    # T / Ts overflowed counting the periods: OverflowError
    ({"controller": {"sample_time": 5e-324}},
     "controller.sample_time (--sample-time) must be at least the time resolution 1e-09 s: "
     "got 5e-324 s"),
    # a list or an array in a word field: TypeError (unhashable) or numpy's truth-value error
    ({"solver": {"feedback": ["output"]}},
     "solver.feedback must be one of ('output', 'state'): got ['output']"),
    ({"solver": {"integrator": np.array([1.0, 2.0])}}, "solver.integrator must be one of ("),
    ({"controller": {"delay": np.array([1.0, 2.0])}}, "controller.delay must be 0 or 1"),
    ({"sea": {"spectrum": ["pm"]}}, "sea.spectrum must be one of ('jonswap', 'pm')"),
    # an integer no double holds: OverflowError inside replace()
    ({"vehicle": {"m_RB": 10 ** 400}},
     "vehicle.m_RB must be at most 1e+15 in magnitude (products of parameters must stay "
     "inside the double range): got 1e400"),
])
def test_values_that_crashed_inside_validation_are_named(groups, says):
    s = params.fast(t_final=1.0).replace(**groups)
    with pytest.raises(params.ParameterError) as e:
        params.validate(s)
    assert str(e.value).startswith(says), str(e.value)


def test_patterns_take_numpys_numbers_and_a_bool_is_no_direction():
    """lawnmower(length=np.int64(200)) was refused as 'must be a finite number ... got
    np.int64(200)'; loiter_direction=True was taken as 1."""
    assert mission.lawnmower(length=np.int64(200)) == mission.lawnmower(length=200)
    assert mission.racetrack(laps=np.int64(2)) == mission.racetrack(laps=2)
    assert mission.circle(points=np.int64(5)) == mission.circle(points=5)
    with pytest.raises(mission.MissionError, match="laps must be a whole number >= 1: got True"):
        mission.racetrack(laps=True)
    with pytest.raises(mission.MissionError, match="loiter_direction must be 1 or -1: got True"):
        mission.settings(params.fast(), mission.Mission(waypoints=((0, 0), (100, 0)),
                                                        loiter_direction=True))
