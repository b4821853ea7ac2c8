"""Every validation rule: a bad input gets an error naming the condition and the numbers."""
import dataclasses
import re

import pytest

from odin import params


def bad(**groups):
    return params.paper().replace(**groups)


@pytest.mark.parametrize("field", ["m_RB", "m_A", "J_RB", "J_A", "d_l", "d_r"])
def test_vehicle_positive(field):
    with pytest.raises(params.ParameterError, match=f"vehicle.{field} must be positive.*-1"):
        params.validate(bad(vehicle={field: -1.0}))


@pytest.mark.parametrize("comp", ["Eu", "Ev", "Er"])
def test_bounds_ordered(comp):
    b = params.paper().bounds
    hi = getattr(b, f"tau_{comp}_max")
    with pytest.raises(params.ParameterError, match=rf"bounds \(8\): bounds.tau_{comp}_min < "):
        params.validate(bad(bounds={f"tau_{comp}_min": hi + 1.0}))


def test_condition_10():
    # ||tau_El^max|| = ||(281.25, 150)|| = 318.75 N
    with pytest.raises(params.ParameterError, match=r"condition \(10\) fails: \|tau_ud\| = 300"
                                                    r".*318\.75"):
        params.validate(bad(reference={"tau_ud0": 300.0}))


def test_condition_10_sign_change():
    with pytest.raises(params.ParameterError, match=r"condition \(10\).*changes sign"):
        params.validate(bad(reference={"tau_ud_steps": ((5.0, -1875.0),)}))


def test_condition_47():
    # ||(1500 + 281.25, 1500 + 150)|| = 2427.6 >= 1875
    with pytest.raises(params.ParameterError) as e:
        params.validate(bad(gains={"k21": 1500.0, "k22": 1500.0}))
    msg = str(e.value)
    assert "condition (47) fails" in msg
    lhs = float(re.search(r"\|\| = ([0-9.]+) N", msg).group(1))
    assert lhs == pytest.approx(((1500 + 281.25) ** 2 + (1500 + 150) ** 2) ** 0.5, rel=1e-5)
    assert "1875" in msg


@pytest.mark.parametrize("g", [f.name for f in dataclasses.fields(params.Gains)])
def test_gains_positive(g):
    with pytest.raises(params.ParameterError, match=f"gains.{g} must be positive"):
        params.validate(bad(gains={g: 0.0}))


def test_beta_at_least_two():
    with pytest.raises(params.ParameterError, match=r"Lemma 3.3 needs gains.beta_r1 >= 2: got 1.5"):
        params.validate(bad(gains={"beta_r1": 1.5}))


def test_load_outside_bounds_warns_only():
    s = bad(loads={"tau_Eu": 1000.0})
    with pytest.warns(params.LoadOutsideBoundsWarning, match="tau_Eu = 1000"):
        params.validate(s)


@pytest.mark.parametrize("group,field,value,pattern", [
    ("solver", "feedback", "xx", "solver.feedback must be one of"),
    ("solver", "t_final", -1.0, "solver.t_final must be at least the time resolution"),
    ("solver", "dt", 100.0, "exceeds solver.t_final"),
    ("initial", "observer_init", "middle", "initial.observer_init must be one of"),
    ("reference", "tau_rd_steps", ((1.0, 0.0),), "must start with a step at t = 0"),
    ("reference", "tau_rd_steps", ((0.0, 0.0), (5.0, 1.0), (5.0, 2.0)), "increase strictly"),
    ("reference", "omega_ud", 0.0, "omega_ud must be positive"),
])
def test_other_rules(group, field, value, pattern):
    with pytest.raises(params.ParameterError, match=re.escape(pattern)):
        params.validate(bad(**{group: {field: value}}))


def test_section6_is_valid():
    params.validate(params.paper())
    params.validate(params.fast())


# --- every number finite, sane ranges, sizes (issue: NaN compares false, so (10) and (47)
# "held" and the run failed later as an integrator error blaming the tolerances) -------------

NAN, INF = float("nan"), float("inf")
S6 = params.paper()


@pytest.mark.parametrize("group,field,value,name", [
    ("loads", "tau_Eu", NAN, "loads.tau_Eu"),
    ("loads", "tau_Er", INF, "loads.tau_Er"),
    ("reference", "tau_ud0", NAN, "reference.tau_ud0"),
    ("reference", "tau_ud0", -INF, "reference.tau_ud0"),
    ("reference", "tau_rd_steps", ((0.0, 0.0), (12.0, NAN)), r"reference.tau_rd_steps\[1\]\[1\]"),
    ("reference", "tau_ud_steps", ((5.0, INF),), r"reference.tau_ud_steps\[0\]\[1\]"),
    ("reference", "eta_d0", (0.0, NAN, 0.0), r"reference.eta_d0\[1\]"),
    ("reference", "nu_d0", (INF, 0.0, 0.0), r"reference.nu_d0\[0\]"),
    ("initial", "r_hat0", NAN, "initial.r_hat0"),
    ("initial", "Xhat2_0", (0.0, INF), r"initial.Xhat2_0\[1\]"),
    ("environment", "v_Ecx", NAN, "environment.v_Ecx"),
    ("environment", "tau_Ewave3", INF, "environment.tau_Ewave3"),
    ("weights", "rho2", NAN, "weights.rho2"),
    ("gains", "k3", INF, "gains.k3"),
    ("bounds", "tau_Ev_max", NAN, "bounds.tau_Ev_max"),
    ("vehicle", "d_r", NAN, "vehicle.d_r"),
    ("solver", "rtol", NAN, "solver.rtol"),
])
def test_every_number_finite(group, field, value, name):
    with pytest.raises(params.ParameterError, match=name + r" must be finite: got (nan|-?inf)"):
        params.validate(bad(**{group: {field: value}}))


