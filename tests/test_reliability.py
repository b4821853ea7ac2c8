"""Fault injection: a damaged or unusable compile cache, a compiler that writes nothing, damaged
generated files, a full disk, an unwritable --out, Ctrl-C in a simulation and in a Monte Carlo,
a bad scheduler address, a Monte Carlo in which every run fails. Each fault must end in a clear
line and the documented exit code, and no complete result may be lost or half replaced."""
import csv
import errno
import json
import os
import pathlib
import re
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import extra_reason, keep_interrupt_flag, needs_extra, staging_rows

from odin import core, errors, gains, loader, montecarlo, output, params, sim
from odin.commands import gains as gains_cmd
from odin.commands import lyapunov as lyapunov_cmd
from odin.commands import montecarlo as montecarlo_cmd
from odin.commands import sim as sim_cmd
from odin import summary

ROOT = pathlib.Path(__file__).resolve().parent.parent
IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0
TINY = ["--t-final", "0.5", "--dt", "0.1", "--no-plot"]


@pytest.fixture(scope="session")
def good_library(lib):
    """The verified compiled library of the test session (compiled once)."""
    return lib.path


@pytest.fixture
def fake_cc(tmp_path, good_library):
    """A 'compiler' that copies the good library to its -o argument (after ``delay`` s) and
    logs each call: fast, and it tells how often compilation ran."""
    log = tmp_path / "cc.log"

    def make(delay=0.0, writes=True):
        script = tmp_path / "fakecc"
        body = {True: f'cp "{good_library}" "$out"', False: ": # writes nothing",
                "garbage": 'echo "not a library" > "$out"'}[writes]
        script.write_text("#!/bin/sh\nout=\nwhile [ $# -gt 0 ]; do [ \"$1\" = -o ] && "
                          f"out=\"$2\"; shift; done\necho called >> \"{log}\"\n"
                          f"sleep {delay}\n{body}\nexit 0\n")
        script.chmod(0o755)
        return script
    make.log = log
    return make


def _calls(log):
    return len(log.read_text().splitlines()) if log.exists() else 0


def _run(main, argv, capsys):
    rc = errors.run(main, argv)
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return rc, out, err


def _snapshot(folder):
    return {p.name: p.read_bytes() for p in pathlib.Path(folder).iterdir() if p.is_file()}


def _no_staging_left(folder):
    parent = pathlib.Path(folder).absolute().parent
    assert not [p for p in parent.iterdir() if ".tmp-" in p.name or ".probe-" in p.name]


# --- cache -----------------------------------------------------------------------------------

def _cached(tmp_path, monkeypatch, fake):
    """A cache in tmp_path holding a verified copy of the good library (built by ``fake``)."""
    monkeypatch.setenv("ODIN_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", str(fake))
    return loader.Library("tanh", "compiled").path


def test_truncated_library_is_rebuilt_not_loaded(tmp_path, monkeypatch, fake_cc):
    """A truncated library used to end the process with SIGBUS inside dlopen. In a separate
    process (a SIGBUS would kill it, not the test run): the record does not match, the library
    is rebuilt with a warning, and the run completes."""
    path = _cached(tmp_path, monkeypatch, fake_cc())
    assert _calls(fake_cc.log) == 1
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 3])
    code = ("from odin import core, loader, params\n"
            "lib = loader.Library('tanh', 'compiled')\n"
            # CVODES: this test is about the generated library's cache (the fake compiler
            # would hand the C integrator the wrong library)
            "r = core.simulate(params.paper(t_final=0.5).replace(\n"
            "    solver={'integrator': 'cvodes'}), lib)\n"
            "print('complete', r.complete, lib.path.stat().st_size)\n")
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                       env=dict(os.environ), timeout=120)
    assert p.returncode == 0, p.stderr
    assert f"complete True {len(data)}" in p.stdout
    assert "does not match its recorded size and SHA-256" in p.stderr
    assert "compiling generated C once, cached in" in p.stderr
    # the first build, the rebuild, and one attempt at odin/csrc/dop853.c (which the fake
    # compiler answers with the wrong library: the run falls back to the mapped diagnostics)
    assert _calls(fake_cc.log) == 3


