"""The library's own entry points refuse what they cannot take, by name, as the commands do
(a review of the Python API: each case here was a silent wrong result or an internal
AttributeError, TypeError, KeyError or NumPy error before)."""
import fractions
import json
import os
import warnings

import numpy as np
import pytest

from odin import (compare, core, errors, gains, integrate, linear, loader, mission, montecarlo,
                  output, params, plots, sampled, scenario, summary)


def _refused(f, *says, kind=errors.InputError):
    with pytest.raises(kind) as e:
        f()
    for part in says:
        assert part in str(e.value), str(e.value)
    return str(e.value)


# --- odin.gains.tune: refused before IPOPT runs --------------------------------------------

@pytest.mark.parametrize("change, says", [
    ({"objective": "ISE"}, "objective must be one of ise, itse: got 'ISE'"),
    ({"objective": "bogus"}, "objective must be one of ise, itse: got 'bogus'"),
    ({"tau_u_max": -2500.0}, "tau_u_max must be positive and finite: got -2500.0"),
    ({"tau_u_max": 0.0}, "tau_u_max must be positive and finite: got 0.0"),
    ({"tau_r_max": float("nan")}, "tau_r_max must be positive and finite: got nan"),
    ({"tau_u_max": "1"}, "tau_u_max must be positive and finite: got '1'"),
    ({"varpi0": -5.0}, "varpi0 must be positive and finite: got -5.0"),
    ({"max_iter": -1}, "max_iter must be 1 .. 2147483647"),
    ({"max_iter": 1.5}, "max_iter must be 1 .. 2147483647 (IPOPT's iteration limit is a "
                        "32-bit integer): got 1.5"),
])
def test_tune_refuses_its_arguments_by_name(change, says, monkeypatch):
    """An unknown objective ran ITSE; a negative limit acted as the positive one (it enters
    squared); a zero or NaN limit returned 'Invalid_Number_Detected'; a negative margin was
    taken; max_iter -1 was IPOPT's RuntimeError. IPOPT is never reached here."""
    monkeypatch.setattr(gains, "build_problem", lambda *a: pytest.fail("reached the solve"))
    args = dict(tau_u_max=2500.0, tau_r_max=100.0, varpi0=100.0, max_iter=2,
                objective="itse")
    args.update(change)
    s = params.fast(t_final=2.0, dt=0.1)
    _refused(lambda: gains.tune(s, **args), says, kind=params.ParameterError)


def test_tune_validates_the_scenario_first(monkeypatch):
    """k21 = -5 was tuned without complaint (the scenario was never validated), and t_final
    = NaN was 'cannot convert float NaN to integer' from the output grid."""
    monkeypatch.setattr(gains, "build_problem", lambda *a: pytest.fail("reached the solve"))
    bad_gain = params.fast(t_final=2.0).replace(gains={"k21": -5.0})
    _refused(lambda: gains.tune(bad_gain, 2500.0, 100.0, 100.0),
             "gains.k21 must be positive and finite: got -5.0")
    no_time = params.fast().replace(solver={"t_final": float("nan")})
    _refused(lambda: gains.tune(no_time, 2500.0, 100.0, 100.0),
             "solver.t_final must be finite: got nan")


def test_the_objective_of_a_scenario_refuses_an_unknown_objective():
    """gains.objective_value with 'ISE' computed ITSE."""
    _refused(lambda: gains.objective_value(None, params.fast(t_final=1.0), "ISE"),
             "objective must be one of ise, itse: got 'ISE'")


# --- odin.compare: check() and compare() ----------------------------------------------------

@pytest.fixture(scope="module")
def b():
    return compare.base(t_final=2.0)