@pytest.mark.parametrize("field,value", [("rtol", 1.0), ("rtol", 0.05), ("atol", 1e-15),
                                         ("rtol", 0.0), ("atol", -1e-8)])
def test_tolerances_in_range(field, value):
    with pytest.raises(params.ParameterError,
                       match=rf"solver.{field} must lie in \[1e-14, 0.01\].*got {value}"):
        params.validate(bad(solver={field: value}))


def test_tolerance_range_ends_accepted():
    params.validate(bad(solver={"rtol": 1e-2, "atol": 1e-14}))


@pytest.mark.parametrize("value", [0, -5, 2.5, True, 10 ** 15 + 1, 10 ** 20])
def test_max_num_steps_integer_in_range(value):
    # at most 1e15 as every other number (docs/reliability.md): 1e20 would not even fit the
    # C integrators' 64-bit step counter
    with pytest.raises(params.ParameterError, match=r"solver.max_num_steps must be an integer "
                                                    r"in \[1, 1e15\]"):
        params.validate(bad(solver={"max_num_steps": value}))


def test_max_num_steps_range_ends_accepted():
    for value in (1, 10 ** 15):
        params.validate(bad(solver={"max_num_steps": value}))


def test_weights_that_overflow_W_rejected():
    with pytest.raises(params.ParameterError, match=r"weights.rho1 must be at most 1e\+15.*"
                                                    r"got 1e\+308"):
        params.validate(bad(weights={"rho1": 1e308}))
    with pytest.raises(params.ParameterError, match=r"weights.rho3 must lie in \[1e-12, 1e\+12\]"
                                                    r".*got 1e\+13"):
        params.validate(bad(weights={"rho3": 1e13}))
    with pytest.raises(params.ParameterError, match=r"weights.rho2 must lie in \[1e-12"):
        params.validate(bad(weights={"rho2": 1e-13}))


def test_sample_cap_names_numbers_and_memory():
    # 60 s / 1e-9 s = 6e10 samples at 2 kB each = 120 TB
    with pytest.raises(params.ParameterError) as e:
        params.validate(bad(solver={"dt": 1e-9}))
    msg = str(e.value)
    assert "6e+10 output samples" in msg and "1,000,000" in msg and "120 TB" in msg
    with pytest.raises(params.ParameterError, match=r"1e\+12 output samples"):
        params.validate(bad(solver={"t_final": 1e12, "dt": 1.0}))


def test_switches_closer_than_resolution_rejected():
    steps = ((0.0, 0.0), (12.0, 16.0), (12.0 + 1e-13, 10.0))
    with pytest.raises(params.ParameterError, match=r"reference.tau_rd_steps at t = "
                                                    r"12.0000000000001 s is [0-9.e-]+ s after "
                                                    r"reference.tau_rd_steps at t = 12.0 s"):
        params.validate(bad(reference={"tau_rd_steps": steps}))
    with pytest.raises(params.ParameterError, match=r"solver.t_final at t = 60.0 s .* after "
                                                    r"reference.tau_ud_steps"):
        params.validate(bad(reference={"tau_ud_steps": ((60.0 - 1e-12, 1900.0),)}))


def test_switches_just_resolvable_simulate():
    """Two switches 1e-6 s apart (above the resolution) run; the tau_rd sample between them
    is kept."""
    from odin import core
    steps = ((0.0, 0.0), (1.0, 16.0), (1.0 + 1e-6, 10.0))
    r = core.simulate(bad(reference={"tau_rd_steps": steps}, solver={"t_final": 2.0}))
    assert r.complete and 1.0 + 1e-6 in r.t.tolist()


def test_magnitude_cap():
    # products of a few parameters must stay inside the double range: 1e300 N is refused
    with pytest.raises(params.ParameterError, match=r"loads.tau_Ev must be at most 1e\+15 in "
                                                    r"magnitude.*got 1e\+300"):
        params.validate(bad(loads={"tau_Ev": 1e300}))
    with pytest.raises(params.ParameterError, match=r"reference.tau_ud_steps\[0\]\[1\] must "
                                                    r"be at most 1e\+15"):
        params.validate(bad(reference={"tau_ud_steps": ((5.0, -1e16),)}))


def test_vehicle_at_least_a_microunit():
    # the model divides by m = m_RB + m_A and J = J_RB + J_A: 1e-300 kg overflowed in gains check
    with pytest.raises(params.ParameterError, match=r"vehicle.m_A must be positive and finite "
                                                    r"\(at least 1e-06.*got 1e-300"):
        params.validate_numbers(bad(vehicle={"m_A": 1e-300}))