def test_garbage_library_of_the_right_size_is_rebuilt(tmp_path, monkeypatch, fake_cc):
    path = _cached(tmp_path, monkeypatch, fake_cc())
    good = path.read_bytes()
    path.write_bytes(np.random.default_rng(0).bytes(len(good)))   # same size, wrong content
    with pytest.warns(loader.CacheWarning, match="does not match"):
        lib = loader.Library("tanh", "compiled")
    assert lib.path.read_bytes() == good and _calls(fake_cc.log) == 2
    assert loader.cached_library_ok(lib.path)


def test_library_without_record_is_rebuilt(tmp_path, monkeypatch, fake_cc):
    """A library from before records existed (or whose record was lost) is not trusted."""
    path = _cached(tmp_path, monkeypatch, fake_cc())
    (path.parent / (path.name + ".json")).unlink()
    assert not loader.cached_library_ok(path)
    with pytest.warns(loader.CacheWarning):
        loader.Library("tanh", "compiled")
    assert _calls(fake_cc.log) == 2 and loader.cached_library_ok(path)


def test_compiler_that_writes_nothing(tmp_path, monkeypatch, fake_cc):
    """Exit 0 and no output used to leave a 0-byte library every later run failed on."""
    monkeypatch.setenv("ODIN_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", str(fake_cc(writes=False)))
    with pytest.raises(loader.CompileError, match=r"exited 0 but wrote no library \(0 bytes\)"):
        loader.Library("tanh", "compiled")
    assert not [p for p in (tmp_path / "cache").rglob("*.so*")]   # nothing left to trust
    # and through the boundary: exit 1, nothing written
    loader.library.cache_clear()
    try:
        rc = errors.run(sim_cmd.main, TINY + ["--backend", "compiled", "--out", str(tmp_path / "o")])
    finally:
        loader.library.cache_clear()
    assert rc == 1 and not (tmp_path / "o").exists()


def test_compiler_that_writes_garbage(tmp_path, monkeypatch, fake_cc):
    monkeypatch.setenv("ODIN_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", str(fake_cc(writes="garbage")))
    with pytest.raises(loader.CompileError, match=r"exited 0 but wrote 14 bytes that are not "
                                                  r"a shared library"):
        loader.Library("tanh", "compiled")
    assert not [p for p in (tmp_path / "cache").rglob("*.so*")]


def test_cache_that_is_a_file_falls_back_to_a_temporary_folder(tmp_path, monkeypatch,
                                                                fake_cc):
    blocker = tmp_path / "cache"
    blocker.write_text("not a folder")
    monkeypatch.setenv("ODIN_CACHE", str(blocker))
    monkeypatch.setenv("CC", str(fake_cc()))
    monkeypatch.setattr(loader, "fallback_cache_dir", lambda: tmp_path / "tmpcache")
    with pytest.warns(loader.CacheWarning, match=r"cache folder .*cache cannot be used.*"
                                                 r"compiling into .*tmpcache"):
        lib = loader.Library("tanh", "compiled")
    assert lib.backend == "compiled" and (tmp_path / "tmpcache") in lib.path.parents
    cvodes = {"integrator": "cvodes"}     # the fake compiler makes no C integrator
    assert core.simulate(params.paper(t_final=0.5).replace(solver=cvodes), lib).complete


def test_read_only_cache_falls_back(tmp_path, monkeypatch, fake_cc):
    """A read-only cache (EROFS on creating the temporary library) falls back; when no cache
    can be written at all, 'auto' uses the serialized functions and 'compiled' is an error."""
    monkeypatch.setenv("ODIN_CACHE", str(tmp_path / "ro"))
    monkeypatch.setenv("CC", str(fake_cc()))
    real = loader.tempfile.mkstemp
    blocked = {str(tmp_path / "ro")}

    def mkstemp(*a, dir=None, **k):
        if any(str(dir).startswith(b) for b in blocked):
            raise OSError(errno.EROFS, "Read-only file system", str(dir))
        return real(*a, dir=dir, **k)
    monkeypatch.setattr(loader.tempfile, "mkstemp", mkstemp)
    monkeypatch.setattr(loader, "fallback_cache_dir", lambda: tmp_path / "tmpcache")
    with pytest.warns(loader.CacheWarning, match="Read-only file system"):
        assert loader.Library("tanh", "compiled").backend == "compiled"
    blocked.add(str(tmp_path / "tmpcache"))
    shutil.rmtree(tmp_path / "tmpcache")
    with pytest.warns(loader.CacheWarning) as record:
        assert loader.Library("tanh", "auto").backend == "serialized"
    assert "using the serialized CasADi functions" in str(record[-1].message)
    with pytest.warns(loader.CacheWarning), \
            pytest.raises(loader.CompileError, match="no writable cache folder"):
        loader.Library("tanh", "compiled")