@pytest.mark.parametrize("args, kw, says", [
    ((["bogus"], ["nominal"], 0, 0), {}, "contenders: unknown 'bogus'; choose from paper, "
                                         "pid-los, nmpc"),
    (("paper", ["nominal"], 0, 0), {}, "contenders must be a list of names from paper, "
                                       "pid-los, nmpc: got str 'paper'"),
    ((["paper"], ["bogus"], 0, 0), {}, "scenarios: unknown 'bogus'; choose from nominal,"),
    ((["paper"], ["nominal"], 0, 0), {"boundaries": ["bogus"]},
     "boundaries: unknown 'bogus'; choose from tau_u_max, noise, sample_time"),
    ((["paper"], ["nominal"], 0, -1), {}, "n_mc must be a whole number >= 0: got -1"),
    ((["paper"], ["nominal"], 1.5, 0), {}, "budget must be a whole number >= 0: got 1.5"),
])
def test_check_refuses_unknown_names_and_counts(b, args, kw, says):
    """An unknown name was a bare KeyError; a string for the list was KeyError: 'p' (its
    letters taken for names); a negative count was accepted and estimated as negative
    work."""
    _refused(lambda: compare.check(b, *args, **kw), says, kind=params.ParameterError)


@pytest.mark.parametrize("args, says", [
    ((["paper"], ["nominal"], 0, -1, 0), "n_mc must be a whole number >= 0: got -1"),
    ((["paper"], [], 0, 1, -1), "seed must be a whole number >= 0 and at most 2^63 - 1: "
                                "got -1"),
    ((["bogus"], ["nominal"], 0, 0, 0), "contenders: unknown 'bogus'"),
])
def test_compare_refuses_them_before_it_tunes(b, args, says):
    """Inside compare(), n_mc = -1 and seed = -1 were NumPy ValueErrors after the tuning."""
    _refused(lambda: compare.compare(b, *args, log=lambda *a: pytest.fail("ran")), says,
             kind=params.ParameterError)


def test_the_base_takes_a_numpy_sample_time():
    """compare.base(Ts=np.float32(0.02)) was refused as 'not a positive finite number'."""
    assert compare.base(Ts=np.float32(0.02)).controller.sample_time == float(np.float32(0.02))


# --- not a Scenario, or a group of the wrong class -------------------------------------------

SAYS_SCENARIO = "must be an odin.params.Scenario (params.paper(), params.fast(), " \
                "odin.scenario.load(FILE)): got "


@pytest.mark.parametrize("call, got", [
    (lambda: core.simulate({}), "dict"),
    (lambda: core.simulate(None), "NoneType"),
    (lambda: core.simulate(params.fast), "function"),
    (lambda: sampled.run("fast"), "str"),
    (lambda: montecarlo.sweep(None, 2, 0, progress=False), "NoneType"),
    (lambda: mission.apply(None, mission.Mission(waypoints=((0, 0), (100, 0)))), "NoneType"),
    (lambda: scenario.to_toml(None), "NoneType"),
    (lambda: gains.check(None), "NoneType"),
    (lambda: gains.local_modes(params.fast(), loader.library_for("tanh", None)), "Library"),
    (lambda: linear.error_dynamics({}), "dict"),
])
def test_what_is_not_a_scenario_is_refused_by_name(call, got):
    """Each was an AttributeError or TypeError from inside params.py (or a silent default:
    linear.error_dynamics({}) took the empty dict for 'no scenario' and used the preset)."""
    _refused(call, SAYS_SCENARIO + got, kind=params.ParameterError)


@pytest.mark.parametrize("group, value, got", [
    ("gains", None, "NoneType"), ("solver", None, "NoneType"), ("gains", {"k21": 600}, "dict"),
    ("gains", params.Weights(), "Weights"), ("controller", None, "NoneType"),
])
def test_a_scenario_built_with_a_group_of_the_wrong_class_is_refused(group, value, got):
    """Scenario(gains=None) was 'must be called with a dataclass type or instance' at
    validate; Scenario(gains=Weights()) 'Gains object has no attribute rho1'."""
    _refused(lambda: params.Scenario(**{group: value}),
             f"Scenario.{group} must be a ", f": got {got}", kind=params.ParameterError)


def test_bounds_loads_and_reference_may_be_none_where_the_vehicle_fills_them():
    """None in the constructor (and in replace) is Section 6 scaled to the vehicle; None
    forced in after that is refused by validate."""
    heavy = params.Vehicle(m_RB=250.0)
    built = params.Scenario(vehicle=heavy, bounds=None)
    refilled = params.paper().replace(vehicle=heavy, bounds=None, loads=None, reference=None)
    # Section 6: tau_Eu in (0.5 m, 1.5 m), m = 250 + 62.5 kg
    assert built.bounds.tau_Eu_min == refilled.bounds.tau_Eu_min == 0.5 * 312.5
    assert refilled.reference.tau_ud0 == built.reference.tau_ud0
    s = params.fast()
    object.__setattr__(s, "bounds", None)
    _refused(lambda: params.validate(s), "scenario.bounds must be a Bounds", "got NoneType")


