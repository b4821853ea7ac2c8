"""odin.linear: python-control models of the closed loop, the plant and the sampled-data loop."""
import math

import numpy as np
import pytest

from conftest import extra_reason   # noqa: E402

control = pytest.importorskip("control", reason=extra_reason("control", "control"))

from odin import gains, linear, loader, params   # noqa: E402


@pytest.fixture(scope="module", params=["output", "state"])
def fast(request):
    s = params.fast(feedback=request.param)
    return s, linear.error_dynamics(s)


def test_poles_are_the_gains_check_eigenvalues(fast):
    """The slowest pole is the eigenvalue odin.gains check prints (its own computation), and
    every pole is stable."""
    s, sys = fast
    lam = sys.poles()
    slow = lam[np.argmax(lam.real)]
    g = gains.local_modes(loader.library(), s)["line"]["eigenvalue"]
    assert abs(slow - g) < 1e-9 * abs(g)
    assert np.all(lam.real < 0)
    assert sys.ninputs == 3 and sys.noutputs == 2
    assert sys.nstates == len(lam) == (12 if s.solver.feedback == "output" else 9)


def test_constant_loads_give_no_steady_position_error(fast):
    """The observers reject constant loads: the DC gain from tau_E to X1e is zero, while the
    loads do move the position error at other frequencies."""
    _, sys = fast
    assert np.abs(control.dcgain(sys)).max() < 1e-12
    G = sys(0.3j)   # rad/s, near the slow mode
    assert np.abs(G).max() > 1e-4


@pytest.mark.parametrize("mode, Ts", [("output", 0.004), ("state", 0.002)])
def test_sample_system_matches_the_sampled_data_loop(mode, Ts):
    """control.sample_system(error_dynamics, Ts) (zero-order hold, poles exp(lambda Ts)) against
    the linearized period map of odin.sampled: each slow pole has a sampled-data multiplier
    that differs by O((lambda Ts)^2) (the hold makes the rate first order in Ts), so halving
    Ts divides the difference by 4."""
    s = params.fast(feedback=mode)
    sys = linear.error_dynamics(s)
    lam = sys.poles()
    slow = lam[np.argsort(-lam.real)][:3]
    diffs = []
    for h in (Ts, Ts / 2):
        d = control.sample_system(sys, h)
        m = linear.sampled_error_map(s.replace(controller={"sample_time": h, "substeps": 2}))
        assert m.dt == h and np.abs(m.poles()).max() < 1
        z = d.poles()
        diffs.append(np.array([np.min(np.abs(m.poles() - zz))
                               for zz in z[np.argsort(-np.abs(z))][:3]]))
        assert np.allclose(np.sort(np.abs(z))[-3:], np.sort(np.abs(np.exp(slow * h))),
                           rtol=1e-12)
    assert np.all(diffs[0] < 50 * (np.abs(slow) * Ts) ** 2)
    ratio = diffs[0] / diffs[1]
    assert np.all(np.abs(ratio / 4 - 1) < 0.2), ratio


def test_plant_linearization_about_steady_motion():
    """Model (7) about u = u0, v = r = 0, heading psi0, by hand: x' = u cos psi - v sin psi,
    y' = u sin psi + v cos psi, psi' = r, m u' = m v r - d_l u + tau_u,
    m v' = -m u r - d_l v, J r' = -d_r r + tau_r."""
    s = params.paper()
    v = s.vehicle
    u0, psi0 = 3.7, 0.3
    P = linear.plant(s, u0=u0, psi0=psi0)
    m, J = v.m_RB + v.m_A, v.J_RB + v.J_A
    A = np.zeros((6, 6))
    A[0, 2], A[0, 3], A[0, 4] = -u0 * math.sin(psi0), math.cos(psi0), -math.sin(psi0)
    A[1, 2], A[1, 3], A[1, 4] = u0 * math.cos(psi0), math.sin(psi0), math.cos(psi0)
    A[2, 5] = 1.0
    A[3, 3] = -v.d_l / m
    A[4, 4], A[4, 5] = -v.d_l / m, -u0
    A[5, 5] = -v.d_r / J
    B = np.zeros((6, 2))
    B[3, 0], B[5, 1] = 1 / m, 1 / J
    np.testing.assert_allclose(P.A, A, atol=1e-14)
    np.testing.assert_allclose(P.B, B, atol=1e-15)
    assert P.input_labels == ["tau_u", "tau_r"] and P.output_labels[:3] == ["x", "y", "psi"]
