"""Every validation rule: a bad input gets an error naming the condition and the numbers."""
import dataclasses
import re

import pytest

from odin import params


def bad(**groups):
    return params.section6().replace(**groups)


@pytest.mark.parametrize("field", ["m_RB", "m_A", "J_RB", "J_A", "d_l", "d_r"])
def test_vehicle_positive(field):
    with pytest.raises(params.ParameterError, match=f"vehicle.{field} must be positive.*-1"):
        params.validate(bad(vehicle={field: -1.0}))


@pytest.mark.parametrize("comp", ["Eu", "Ev", "Er"])
def test_bounds_ordered(comp):
    b = params.section6().bounds
    hi = getattr(b, f"tau_{comp}_max")
    with pytest.raises(params.ParameterError, match=rf"bounds \(8\): tau_{comp}_min < "):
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
    with pytest.raises(params.ParameterError, match=r"Lemma 3.3 needs beta_r1 >= 2: got 1.5"):
        params.validate(bad(gains={"beta_r1": 1.5}))


def test_load_outside_bounds_warns_only():
    s = bad(loads={"tau_Eu": 1000.0})
    with pytest.warns(params.LoadOutsideBoundsWarning, match="tau_Eu = 1000"):
        params.validate(s)


@pytest.mark.parametrize("group,field,value,pattern", [
    ("solver", "feedback", "xx", "solver.feedback must be one of"),
    ("solver", "t_final", -1.0, "solver.t_final must be positive"),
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
    params.validate(params.section6())
    params.validate(params.fast())