@pytest.mark.parametrize("build, field, plain", [
    (lambda: params.Gains(k21=np.int64(600), k22=600.0), "k21", 600.0),
    (lambda: params.Gains(k21=fractions.Fraction(1201, 2)), "k21", 600.5),
    (lambda: params.Solver(t_final=np.float32(2.0)), "t_final", 2.0),
    (lambda: params.Solver(max_num_steps=np.int64(5)), "max_num_steps", 5),
    (lambda: params.Controller(sample_time=0.01, substeps=np.int64(2)), "substeps", 2),
    (lambda: params.Initial(eta0=[1, 2, 3]), "eta0", (1.0, 2.0, 3.0)),
    (lambda: params.Initial(eta0=np.array([1.0, 2.0, 3.0])), "eta0", (1.0, 2.0, 3.0)),
])
def test_a_group_built_directly_holds_plain_values(build, field, plain):
    """Built directly (not by replace), these were refused by validate as 'must be a number:
    got np.int64(600)' and 'must be 3 numbers: got [1, 2, 3]'. They hold the Python values
    replace would make, exactly, of the same type."""
    g = build()
    v = getattr(g, field)
    assert v == plain and type(v) is type(plain)
    if isinstance(plain, tuple):
        assert all(type(a) is float for a in v), v
    group = type(g).__name__.lower()
    params.validate_numbers(params.fast().replace(**{group: g}))


def test_a_word_that_is_not_a_string_is_shown_as_it_is():
    """feedback=None was quoted as if the string 'None' had been given."""
    _refused(lambda: params.validate(params.Scenario(solver=params.Solver(feedback=None))),
             "solver.feedback must be one of ('output', 'state'): got None")


# --- odin.mission ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def planned():
    m = mission.Mission(waypoints=((0, 0), (100, 0), (100, 40)))
    return mission.apply(params.fast(), m)


def test_report_refuses_a_run_of_another_reference(planned):
    """report(result of another scenario, plan) returned cross-track statistics against a
    path the run never followed."""
    s2, plan = planned
    other = core.simulate(params.fast(t_final=5.0))
    _refused(lambda: mission.report(other, plan),
             "the result is not a run of this mission's plan: its reference.tau_rd_steps",
             kind=mission.MissionError)
    _refused(lambda: mission.report(None, plan),
             "the result must be an odin.core.Result", "got NoneType",
             kind=mission.MissionError)
    _refused(lambda: mission.report(other, None), "the plan must be an odin.mission.Plan",
             kind=mission.MissionError)


def test_report_takes_its_own_run_also_shortened(planned):
    """The plan's own scenario, also stopped early, is its run: the summary says where it
    ended."""
    s2, plan = planned
    rep = mission.report(core.simulate(s2.replace(solver={"t_final": 5.0})), plan)
    assert rep["summary"]["t_final_s"] == 5.0 and rep["summary"]["legs"] == 2


def test_a_table_from_python_takes_tuples_and_arrays():
    """from_table({'waypoints': ((0, 0), ...)}) said 'must be a list of [x, y] pairs: got
    ((0, 0), ...)'; an array was refused the same way."""
    w = ((0, 0), (100, 0), (100, 40))
    assert mission.from_table({"waypoints": w}).waypoints == \
        mission.from_table({"waypoints": np.array(w, float)}).waypoints == \
        ((0.0, 0.0), (100.0, 0.0), (100.0, 40.0))


def test_a_shipped_scenario_loads_by_name_from_any_folder(tmp_path, monkeypatch):
    """mission.load_scenario("scenarios/survey.toml") worked only from the clone's root, and
    no name found the shipped file; the name finds it as --scenario does."""
    monkeypatch.chdir(tmp_path)
    s, m = mission.load_scenario("survey")
    assert m.name == "lawnmower 200 m x 100 m, 20 m spacing" and len(m.waypoints) == 12
    _refused(lambda: mission.load_scenario("nope"),
             "scenario nope: no such file, and not a shipped scenario (", "survey",
             kind=scenario.ScenarioFileError)


