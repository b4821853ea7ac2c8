"""odin.lyapunov: the error-space states it builds have exactly the requested errors, and the
V4' it evaluates is the derivative of V4 along trajectories."""
import numpy as np

from odin import core, lyapunov, params
from odin.commands import lyapunov as lyapunov_cmd


def test_error_states_hit_requested_errors(lib, rng):
    s = params.fast(feedback="state")
    errs = lyapunov.sample_errors(rng, 20, 10.0)
    b = s.bounds
    lo, hi = (np.array(v) for v in b.lo_hi())
    th = lo + (hi - lo) * rng.uniform(0.05, 0.95, (20, 3))
    for segment in ("line", "circle"):
        X, P = lyapunov.error_states(lib, s, errs, th, segment)
        D = lib.function("diagnostics_sf").map(20)
        out = D(X.T, P.T)
        names = [n for n, _ in lib.entry["functions"]["diagnostics_sf"]["outputs"]]
        got = dict(zip(names, (np.array(o).T for o in out)))
        np.testing.assert_allclose(got["errors"], errs, atol=1e-9)
        np.testing.assert_allclose(got["tau_hat"], th, rtol=1e-9)  # xi + K m X2 ~ 1e3: roundoff


def test_V4_dot_integrates_to_V4(lib):
    s = params.fast(feedback="state", t_final=2.0, dt=1e-4)
    r = core.simulate(s, lib)
    Vd, V = r.series("cost", "V4_dot"), r.series("cost", "V4")
    h = r.t[1] - r.t[0]
    integral = np.concatenate([[0.0], np.cumsum(h / 3 * (Vd[0:-2:2] + 4 * Vd[1:-1:2] + Vd[2::2]))])
    drop = V[::2] - V[0]
    assert np.max(np.abs(integral - drop)) <= 1e-6 * np.max(np.abs(drop))


def test_cli_runs(capsys):
    assert lyapunov_cmd.main(["-n", "20", "--scales", "1"]) == 0
    out = capsys.readouterr().out
    assert "along the Section 6 run" in out and "circle" in out
