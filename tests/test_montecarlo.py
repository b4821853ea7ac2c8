"""odin.montecarlo: per-run draws independent of N, summaries equal to a full simulation of the
same run, the Dask path gives the same table as the local one, and bad input is refused."""
import csv
import math

import os
import pathlib
import re

import numpy as np
import pytest
from conftest import extra_reason

from odin import core, integrate, loader, montecarlo, params
from odin.commands import montecarlo as montecarlo_cmd

BASE = params.fast().replace(solver={"t_final": 20.0, "dt": 0.1, "rtol": 1e-8, "atol": 1e-8})


def _rows(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_draws_do_not_depend_on_n(tmp_path):
    a = montecarlo.sweep(BASE, 12, seed=3, chunk=5, out_csv=tmp_path / "a.csv", progress=False)
    montecarlo.sweep(BASE, 7, seed=3, chunk=4, out_csv=tmp_path / "b.csv", progress=False)
    assert _rows(tmp_path / "a.csv")[:7] == _rows(tmp_path / "b.csv")
    assert [r["run"] for r in a] == list(range(12))
    # heading drawn over [-3 pi, 3 pi], positions inside the disc
    assert all(abs(r["psi0"]) <= 3 * math.pi and math.hypot(r["x0"], r["y0"]) <= 50 for r in a)
    # Theorem 4.1 item 2 on every run: no estimate ever leaves its bounds
    assert all(r["max_bound_excursion"] == 0.0 for r in a)


def test_summary_matches_full_simulation(tmp_path):
    """The mapped pipeline's summary of run i equals what core.simulate of the same scenario
    gives (a different code path: per-sample diagnostics in numpy)."""
    montecarlo.sweep(BASE, 4, seed=5, chunk=4, out_csv=tmp_path / "s.csv", progress=False)
    rows = _rows(tmp_path / "s.csv")
    draws = montecarlo.Draws(BASE, 5, 50.0, False)
    for i in (0, 3):
        r = core.simulate(draws.scenario(i))
        e = np.abs(r.diag["errors"]).max(axis=1)
        peak = np.abs(r.diag["tau"]).max(axis=0)
        assert float(rows[i]["peak_tau_u"]) == pytest.approx(peak[0], rel=1e-6)
        assert float(rows[i]["peak_tau_r"]) == pytest.approx(peak[1], rel=1e-6)
        assert float(rows[i]["final_max_error"]) == pytest.approx(e[-1], rel=1e-4, abs=1e-9)
        above = np.nonzero(e >= montecarlo.TOL)[0]
        conv = len(above) == 0 or above[-1] + 1 < len(e)
        assert (rows[i]["converged"] == "True") == conv


def test_dask_local_cluster_same_table(tmp_path):
    distributed = pytest.importorskip("dask.distributed",
                                      reason=extra_reason("dask", "dask.distributed"))
    montecarlo.sweep(BASE, 10, seed=7, chunk=3, out_csv=tmp_path / "local.csv", progress=False)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        montecarlo.sweep(BASE, 10, seed=7, chunk=3, scheduler=client,
                         out_csv=tmp_path / "dask.csv", progress=False)
    assert _rows(tmp_path / "local.csv") == _rows(tmp_path / "dask.csv")


def test_a_dask_task_runs_on_one_thread(monkeypatch):
    """On Dask, the workers and their threads are the parallelism: each task (a chunk) runs
    its runs on one thread, so a worker of one thread uses one core (a chunk on every core
    made a '1-worker' cluster use both cores, and two workers no faster: efficiency 0.58);
    without Dask a chunk uses every core."""
    distributed = pytest.importorskip("dask.distributed",
                                      reason=extra_reason("dask", "dask.distributed"))
    seen = []
    real = montecarlo._integrate_dop853

    def spy(lib, scen, threads=None):
        seen.append(montecarlo._threads(len(scen), threads))
        return real(lib, scen, threads)
    monkeypatch.setattr(montecarlo, "_integrate_dop853", spy)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        montecarlo.sweep(BASE, 8, seed=7, chunk=4, scheduler=client, progress=False)
    assert seen == [1, 1]
    seen.clear()
    montecarlo.sweep(BASE, 8, seed=7, chunk=8, progress=False)
    assert seen == [min(8, os.cpu_count())]


def test_cli_sweep_and_rerun(tmp_path, capsys):
    assert montecarlo_cmd.main(["-n", "6", "--horizon", "10", "--out", str(tmp_path),
                            "--no-progress", "--worst", "2"]) == 0
    out = capsys.readouterr().out
    assert "6 runs in" in out and "--rerun" in out
    assert (tmp_path / "summary.csv").is_file() and (tmp_path / "montecarlo.png").is_file()
    assert montecarlo_cmd.main(["-n", "6", "--horizon", "10", "--rerun", "2",
                            "--out", str(tmp_path / "r2")]) == 0
    assert (tmp_path / "r2" / "timeseries.npz").is_file()
    # the re-run reproduces the sweep's run 2
    row = _rows(tmp_path / "summary.csv")[2]
    data = np.load(tmp_path / "r2" / "timeseries.npz")
    assert data["x"][0] == pytest.approx(float(row["x0"]))
    assert data["psi"][0] == pytest.approx(float(row["psi0"]))


def _mc_namespace(argv):
    p = montecarlo_cmd.cli.command_parser("odin montecarlo", "montecarlo", "")
    montecarlo_cmd.configure(p)
    return vars(p.parse_args(argv))


def test_rerun_command_repeats_every_option(tmp_path, capsys):
    """The re-run command printed for a worst case parses back to the sweep's own options,
    every one that can change a number (all but montecarlo_cmd.RERUN_FREE), values exact;
    and running it uses them (the gain and the integrator of its metadata)."""
    import json
    import shlex
    argv = ["-n", "3", "--seed", "4", "--t-final", "5.123456789", "--dt", "0.05",
            "--rtol", "1.5e-9", "--atol", "2.5e-9", "--gain", "k4=9.123456789",
            "--gain", "k3=2", "--integrator", "adams", "--backend", "compiled",
            "--radius", "30.25", "--chunk", "2", "--worst", "1"]
    out = tmp_path / "sweep"
    assert montecarlo_cmd.main(argv + ["--out", str(out), "--no-progress", "--no-plot"]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if "re-run:" in ln)
    words = shlex.split(line.split("re-run:", 1)[1])
    assert words[:2] == ["odin", "montecarlo"]
    again, first = _mc_namespace(words[2:]), _mc_namespace(argv)
    for k in first:
        if k not in montecarlo_cmd.RERUN_FREE and not k.startswith("_"):
            assert again[k] == first[k], k
    rerun_out = pathlib.Path(again["out"])
    assert montecarlo_cmd.main(words[2:]) == 0
    meta = json.loads((rerun_out / "metadata.json").read_text())
    assert meta["scenario"]["gains"]["k4"] == 9.123456789
    assert meta["scenario"]["solver"]["integrator"] == "adams"
    # the other options, switches, repeated and quoted ones (parsed only)
    import argparse
    argv = ["--vary-gains", "--scenario", "my dir/x.toml", "--sample-time", "0.01",
            "--substeps", "3", "--departure", "sensors.sigma_x=0.1", "--draw",
            "model_error.d_l=0.7:1.3", "--plant", "full", "--feedback",
            "state", "--saturation", "tanh", "--format", "netcdf", "--scheduler", "tcp://h:1"]
    first = _mc_namespace(argv)
    again = _mc_namespace(shlex.split(montecarlo_cmd._rerun_options(argparse.Namespace(**first))))
    for k in first:
        if k not in montecarlo_cmd.RERUN_FREE and not k.startswith("_"):
            assert again[k] == first[k], k


@pytest.mark.parametrize("args,msg", [(["-n", "0"], "-n must be >= 1: got 0"),
                                      (["--rerun", "9", "-n", "3"], "--rerun 9 is not a run"),
                                      (["--radius", "-1"], "--radius must be > 0")])
def test_cli_bad_input(args, msg, capsys, tmp_path):
    assert montecarlo_cmd.main(args + ["--out", str(tmp_path)]) == 2
    assert msg in capsys.readouterr().err


def test_cli_scheduler_address(tmp_path, capsys):
    """--scheduler ADDRESS connects to a running cluster and writes the local table."""
    distributed = pytest.importorskip("dask.distributed",
                                      reason=extra_reason("dask", "dask.distributed"))
    args = ["-n", "5", "--horizon", "10", "--seed", "11", "--no-progress", "--chunk", "2"]
    assert montecarlo_cmd.main(args + ["--out", str(tmp_path / "local")]) == 0
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        assert montecarlo_cmd.main(args + ["--out", str(tmp_path / "dask"), "--scheduler",
                                       cluster.scheduler_address]) == 0
    assert _rows(tmp_path / "local" / "summary.csv") == _rows(tmp_path / "dask" / "summary.csv")


def test_runs_cvodes_finished_count_as_finished(tmp_path, monkeypatch, capsys):
    """Under auto a run that dop853 stops (here every run: its batch made to report the
    stiffness code) is run again alone by CVODES, its status 'ok (cvodes; ...)': the
    command counts such rows as finished runs (exit 0, a complete set, none failed), not as
    integrator failures."""
    import json
    from odin import integrate
    real = integrate.Dop853.batch

    def stiff(self, *a, **k):
        xout, st, codes = real(self, *a, **k)
        return xout, st, np.full_like(codes, integrate.STIFF)
    monkeypatch.setattr(integrate.Dop853, "batch", stiff)
    out = tmp_path / "mc"
    assert montecarlo_cmd.main(["-n", "2", "--t-final", "5", "--backend", "compiled",
                                "--no-plot", "--no-progress", "--out", str(out)]) == 0
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["runs_failed"] == 0 and meta["rows_written"] == 2
    rows = _rows(out / "summary.csv")
    assert all(r["status"].startswith("ok (cvodes; dop853: the loop is stiff") for r in rows)
    assert "integrator failures" not in capsys.readouterr().out


def test_the_full_plant_feels_the_drawn_loads(tmp_path):
    """--plant full: the full model (1) feels [environment]'s equivalent load, not [loads],
    so the drawn loads did nothing while the rows listed them (and max_estimate_error was
    the drawn load minus the environment's 125 N). Now each run's environment carries its
    drawn load through the wind (current and waves kept), and every row equals the reduced
    plant's with the same draws (the full model is the reduced one with tau_E = D v_Ec +
    tau_Ewind + tau_Ewave, docs/errata.md, Eq. (5))."""
    base = BASE.replace(solver={"plant": "full", "t_final": 30.0})
    draws = montecarlo.Draws(base, 3, 50.0, False)
    for i in range(4):
        s = draws.scenario(i)
        T, L = s.true_loads(), s.loads
        assert (T.tau_Eu, T.tau_Ev, T.tau_Er) == pytest.approx((L.tau_Eu, L.tau_Ev, L.tau_Er),
                                                               rel=1e-12)
        assert s.environment.v_Ecx == base.environment.v_Ecx        # the current kept
        assert not 124 < L.tau_Eu < 126 or i > 0       # drawn, not the default 125 N
    montecarlo.sweep(base, 3, seed=3, chunk=3, out_csv=tmp_path / "f.csv", progress=False)
    montecarlo.sweep(base.replace(solver={"plant": "reduced"}), 3, seed=3, chunk=3,
                     out_csv=tmp_path / "r.csv", progress=False)
    for full, red in zip(_rows(tmp_path / "f.csv"), _rows(tmp_path / "r.csv")):
        assert full["converged"] == red["converged"]
        for key in ("final_max_error", "max_estimate_error", "peak_tau_u"):
            assert float(full[key]) == pytest.approx(float(red[key]), rel=1e-6, abs=1e-9), key


@pytest.mark.parametrize("feedback", ["output", "state"])
def test_initial_states_of_many_scenarios_at_once(feedback):
    """core.initial_states (the sweep's: the observers' centres of every run in one call)
    gives each run what the generated observer_centre gives for that run alone, called here
    directly with the run's own measurements and parameters; an observer started at zero
    keeps the zeros (and the output-feedback observer's initial values)."""
    lib = loader.library()
    draws = montecarlo.Draws(params.fast(feedback=feedback), 11, 50.0, True)
    scen = [draws.scenario(i) for i in range(5)]
    scen[2] = scen[2].replace(initial={"observer_init": "zero", "Xhat2_0": (0.3, -0.2),
                                       "r_hat0": 0.05})
    X = core.initial_states(lib, scen)
    sfx = params.SUFFIX[feedback]
    xnames = lib.names(f"ode_{sfx}", "inputs", "x")
    obs = lib.names(f"controller_{sfx}", "inputs", "xi")
    F = lib.function(f"observer_centre_{sfx}")
    for k, s in enumerate(scen):
        row = dict(zip(xnames, X[k]))
        assert [row[n] for n in ("x", "y", "psi", "u", "v", "r")] == [*s.initial.eta0,
                                                                     *s.initial.nu0]
        xi = {n: 0.0 for n in obs}
        if feedback == "output":
            xi.update(Xhat21=s.initial.Xhat2_0[0], Xhat22=s.initial.Xhat2_0[1],
                      r_hat=s.initial.r_hat0)
        if s.initial.observer_init == "centre":
            plant = dict(zip(("x", "y", "psi", "u", "v", "r"), (*s.initial.eta0,
                                                               *s.initial.nu0)))
            values = s.named_values()
            meas = [plant[n] for n in lib.names(F.name(), "inputs", "meas")]
            p = [values[n] for n in lib.names(F.name(), "inputs", "p")]
            xi = dict(zip(obs, np.array(F(meas, [xi[n] for n in obs], p)).ravel()))
        assert [row[n] for n in obs] == [xi[n] for n in obs]
    with pytest.raises(ValueError, match="differ in solver.feedback"):
        core.initial_states(lib, [scen[0], scen[1].replace(
            solver={"feedback": "state" if feedback == "output" else "output"})])


def test_rows_do_not_depend_on_the_block_or_reused_buffers(monkeypatch, tmp_path):
    """A thread integrates its runs BLOCK at a time into buffers the next block reuses: one
    run per block, or buffers left full of NaN by an earlier sweep, give the same table."""
    base = BASE.replace(solver={"integrator": "dop853"})
    montecarlo.sweep(base, 11, seed=4, chunk=11, out_csv=tmp_path / "ref.csv", progress=False)
    monkeypatch.setattr(montecarlo, "BLOCK", 1)
    montecarlo.sweep(base, 11, seed=4, chunk=11, out_csv=tmp_path / "one.csv", progress=False)
    monkeypatch.setattr(montecarlo, "BLOCK", 4)
    lib = loader.library()
    ns, n = len(core.output_grid(base)), integrate.dop853(lib, "ode_of").n
    width = int(integrate.at_samples(lib, "diagnostics_of").out_sizes.sum())
    for _ in range(4):           # buffers of every shape this sweep asks for, full of NaN
        for m in (1, 2, 3, 4):
            montecarlo._BUFFERS.put((np.full((m, ns - 1, n), np.nan), np.full((m, ns, n), np.nan),
                                     np.full((m * ns, width), np.nan)))
    montecarlo.sweep(base, 11, seed=4, chunk=11, out_csv=tmp_path / "nan.csv", progress=False)
    ref = _rows(tmp_path / "ref.csv")
    assert len(ref) == 11 and all(r["status"] == "ok" for r in ref)
    assert _rows(tmp_path / "one.csv") == ref
    assert _rows(tmp_path / "nan.csv") == ref


def test_a_sweep_holds_no_buffers_after_it_ends(monkeypatch):
    """The blocks' buffers are reused within a sweep and released when it ends (a long run's
    set, hundreds of MB, stayed held for the life of the process); a set larger than
    POOLED_BYTES is not kept even during it."""
    import queue
    base = BASE.replace(solver={"integrator": "dop853"})
    seen = []

    class Pool(queue.SimpleQueue):       # the pool, counting what is put back
        def put(self, b):
            seen.append(b)
            super().put(b)
    monkeypatch.setattr(montecarlo, "_BUFFERS", Pool())
    montecarlo.sweep(base, 12, seed=2, chunk=12, progress=False)
    assert seen and montecarlo._BUFFERS.empty()
    seen.clear()
    monkeypatch.setattr(montecarlo, "POOLED_BYTES", 1000)
    montecarlo.sweep(base, 12, seed=2, chunk=12, progress=False)
    assert not seen and montecarlo._BUFFERS.empty()


def test_vary_gains_without_room_for_k2_is_refused_by_name():
    """A valid scenario whose |tau_ud| leaves (47) no K2 above 50 N: sweep(vary_gains=True)
    ended in numpy's 'high - low < 0'. K2max by hand: ||(K + 281.25, K + 150)|| = 0.9 * 340
    = 306 N, a quadratic 2 K^2 + 2 (431.25) K + 281.25^2 + 150^2 - 306^2 = 0."""
    base = params.paper(t_final=2.0).replace(reference={"tau_ud0": 340.0})
    params.validate(base)
    eu, ev = base.bounds.tau_El_max()
    assert (eu, ev) == (281.25, 150.0)
    a, b, c = 2.0, 2 * (eu + ev), eu ** 2 + ev ** 2 - 306.0 ** 2
    root = (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)
    assert montecarlo.k2_max(base) == pytest.approx(root, rel=1e-12)
    with pytest.raises(params.ParameterError, match=re.escape(
            f"here K2max = {root:.6g} N, not above 50; raise tau_ud")):
        montecarlo.sweep(base, 3, 0, vary_gains=True, progress=False)
    # the fast preset has room: K2 drawn inside [50, K2max]
    fast = params.fast()
    top = montecarlo.k2_max(fast)
    assert top > 50
    k2 = [montecarlo.Draws(fast, 0, 50.0, True).scenario(i).gains.k21 for i in range(20)]
    assert all(50 <= k <= top for k in k2)


@pytest.mark.parametrize("flag", ["no", 1, None])
def test_vary_gains_must_be_a_bool(flag):
    with pytest.raises(params.ParameterError, match="vary_gains must be True or False"):
        montecarlo.sweep(params.fast(), 3, 0, vary_gains=flag, progress=False)