def test_the_summary_of_an_unnamed_mission_says_mission_once(planned):
    """A mission with the default name printed 'mission mission: 3 waypoints, ...'."""
    s2, plan = planned
    text = mission.summary_text(mission.report(core.simulate(s2), plan), plan)
    assert text.startswith("mission: 3 waypoints, 2 legs"), text


# --- odin.montecarlo.sweep's other arguments -----------------------------------------------

@pytest.fixture(scope="module")
def small():
    return params.fast(t_final=5.0, dt=0.5)


@pytest.mark.parametrize("kw, says", [
    ({"scheduler": 5}, "scheduler must be None, a Dask scheduler's address or a "
                       "dask.distributed Client: got int"),
    ({"into": ()}, "into must be a list (or None): got tuple"),
    ({"progress": "no"}, "progress must be True or False: got 'no'"),
])
def test_sweep_refuses_its_other_arguments(small, kw, says):
    """scheduler=5 and into=() were AttributeErrors; progress='no' showed the bar."""
    kw.setdefault("progress", False)
    _refused(lambda: montecarlo.sweep(small, 2, 0, **kw), "montecarlo.sweep: " + says,
             kind=params.ParameterError)


def test_sweep_refuses_an_output_file_it_cannot_write(small, tmp_path):
    """out_csv a folder was an IsADirectoryError after the sweep had started."""
    _refused(lambda: montecarlo.sweep(small, 2, 0, out_csv=tmp_path, progress=False),
             f"montecarlo.sweep: out_csv {tmp_path}: is a folder; give a file name")


def test_sweep_refuses_an_output_file_in_a_missing_folder(small, tmp_path):
    """out_csv in a folder that does not exist was a FileNotFoundError; nothing is made for
    the refused sweep."""
    _refused(lambda: montecarlo.sweep(small, 2, 0, out_csv=tmp_path / "new" / "runs.csv",
                                      progress=False),
             f"montecarlo.sweep: out_csv {tmp_path / 'new' / 'runs.csv'}: its folder "
             f"{tmp_path / 'new'} does not exist; make it first")
    assert not (tmp_path / "new").exists()


def test_sweep_returns_what_its_docstring_says(small, tmp_path):
    """The docstring promised '(run, converged, t_settle, final_max_error) and counts'; it
    returns one dict per run of SUMMARY_COLUMNS, in run order, and writes them to out_csv
    with the header; progress may be given as 0 or 1 as well."""
    out = tmp_path / "runs.csv"
    rows = montecarlo.sweep(small, 3, 0, out_csv=out, progress=0)
    assert [r["run"] for r in rows] == [0, 1, 2]
    assert all(tuple(r) == montecarlo.SUMMARY_COLUMNS for r in rows)
    assert out.read_text().count("\n") == 4


# --- paths of the library's writers --------------------------------------------------------

@pytest.fixture(scope="module")
def run2():
    return core.simulate(params.fast(t_final=2.0))


def test_write_refuses_an_empty_path_as_the_command_does(run2, tmp_path, monkeypatch):
    """output.write(r, "") wrote into the current folder (the command refuses --out "")."""
    monkeypatch.chdir(tmp_path)
    _refused(lambda: output.write(run2, ""), "output.write: outdir is an empty path")
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("call, says", [
    (lambda r: output.write(r, None), "output.write: outdir must be a file or folder path (a "
                                      "str or a pathlib.Path): got NoneType"),
    (lambda r: output.write(r, 5), "output.write: outdir must be a file or folder path"),
    (lambda r: output.write(None, "o"), "output.write: result must be an odin.core.Result"),
    (lambda r: output.write(r, "o", figure="fig"), "output.write: figure must be a matplotlib "
                                                   "figure (or None): got str"),
    (lambda r: plots.save(None, ""), "plots.save: stem is an empty path"),
])
def test_the_writers_refuse_what_is_not_a_path_result_or_figure(run2, tmp_path, monkeypatch,
                                                                 call, says):
    """A None path was pathlib's TypeError, a None result an AttributeError, a figure given
    as a string "'str' object has no attribute 'savefig'", plots.save(fig, "") a hidden
    '.png' in the current folder."""
    monkeypatch.chdir(tmp_path)
    _refused(lambda: call(run2), says)
    assert os.listdir(tmp_path) == []