@pytest.mark.skipif(IS_ROOT, reason="permissions do not stop root")
def test_read_only_cache_by_permissions(tmp_path, monkeypatch, fake_cc):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    monkeypatch.setenv("ODIN_CACHE", str(ro))
    monkeypatch.setenv("CC", str(fake_cc()))
    monkeypatch.setattr(loader, "fallback_cache_dir", lambda: tmp_path / "tmpcache")
    with pytest.warns(loader.CacheWarning, match="cannot be used"):
        assert loader.Library("tanh", "compiled").backend == "compiled"


def test_two_processes_compile_once(tmp_path, fake_cc):
    """Two processes start on an empty cache at once; the lock makes one compile (the fake
    compiler takes 1 s) while the other waits, and both load the whole library."""
    env = dict(os.environ, ODIN_CACHE=str(tmp_path / "cache"), CC=str(fake_cc(delay=1.0)))
    code = ("import numpy as np; from odin import loader\n"
            "lib = loader.Library('tanh', 'compiled')\n"
            "f = lib.function('reference')\n"
            "print('ok', lib.path.stat().st_size, loader.cached_library_ok(lib.path))\n")
    procs = [subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, env=env, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE) for _ in range(2)]
    outs = [p.communicate(timeout=120) for p in procs]
    assert all(p.returncode == 0 for p in procs), outs
    assert all("ok" in o and o.split()[-1] == "True" for o, _ in outs)
    assert _calls(fake_cc.log) == 1
    assert sum("compiling generated C once" in e for _, e in outs) == 1


def test_damaged_serialized_file_is_named(tmp_path, monkeypatch):
    gen = tmp_path / "generated"
    shutil.copytree(ROOT / "generated", gen)
    f = gen / "tanh" / "controller_of.casadi"
    f.write_bytes(f.read_bytes()[:-200])        # truncated: a C++ range error before
    monkeypatch.setenv("ODIN_GENERATED", str(gen))
    loader.manifest.cache_clear()
    try:
        lib = loader.Library("tanh", "serialized")
        with pytest.raises(loader.GeneratedFileError, match=r"controller_of.casadi does not "
                                                            r"match generated/manifest.json"):
            lib.function("controller_of")
        lib.function("reference")                # an intact file still loads
    finally:
        loader.manifest.cache_clear()


def test_manifest_records_hashes_of_every_generated_file():
    """The hashes the runtime checks against are those of the committed files."""
    import hashlib
    m = loader.manifest()
    for sigma, entry in m["saturations"].items():
        for name, h in entry["sources_sha256"].items():
            assert hashlib.sha256((ROOT / "generated" / sigma / name).read_bytes()
                                  ).hexdigest() == h
        for fn, info in entry["functions"].items():
            assert hashlib.sha256((ROOT / "generated" / sigma / info["serialized"]
                                   ).read_bytes()).hexdigest() == info["serialized_sha256"]


# --- outputs ---------------------------------------------------------------------------------

@pytest.fixture
def previous(tmp_path, capsys):
    """An output folder holding a complete previous run (with a figure)."""
    out = tmp_path / "out"
    assert errors.run(sim_cmd.main, TINY + ["--out", str(out)]) == 0
    (out / "fig2.png").write_bytes(b"old figure")
    (out / "notes.txt").write_text("the user's own file")
    capsys.readouterr()
    return out


