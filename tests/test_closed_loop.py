"""Closed-loop behaviour the theory guarantees (Theorem 4.1) on the Section 6 scenario."""
import threading

import numpy as np
import pytest

from conftest import ATOL_TRAJECTORY, TRACKING_TOL
from odin import core, params
from odin.commands import sim as sim_cmd


def assert_estimates_within_bounds(r):
    """Theorem 4.1, item 2: every estimate inside [min, max] at every output sample."""
    b = r.scenario.bounds
    for i, comp in enumerate(("Eu", "Ev", "Er")):
        col = r.diag["tau_hat"][:, i]
        lo, hi = getattr(b, f"tau_{comp}_min"), getattr(b, f"tau_{comp}_max")
        assert lo <= col.min() and col.max() <= hi, (comp, col.min(), col.max(), lo, hi)


@pytest.mark.parametrize("feedback", ["state", "output"])
def test_fast_preset_tracks_within_60s(feedback, lib):
    """With K2 = 600 I, which satisfies (47), every tracking error is below 1e-3 at t = 60 s."""
    s = params.fast(feedback=feedback)
    params.validate(s)
    r = core.simulate(s, lib)
    assert r.complete and r.t[-1] == pytest.approx(60.0)
    assert np.abs(r.diag["errors"][-1]).max() < TRACKING_TOL
    assert_estimates_within_bounds(r)
    # the estimates converge to the true loads (Lemma 3.1 / 3.2)
    assert np.abs(r.diag["tau_tilde"][-1]).max() < 1e-4


@pytest.mark.parametrize("init", params.OBSERVER_INIT)
@pytest.mark.parametrize("feedback", ["state", "output"])
def test_paper_gains_estimates_within_bounds(feedback, init, lib):
    s = params.paper(feedback=feedback).replace(initial={"observer_init": init})
    assert_estimates_within_bounds(core.simulate(s, lib))


def test_centre_initialization_starts_at_centre(lib):
    s = params.paper()
    r = core.simulate(s.replace(solver={"t_final": 1.0}), lib)
    b = s.bounds
    centre = [(b.tau_Eu_min + b.tau_Eu_max) / 2, (b.tau_Ev_min + b.tau_Ev_max) / 2,
              (b.tau_Er_min + b.tau_Er_max) / 2]
    np.testing.assert_allclose(r.diag["tau_hat"][0], centre, rtol=1e-14)
    np.testing.assert_allclose(r.diag["sigma_args"][0], 0.0, atol=1e-12)


def test_reference_switches_to_circle(lib):
    """tau_rd = 1.33 J after 12 s: r_d tends to tau_rd/d_r; on the circle the Coriolis terms of
    (9) couple surge and sway, m v_d r_d - d_l u_d + tau_ud = 0 and m u_d r_d + d_l v_d = 0, so
    u_d tends to tau_ud d_l / (d_l^2 + m^2 r_d^2)."""
    s = params.paper(t_final=60.0)
    r = core.simulate(s, lib)
    v = s.vehicle
    assert np.abs(r.state("r_d")[r.t <= 12.0]).max() < 1e-15  # straight line until 12 s
    assert r.state("r_d")[-1] == pytest.approx(1.33 * v.J / v.d_r, rel=1e-6)
    rd = 1.33 * v.J / v.d_r
    u_ss = 10 * v.m * v.d_l / (v.d_l**2 + (v.m * rd) ** 2)
    assert r.state("u_d")[-1] == pytest.approx(u_ss, rel=1e-6)
    assert r.state("v_d")[-1] == pytest.approx(-v.m * u_ss * rd / v.d_l, rel=1e-6)


def test_smooth_surge_change_is_tracked(lib):
    """A commanded change of tau_ud, smoothed by the prefilter, is tracked: tau_ud'' exists and
    the fast gains keep every error below 1e-3 at the end."""
    s = params.fast(feedback="state", t_final=60.0)
    s = s.replace(reference={"tau_ud_steps": ((20.0, 2500.0),), "omega_ud": 1.0})
    params.validate(s)
    r = core.simulate(s, lib)
    tud = r.state("tau_ud")
    assert tud[0] == pytest.approx(s.reference.tau_ud0)
    assert tud[-1] == pytest.approx(2500.0, rel=1e-6)
    assert np.all(np.diff(tud) >= -1e-9)  # monotone step response
    assert np.abs(r.diag["errors"][-1]).max() < TRACKING_TOL


def test_compiled_and_serialized_trajectories_agree(lib, lib_serialized):
    s = params.paper(t_final=20.0)
    a = core.simulate(s, lib)
    b = core.simulate(s, lib_serialized)
    assert a.x.shape == b.x.shape
    scale = np.maximum(np.abs(b.x).max(axis=0), 1.0)
    assert np.max(np.abs(a.x - b.x) / scale) < ATOL_TRAJECTORY


def test_deterministic(lib):
    s = params.paper()
    a, b = core.simulate(s, lib), core.simulate(s, lib)
    np.testing.assert_array_equal(a.x, b.x)


def test_default_run_observer_errors_small_after_30s(lib):
    """Section 6 default (output feedback, centre initialization): X2~, r~, tau~_El, tau~_Er are
    below 1e-4 from t = 30 s on (Lemma 3.2's convergence)."""
    r = core.simulate(params.paper(), lib)
    obs = np.abs(np.column_stack([r.diag["state_tilde"], r.diag["tau_tilde"]]))
    assert obs[r.t >= 30.0].max() < 1e-4


def test_integrator_failure_keeps_computed_samples(lib, tmp_path, capsys, monkeypatch):
    """A failing integration raises SimulationError naming the time and the state, and every
    sample computed before it is kept (the failing segment is retried sample by sample); the
    CLI still writes them and exits 1. The failure is injected: CVODES is made to give up
    from t = 20 s on."""
    import casadi
    from odin import integrate, sim
    real = casadi.integrator
    # the failure is injected into CVODES: every run of this test is a CVODES run
    monkeypatch.setattr(integrate, "choose", lambda *a: "cvodes")

    def failing(name, solver, f, t0, tout, opts):
        integ = real(name, solver, f, t0, tout, opts)
        if max(tout) <= 20.0:
            return integ

        def call(**kw):
            raise RuntimeError("CVode returned \"CV_TOO_MUCH_WORK\" (injected)")
        return call

    monkeypatch.setattr(casadi, "integrator", failing)
    monkeypatch.setattr(core, "_INTEGRATORS", threading.local())   # an empty cache
    with pytest.raises(core.SimulationError, match=r"failed after t = 20 s.*x=.*injected") as e:
        core.simulate(params.paper(), lib)
    r = e.value.result
    assert not r.complete and r.t[-1] == pytest.approx(20.0) and len(r.t) == 401
    monkeypatch.setattr(casadi, "integrator", real)
    monkeypatch.setattr(core, "_INTEGRATORS", threading.local())   # an empty cache
    ok = core.simulate(params.paper(t_final=20.0), lib)
    # the kept samples are right (restarting at every sample costs a little accuracy)
    scale = np.maximum(np.abs(ok.x).max(axis=0), 1.0)
    assert np.max(np.abs(r.x - ok.x) / scale) < 1e-6
    monkeypatch.setattr(casadi, "integrator", failing)
    assert sim_cmd.main(["--no-plot", "--out", str(tmp_path / "o")]) == 1
    assert (tmp_path / "o" / "timeseries.csv").is_file()
    assert "CVODES failed after t = 20 s" in capsys.readouterr().err
    monkeypatch.setattr(core, "_INTEGRATORS", threading.local())   # an empty cache