def test_a_library_write_names_its_argument_not_an_option(run2, tmp_path):
    """output.write(r, "afile") said '--out afile: exists and is not a folder'."""
    (tmp_path / "afile").write_text("x")
    _refused(lambda: output.write(run2, tmp_path / "afile"),
             f"output.write: outdir {tmp_path / 'afile'}: exists and is not a folder")


# --- odin.linear ----------------------------------------------------------------------------

def test_linear_validates_and_needs_a_sample_time_for_the_sampled_map():
    """sampled_error_map without a sample time was a TypeError in departures.py;
    error_dynamics with k21 = -1 returned a model; plant(s, nan) a matrix of NaN."""
    pytest.importorskip("control")
    _refused(lambda: linear.sampled_error_map(params.fast()),
             "linear.sampled_error_map needs a sampled-data loop: controller.sample_time is "
             "None")
    _refused(lambda: linear.error_dynamics(params.fast().replace(gains={"k21": -1.0})),
             "gains.k21 must be positive and finite: got -1.0")
    for u0 in (float("nan"), "2"):
        _refused(lambda: linear.plant(params.fast(), u0),
                 f"linear.plant: u0 must be a finite number (m/s for u0, rad for psi0): got "
                 f"{u0!r}")


# --- odin.integrate's classes ---------------------------------------------------------------

@pytest.fixture(scope="module")
def dop():
    if not integrate.available():
        pytest.skip("no C compiler")
    s = params.fast(t_final=1.0)
    lib = loader.library_for(s.solver.saturation, None)
    p = core.parameter_vector(lib, "ode_of", s, s.reference.tau_ud0, 0.0)
    return integrate.dop853(lib, "ode_of"), core.initial_state(lib, s), p


@pytest.mark.parametrize("kw, says", [
    ({"max_steps": -1}, "max_steps must be a whole number >= 0 (0: no limit): got -1"),
    ({"max_steps": 1.5}, "max_steps must be a whole number >= 0 (0: no limit): got 1.5"),
    ({"rtol": "1e-6"}, "rtol and atol must be numbers: got rtol = '1e-6'"),
])
def test_run_refuses_scalars_it_cannot_take(dop, kw, says):
    """max_steps -1 meant no limit silently; 1.5 was a ctypes.ArgumentError, a string rtol
    NumPy's 'ufunc isfinite not supported'."""
    d, x0, p = dop
    args = dict(rtol=1e-8, atol=1e-8)
    args.update(kw)
    tol = {k: args.pop(k) for k in ("rtol", "atol")}
    _refused(lambda: d.run(x0, [0.0, 1.0], p[None, :], [1.0], tol["rtol"], tol["atol"],
                           **args), says, kind=ValueError)


def test_max_steps_zero_is_no_limit_as_documented(dop):
    d, x0, p = dop
    assert d.run(x0, [0.0, 1.0], p[None, :], [1.0], 1e-8, 1e-8, max_steps=0)[3] == 0
    assert d.run(x0, [0.0, 1.0], p[None, :], [1.0], 1e-8, 1e-8, max_steps=1)[3] == 1


def test_choose_refuses_an_unknown_integrator():
    """integrate.choose('output', 'bogus', 'compiled') returned 'bogus'."""
    _refused(lambda: integrate.choose("output", "bogus", "compiled"),
             "solver.integrator must be one of", "got 'bogus'", kind=params.ParameterError)


# --- the summary of a sampled run in which no controller period finished ---------------------