def test_full_disk_keeps_previous_results(previous, monkeypatch, capsys):
    before = _snapshot(previous)

    def savetxt(fname, *a, **k):
        with open(fname, "w") as fh:
            fh.write("t,x\n0,1\n")               # half a file, then the disk is full
        raise OSError(errno.ENOSPC, "No space left on device", str(fname))
    monkeypatch.setattr(output.np, "savetxt", savetxt)
    rc, _, err = _run(sim_cmd.main, TINY + ["--out", str(previous)], capsys)
    assert rc == 1
    assert "No space left on device" in err and "nothing was replaced" in err
    assert f"the previous results in {previous} are unchanged" in err
    # the computed results are lost with the staging folder: said, not left to be guessed
    assert "the results of this run could not be kept: run it again once they can be " \
        "written" in err
    assert _snapshot(previous) == before
    _no_staging_left(previous)


def test_out_that_is_a_file_is_refused_before_simulating(tmp_path, monkeypatch, capsys):
    target = tmp_path / "results"
    target.write_text("a file")
    monkeypatch.setattr(core, "simulate", lambda *a, **k: pytest.fail("simulated first"))
    rc, _, err = _run(sim_cmd.main, TINY + ["--out", str(target)], capsys)
    assert rc == 2 and f"--out {target}: exists and is not a folder" in err


