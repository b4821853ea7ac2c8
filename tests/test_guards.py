"""Checks of validation, scenario files, output precision and Monte Carlo rows that the
mutation run found unguarded; each expected value comes from the documented rule, not from
the code under test."""
import csv
import math

import numpy as np
import pytest

from odin import core, montecarlo, output, params, scenario


def test_condition_47_holds_for_every_commanded_tau_ud():
    """(47) must hold for every value tau_ud takes (the design needs it at every instant):
    the fast preset satisfies it at 1875 N (||(600 + 281.25, 600 + 150)|| = 1157.2 N), a
    later command of 1100 N does not, while (10) still holds there: the error names (47)."""
    s = params.fast().replace(reference={"tau_ud_steps": ((30.0, 1100.0),)})
    lhs = math.hypot(600 + 281.25, 600 + 150)            # Bounds of Section 6: 1.5 m, 0.8 m
    assert 1100.0 < lhs
    with pytest.raises(params.ParameterError, match=r"\(47\)"):
        params.validate(s)
    params.validate(params.fast().replace(reference={"tau_ud_steps": ((30.0, 2000.0),)}))


def test_scenario_file_without_preset_starts_from_the_paper(tmp_path):
    """README: a scenario file names its preset; without one it starts from the paper's
    Section 6 values (K2 = I), not from the fast preset (K2 = 600 I)."""
    f = tmp_path / "s.toml"
    f.write_text("[gains]\nk3 = 4.0\n")
    s = scenario.load(f)
    assert (s.gains.k21, s.gains.k22) == (1.0, 1.0)


def test_csv_keeps_twelve_significant_digits(tmp_path):
    """timeseries.csv holds the same numbers as timeseries.npz to 12 significant digits."""
    r = core.simulate(params.fast(t_final=1.0, dt=0.25))
    output.write_files(r, tmp_path)
    npz = np.load(tmp_path / "timeseries.npz")
    rows = list(csv.DictReader(open(tmp_path / "timeseries.csv")))
    for name in ("x", "tau_hat_Eu", "V_Sigma"):
        a = np.array([float(row[name]) for row in rows])
        assert np.allclose(a, npz[name], rtol=1e-11, atol=0), name


def test_monte_carlo_row_counts_excursions_below_and_above_the_bounds():
    """max_bound_excursion = the largest distance of an estimate outside its bounds (8), on
    either side: synthetic extremes 0.5 N below tau_Eu_min and 0.25 N above tau_Ev_max."""
    s = params.fast(t_final=1.0)
    (lo, hi) = (np.array(v) for v in s.bounds.lo_hi())
    grid = np.array([0.0, 0.5, 1.0])
    emax = np.zeros((1, 3))
    mid = (lo + hi) / 2
    for thmin, thmax, want in ((lo - [0.5, 0, 0], mid, 0.5), (mid, hi + [0, 0.25, 0], 0.25),
                               (lo, hi, 0.0)):
        row = montecarlo._rows([s], grid, emax, thmin[None], thmax[None], np.zeros((1, 2)),
                               np.zeros((1, 2)), mid[None], mid[None])[0]
        assert row["max_bound_excursion"] == pytest.approx(want, abs=1e-12)


def test_a_nan_estimate_is_not_read_as_no_excursion():
    """A NaN among the estimates makes max_bound_excursion NaN, not 0 (Python's max(0.0, nan)
    is 0.0), in a Monte Carlo row and in metrics.bound_excursion; a NaN among the second
    half's estimates makes max_estimate_error NaN, on either side of the load."""
    s = params.fast(t_final=1.0)
    (lo, hi) = (np.array(v) for v in s.bounds.lo_hi())
    mid = (lo + hi) / 2
    nan = np.array([math.nan, mid[1], mid[2]])
    grid, emax = np.array([0.0, 0.5, 1.0]), np.zeros((1, 3))

    def row(thmin, thmax, tlmin, tlmax):
        return montecarlo._rows([s], grid, emax, thmin[None], thmax[None], np.zeros((1, 2)),
                                np.zeros((1, 2)), tlmin[None], tlmax[None])[0]

    for thmin, thmax in ((nan, mid), (mid, nan)):
        assert math.isnan(row(thmin, thmax, mid, mid)["max_bound_excursion"])
    for tlmin, tlmax in ((nan, mid), (mid, nan)):
        assert math.isnan(row(mid, mid, tlmin, tlmax)["max_estimate_error"])
    assert row(mid, mid, mid, mid)["max_bound_excursion"] == 0.0
    from odin import metrics
    assert math.isnan(metrics.bound_excursion(lo, hi, np.array([mid, nan])))
    assert metrics.bound_excursion(lo, hi, np.array([mid, hi + [0, 0, 2.0]])) == 2.0


def test_a_nan_diagnostic_in_the_cvodes_sweep_is_reported_not_summarized(monkeypatch):
    """The mapped CVODES pipeline reduces the estimates with CasADi's mmin and mmax, which
    pass over a NaN (all NaN gives +inf and -inf, an excursion of 0): estimates that are NaN
    at every sample made a row of 'ok' with no excursion. Now such a run is an integrator
    failure naming the diagnostics, as a non-finite state is."""
    import casadi as ca

    from odin import loader
    lib = loader.library("tanh", "compiled")
    real = lib.function("diagnostics_of")
    k = [n for n, _ in lib.entry["functions"]["diagnostics_of"]["outputs"]].index("tau_hat")
    ins = [ca.MX.sym(real.name_in(i), real.sparsity_in(i)) for i in range(real.n_in())]
    outs = list(real(*ins))
    outs[k] = outs[k] + ca.sqrt(-1 - ca.fabs(ins[0][0]))         # NaN at every sample
    poisoned = ca.Function("diagnostics_of", ins, outs)
    monkeypatch.setattr(lib, "function",
                        lambda name: poisoned if name == "diagnostics_of" else
                        loader.Library.function(lib, name))
    monkeypatch.setattr(loader, "library", lambda *a, **kw: lib)
    monkeypatch.setattr(montecarlo, "_WORKER", {})
    base = params.fast().replace(solver={"t_final": 1.0, "dt": 0.5, "integrator": "cvodes"})
    rows = montecarlo.run_chunk(montecarlo._as_dict(base), [0, 1], 0, 5.0, False, "tanh",
                                "auto")
    assert [r["status"] for r in rows] == ["integrator failure: non-finite diagnostics"] * 2


def test_an_excursion_is_never_negative_zero():
    """A bound of exactly 0 and a value of -0.0 made np.max give -0.0 (Python's max gave
    0.0): the excursion, none, is +0.0, so the CSV's bytes do not depend on a zero's sign."""
    from odin import metrics
    got = metrics.bound_excursion([-1.0, -1.0, -1.0], [0.0, 1.0, 1.0],
                                  np.array([[-0.5, 0.0, 0.0], [-0.0, 0.0, 0.0]]))
    assert got == 0.0 and math.copysign(1.0, got) == 1.0