def test_the_controls_summary_says_none_finished_without_warnings():
    """After a sampled run that failed in its first period the summary printed 'peak |tau_u|
    commanded nan N' and NumPy's 'All-NaN slice encountered' twice."""
    s = params.fast(t_final=2.0).replace(controller={"sample_time": 0.01})
    r = sampled.run(s)
    first = dataclasses_replace(r, t=r.t[:1], x=r.x[:1],
                                diag={k: v[:1] for k, v in r.diag.items()},
                                tau_cmd=np.full((1, 2), np.nan), tau_held=r.tau_held[:1],
                                plant_input=np.full((1, 2), np.nan),
                                meas_errors=r.meas_errors[:1], loads=r.loads[:1],
                                complete=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lines = summary.controls_summary(first)
    assert lines[0] == ("peak |tau_u| commanded none (no controller period finished), at the "
                        "plant none (no controller period finished)"), lines
    # a run that did finish periods prints its peaks (odin sim's summary, docs/output.md)
    assert summary.controls_summary(r)[0].startswith("peak |tau_u| commanded 2339.73 N")


def dataclasses_replace(r, **kw):
    import dataclasses
    return dataclasses.replace(r, **kw)


def test_examples_write_one_output_set(tmp_path):
    """The guide's example wrote fig2.png beside the set after output.write, so metadata.json
    did not list it; output.write(..., figure=) makes it one set."""
    r = core.simulate(params.fast(t_final=2.0))
    output.write(r, tmp_path / "mine", figure=plots.fig2(r, plots.title(r.scenario, "x")))
    files = json.loads((tmp_path / "mine" / "metadata.json").read_text())["files"]
    assert set(files) == {"fig2.png", "timeseries.npz", "timeseries.csv",
                          "timeseries.units.csv"}


# --- a review of the change above -----------------------------------------------------------

def test_a_linearization_checks_the_numbers_only():
    """With the full validate, linear.error_dynamics refused gains (47) rejects and warned
    about the run's sampling, which a linearization never uses; it checks what
    odin.gains' analyses check (validate_numbers)."""
    pytest.importorskip("control")
    s = params.fast().replace(gains={"k21": 1700.0, "k22": 1700.0})
    with pytest.raises(params.ParameterError, match=r"condition \(47\)"):
        params.validate(s)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sys_ = linear.error_dynamics(s)
        linear.sampled_error_map(params.fast(dt=0.05).replace(controller={"sample_time": 0.02}))
    assert sys_.nstates > 0


def test_a_schedule_without_a_default_is_made_plain_too():
    """Reference(tau_rd_steps=[[0, 0], [12, 15.96]]) kept the list (the field has no
    default, and was taken for a float): validate refused it as not (time, value) pairs."""
    r = params.Reference(tau_ud0=1875.0, tau_rd_steps=[[0, 0], [12, 15.96]])
    assert r.tau_rd_steps == ((0.0, 0.0), (12.0, 15.96))
    assert params.Reference(tau_ud0=1875.0,
                            tau_rd_steps=np.array([[0, 0], [12, 15.96]])).tau_rd_steps == \
        r.tau_rd_steps
    params.validate_numbers(params.fast().replace(reference=r))


def test_a_number_that_is_no_quantity_is_refused_by_validate():
    """np.timedelta64 was a bare TypeError from inside the conversion."""
    g = params.Gains(k21=np.timedelta64(5, "s"))
    _refused(lambda: params.validate(params.Scenario(gains=g)),
             "gains.k21 must be a number: got np.timedelta64(5,'s')", kind=params.ParameterError)


def test_tune_names_a_bad_argument_before_a_bad_scenario(monkeypatch):
    """As the command did: its options first, then the scenario."""
    monkeypatch.setattr(gains, "build_problem", lambda *a: pytest.fail("reached the solve"))
    bad = params.fast(t_final=2.0).replace(gains={"k21": -5.0})
    _refused(lambda: gains.tune(bad, -1.0, 100.0, 100.0),
             "tau_u_max must be positive and finite: got -1.0")


def test_the_controls_summary_shows_an_infinite_command():
    """Only the NaN rows (no period after them) are left out; an infinite command is shown."""
    s = params.fast(t_final=1.0).replace(controller={"sample_time": 0.01})
    r = sampled.run(s)
    cmd = r.tau_cmd.copy()
    cmd[3, 0] = -np.inf
    line = summary.controls_summary(dataclasses_replace(r, tau_cmd=cmd))[0]
    assert line.startswith("peak |tau_u| commanded inf N"), line


def test_a_shipped_scenario_by_a_bytes_name_and_the_missions_title():
    """A bytes path loaded before scenario_file; the design page printed 'mission
    mission:' as odin sim did (mission.title heads both)."""
    s, m = mission.load_scenario(b"survey")
    assert mission.title(m) == "mission lawnmower 200 m x 100 m, 20 m spacing"
    assert mission.title(mission.Mission(waypoints=((0, 0), (1, 0)))) == "mission"