def test_unwritable_out_is_refused_before_simulating(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(core, "simulate", lambda *a, **k: pytest.fail("simulated first"))

    def mkdtemp(*a, **k):
        raise PermissionError(errno.EACCES, "Permission denied", k.get("dir"))
    monkeypatch.setattr(output.tempfile, "mkdtemp", mkdtemp)
    rc, _, err = _run(sim_cmd.main, TINY + ["--out", str(tmp_path / "o")], capsys)
    assert rc == 2 and "--out" in err and "Permission denied" in err


def test_no_plot_removes_the_old_figure(previous, capsys):
    rc, _, _ = _run(sim_cmd.main, TINY + ["--out", str(previous)], capsys)
    assert rc == 0
    assert not (previous / "fig2.png").exists() and not (previous / "fig2.pdf").exists()
    assert (previous / "notes.txt").read_text() == "the user's own file"   # not ours: kept
    meta = json.loads((previous / "metadata.json").read_text())
    assert meta["complete"] and sorted(meta["files"]) == ["timeseries.csv", "timeseries.npz",
                                                      "timeseries.units.csv"]
    for name, info in meta["files"].items():
        assert (previous / name).stat().st_size == info["bytes"]


def test_failed_run_never_replaces_a_complete_one(previous, tmp_path, capsys):
    before = _snapshot(previous)
    f = tmp_path / "s.toml"
    f.write_text("[solver]\nmax_num_steps = 1\n")   # CVODES gives up at once
    rc, out, err = _run(sim_cmd.main, ["--scenario", str(f)] + TINY + ["--out", str(previous)],
                        capsys)
    # auto's dop853 stopped first; CVODES, run because of it, failed too
    assert rc == 1 and "CVODES (run because dop853 stopped at t = 0 s: more than" in err
    assert _snapshot(previous) == before
    partial = previous.with_name(previous.name + ".incomplete")
    assert f"kept in {partial} (marked incomplete)" in err
    meta = json.loads((partial / "metadata.json").read_text())
    assert meta["complete"] is False and meta["requested"]["t_final_s"] == 0.5
    assert meta["completed"]["t_end_s"] < 0.5


def test_nan_is_never_called_converged():
    r = core.simulate(params.fast(t_final=1.0))
    r.diag["errors"][-3:] = np.nan
    text = summary.summary(r, 0.0)
    assert "all tracking errors < 1e-3: not within the run" in text
    assert "NON-FINITE values (NaN or inf) from t = 0.9 s in errors" in text


# --- Monte Carlo -----------------------------------------------------------------------------

MC = ["-n", "4", "--chunk", "2", "--horizon", "2", "--dt", "0.5", "--no-progress"]


@pytest.fixture
def mc_previous(tmp_path, capsys):
    out = tmp_path / "mc"
    assert errors.run(montecarlo_cmd.main, MC + ["--out", str(out)]) == 0
    capsys.readouterr()
    return out


@needs_extra("dask", "dask.distributed")
def test_bad_scheduler_keeps_the_summary(mc_previous, capsys):
    before = _snapshot(mc_previous)
    for address in ("not-an-address", "xyz://host:1"):
        rc, _, err = _run(montecarlo_cmd.main, MC + ["--scheduler", address, "--out",
                                                 str(mc_previous)], capsys)
        assert rc == 2 and f"--scheduler '{address}': cannot reach a Dask scheduler" in err
        assert _snapshot(mc_previous) == before
    _no_staging_left(mc_previous)


def test_unreachable_scheduler(mc_previous, monkeypatch, capsys):
    pytest.importorskip("dask.distributed",
                                      reason=extra_reason("dask", "dask.distributed"))
    monkeypatch.setattr(montecarlo, "CONNECT_TIMEOUT", 0.5)
    before = _snapshot(mc_previous)
    rc, _, err = _run(montecarlo_cmd.main, MC + ["--scheduler", "tcp://127.0.0.1:9", "--out",
                                             str(mc_previous)], capsys)
    assert rc == 2 and "Timed out" in err and _snapshot(mc_previous) == before


def test_every_run_failing_is_a_clear_error(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text('preset = "fast"\n[solver]\nmax_num_steps = 1\n')
    out = tmp_path / "mc"
    rc, _, err = _run(montecarlo_cmd.main, MC + ["--scenario", str(f), "--out", str(out)], capsys)
    assert rc == 1 and "every one of the 4 runs failed" in err and "max()" not in err
    rows = list(csv.DictReader(open(out / "summary.csv")))
    assert len(rows) == 4 and all(r["status"].startswith("integrator failure") for r in rows)
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["runs_failed"] == 4 and meta["rows_written"] == 4


def test_monte_carlo_size_cap_names_memory(capsys):
    rc, _, err = _run(montecarlo_cmd.main, ["-n", "20000000", "--out", "unused"], capsys)
    assert rc == 2 and "-n 20,000,000 runs exceed the cap of 10,000,000" in err
    assert "24 GB of memory" in err


def test_sweep_nan_row_not_converged(monkeypatch):
    """A run whose largest error is NaN at some sample is not converged (NaN >= tol is False,
    so a NaN once passed as 'below tolerance'): it is reported as a failure."""
    real = montecarlo._mapped

    def poisoned(pipe, n, threads=None):
        f = real(pipe, n, threads)

        def call(*args):
            emax, *rest = f(*args)
            emax = np.array(emax)
            emax[0, -1] = np.nan
            return [emax] + list(rest)
        return call
    monkeypatch.setattr(montecarlo, "_mapped", poisoned)
    # the NaN is injected into the mapped CVODES pipeline: a CVODES sweep
    base = params.fast().replace(solver={"t_final": 1.0, "dt": 0.5, "integrator": "cvodes"})
    rows = montecarlo.run_chunk(montecarlo._as_dict(base), [0, 1], 0, 5.0, False, "tanh",
                                "auto")
    assert [r["converged"] for r in rows] == [False, False]
    assert all(r["status"] == "integrator failure: non-finite state" for r in rows)


# --- Ctrl-C ------------------------------------------------------------------------------------

def _interrupt(cmd, ready, tmp_path, wait=30.0):
    """Start ``cmd``, send SIGINT once ``ready()`` holds, return (exit code, seconds from
    SIGINT to exit, stderr)."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    t_end = time.monotonic() + wait
    while not ready() and time.monotonic() < t_end and p.poll() is None:
        time.sleep(0.05)
    assert p.poll() is None, p.communicate()
    t0 = time.monotonic()
    p.send_signal(signal.SIGINT)
    try:
        _, err = p.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        p.kill()
        pytest.fail("no exit within 10 s of SIGINT")
    return p.returncode, time.monotonic() - t0, err


@pytest.mark.slow
def test_ctrl_c_in_a_simulation(previous, tmp_path):
    """Ctrl-C inside the integrator: exit 130 within a second or two, no salvage run, no
    SimulationError; the samples computed kept beside the previous complete results
    (<out>.incomplete), which are untouched (test_reliability_round6.py checks the samples)."""
    before = _snapshot(previous)
    cmd = [sys.executable, "-m", "odin.sim", "--t-final", "1e6", "--dt", "1000", "--rtol",
           "1e-13", "--atol", "1e-13", "--no-plot", "--out", str(previous)]
    staging = previous.parent

    seen = []

    def integrating():   # the staging folder appears when work begins; CVODES 1 s later
        if not seen and any(".tmp-" in p.name for p in staging.iterdir()):
            seen.append(time.monotonic())
        return bool(seen) and time.monotonic() - seen[0] > 1.0
    rc, dt, err = _interrupt(cmd, integrating, tmp_path)
    assert rc == 130, err
    assert dt < 2.0
    assert re.search(r"interrupted: the samples up to t = \S+ s are kept in "
                     + re.escape(f"{previous}.incomplete (marked incomplete), the complete "
                                 f"previous results in {previous} are unchanged"), err), err
    assert "CVODES failed" not in err and "Traceback" not in err
    assert _snapshot(previous) == before
    meta = json.loads((previous.with_name(previous.name + ".incomplete")
                       / "metadata.json").read_text())
    assert meta["complete"] is False
    _no_staging_left(previous)


@pytest.mark.slow
def test_ctrl_c_in_a_monte_carlo(mc_previous, tmp_path):
    """Ctrl-C in a long sweep: exit 130 within a second or two; the finished rows are kept,
    marked incomplete, beside the previous complete summary, which is untouched."""
    before = _snapshot(mc_previous)
    cmd = [sys.executable, "-m", "odin", "montecarlo", "-n", "100000", "--chunk", "4",
           "--horizon", "20", "--dt", "0.5", "--no-progress", "--seed", "11", "--out",
           str(mc_previous)]
    rc, dt, err = _interrupt(cmd, lambda: staging_rows(mc_previous.parent), tmp_path, wait=60.0)
    assert rc == 130, err
    assert dt < 2.0
    partial = mc_previous.with_name(mc_previous.name + ".incomplete")
    assert f"are kept in {partial / 'summary.csv'}" in err
    assert f"the complete previous results in {mc_previous} are unchanged" in err
    assert _snapshot(mc_previous) == before
    meta = json.loads((partial / "metadata.json").read_text())
    rows = list(csv.DictReader(open(partial / "summary.csv")))
    assert meta["complete"] is False and meta["n_requested"] == 100000 and meta["seed"] == 11
    assert meta["rows_written"] == len(rows) >= 8
    assert [int(r["run"]) for r in rows] == list(range(len(rows)))
    assert f"{len(rows)} of 100000 runs had finished" in err
    _no_staging_left(mc_previous)


# --- gains and lyapunov ----------------------------------------------------------------------

def test_gains_check_refuses_nan_before_eig(tmp_path, capsys):
    f = tmp_path / "nan.toml"
    f.write_text("[gains]\nk21 = nan\n")
    rc, out, err = _run(gains_cmd.main, ["check", "--scenario", str(f)], capsys)
    assert rc == 2 and "gains.k21 must be finite: got nan" in err
    assert "local convergence" not in out


def test_lyapunov_refuses_nan(capsys):
    from odin import lyapunov
    rc, _, err = _run(lyapunov_cmd.main, ["--rho1", "nan", "-n", "5"], capsys)
    assert rc == 2 and "weights.rho1 must be finite: got nan" in err
    rc, _, err = _run(lyapunov_cmd.main, ["--radius", "nan", "-n", "5"], capsys)
    assert rc == 2 and "--radius" in err
    # X1e of 1e300 m: V4 overflowed and every row showed max V4dot = nan, exit 0
    rc, _, err = _run(lyapunov_cmd.main, ["--radius", "1e300", "-n", "5"], capsys)
    assert rc == 2 and "error: --radius must be at most 1e+15 m (as montecarlo --radius): got " \
                       "1e+300" in err, err


def test_gains_tune_checks_out_before_tuning(tmp_path, monkeypatch, capsys):
    """--out is a folder (as everywhere), --save FILE a file; both are checked first."""
    monkeypatch.setattr(gains, "tune", lambda *a, **k: pytest.fail("tuned first"))
    rc, _, err = _run(gains_cmd.main, ["tune", "--save", str(tmp_path), "--out",
                                   str(tmp_path / "o")], capsys)
    assert rc == 2 and f"--save {tmp_path}: is a folder" in err
    f = tmp_path / "a-file"
    f.write_text("x")
    rc, _, err = _run(gains_cmd.main, ["tune", "--out", str(f)], capsys)
    assert rc == 2 and f"--out {f}: exists and is not a folder" in err


def test_atomic_text_keeps_the_old_file_on_a_full_disk(tmp_path, monkeypatch):
    f = tmp_path / "tuned.toml"
    f.write_text("old, complete")
    real = os.fsync

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(output.os, "fsync", full)
    with pytest.raises(OSError, match="No space left"):
        output.write_text_atomic(f, "new " * 1000)
    monkeypatch.setattr(output.os, "fsync", real)
    assert f.read_text() == "old, complete" and [p.name for p in tmp_path.iterdir()] == [f.name]


def test_ctrl_c_during_the_final_renames_waits_for_them(tmp_path):
    """A SIGINT while the set is moved into place is held back until the last rename: the
    folder holds the whole new set, and the interrupt then says so."""
    out = tmp_path / "o"
    with pytest.raises(errors.Interrupted, match=f"written completely to {out}"):
        with output.OutputSet(out, owns=("a.txt",)) as o:
            (o.dir / "a.txt").write_text("new")
            real = os.replace

            def replace(src, dst):
                real(src, dst)
                if pathlib.Path(dst).name == "a.txt":
                    os.kill(os.getpid(), signal.SIGINT)    # arrives between two renames
            output.os.replace = replace
            try:
                o.commit({}, complete=True)
            finally:
                output.os.replace = real
    assert (out / "a.txt").read_text() == "new"
    assert json.loads((out / "metadata.json").read_text())["complete"] is True


def test_ctrl_c_in_tuning_writes_nothing(tmp_path, monkeypatch, capsys):
    """IPOPT returns normally after a Ctrl-C (the objective then is garbage): gains tune
    must exit 130 and leave --out alone, not write the half-tuned gains."""
    target = tmp_path / "tuned.toml"
    target.write_text("previous")

    def interrupted_tune(s, *a, **k):
        errors._INTERRUPT.set()         # what the SIGINT handler does
        return s, {"status": "User_Requested_Stop", "iterations": 3, "objective": 0.0,
                   "objective_start": 1.0}
    monkeypatch.setattr(gains, "tune", interrupted_tune)
    monkeypatch.setattr(errors, "watching_sigint", keep_interrupt_flag)
    out = tmp_path / "o"
    rc, _, err = _run(gains_cmd.main, ["tune", "--save", str(target), "--out", str(out)], capsys)
    errors._INTERRUPT.clear()
    assert rc == 130 and (f"tuning stopped; nothing was written, {out} and {target} are "
                          "unchanged") in err
    assert target.read_text() == "previous" and not (out / "tuned.toml").exists()


def test_gains_check_numerical_failure_is_a_failed_run(monkeypatch, capsys):
    def overflow(s, lib=None, file=None):
        raise OverflowError(34, "Numerical result out of range")
    monkeypatch.setattr(gains, "check", overflow)
    rc, _, err = _run(gains_cmd.main, ["check", "--preset", "fast"], capsys)
    assert rc == 1 and "the local convergence analysis failed numerically" in err
    assert "OverflowError" in err and "internal error" not in err


def test_closed_stdout_pipe_is_quiet(tmp_path):
    """`odin.sim | head` with the reader gone: exit 1, no traceback, no 'Exception ignored'
    at interpreter exit, and the results are still written whole."""
    p = subprocess.Popen([sys.executable, "-m", "odin.sim"] + TINY + ["--out",
                                                                      str(tmp_path / "o")],
                         cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()
    err = p.stderr.read().decode()
    p.wait(timeout=120)
    assert p.returncode == 1 and "Traceback" not in err and "Exception ignored" not in err
    assert json.loads((tmp_path / "o" / "metadata.json").read_text())["complete"] is True
