"""Reliability, second round: each class of defect a hostile user found, with the case that
showed it and others of its class.

- unexpected exceptions: validation first (seeds, the sea's spectrum), the disk's errors
  (EFBIG) mapped, a lost Dask scheduler in one line;
- the bounds the README promises (1e15 on every number) on every departure key and every value
  a --draw range can give, checked before any run;
- the work and memory of a run estimated before it starts (controller periods, wave
  components, simulated time) and refused with the numbers and the option;
- data: a sweep in which every run failed never replaces a complete summary; SIGTERM is handled
  like Ctrl-C (rows kept, marked incomplete, exit 143); a killed run's staging folder is
  removed by the next run; the integrator's messages go to a report, not the terminal;
- the compile cache checks which library a file is, not only that it is whole;
- messages: a duplicated TOML key, a folder as --scenario, warnings, one line each.
"""
import csv
import dataclasses
import errno
import json
import math
import os
import pathlib
import re
import shutil
import signal
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest
from conftest import extra_reason

from odin import departures, errors, loader, montecarlo, output, params, sampled, sim
from odin.commands import montecarlo as montecarlo_cmd
from odin.commands import sim as sim_cmd

ROOT = pathlib.Path(__file__).resolve().parent.parent
TINY = ["--t-final", "0.5", "--dt", "0.1", "--no-plot"]
MC = ["-n", "4", "--chunk", "2", "--t-final", "2", "--dt", "0.5", "--no-progress"]
TABLES = {"sensors": params.Sensors, "actuators": params.Actuators, "sea": params.Sea,
          "model_error": params.ModelError}
# every numeric departure key (the seeds and sea.components are integers, sea.spectrum a word)
NUMERIC = [(g, f.name) for g, cls in TABLES.items() for f in dataclasses.fields(cls)
           if f.name not in ("seed", "components", "spectrum")]


def _run(main, argv, capsys):
    rc = errors.run(main, argv)
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return rc, out, err


def _active(group, key, value):
    """A scenario in which ``group.key = value`` is in force: the sampled-data loop, and for
    the sea the full model with waves."""
    s = params.fast(t_final=1.0, dt=0.1).replace(controller={"sample_time": 0.1})
    if group == "sea":
        s = s.replace(solver={"plant": "full"}, sea={"Hs": 0.5})
    return s.replace(**{group: {key: value}})


# --- the README's bound on every departure key -----------------------------------------------

@pytest.mark.parametrize("group, key", NUMERIC)
@pytest.mark.parametrize("value", [1e300, -1e300, 1e16])
def test_every_departure_key_refuses_values_beyond_1e15(group, key, value):
    """README: 'Validation refuses any NaN or inf parameter or one beyond 1e15 in magnitude'.
    21 keys ran at 1e300, 13 failed after starting; each is now a ParameterError naming it."""
    with pytest.raises(params.ParameterError,
                       match=rf"^{group}\.{key}\b.*{re.escape(f'{value:g}')}"):
        params.validate(_active(group, key, value))


def test_the_bound_itself_and_no_limit_are_accepted():
    for key in ("tau_u_max", "tau_r_max", "rate_u_max", "rate_r_max"):
        params.validate(_active("actuators", key, math.inf))    # inf: no limit
        params.validate(_active("actuators", key, 1e15))
    params.validate(_active("sensors", "bias_x", -1e15))


@pytest.mark.parametrize("group, seed", [("sensors", -1), ("sea", -1), ("sensors", 2 ** 64),
                                         ("sea", 2 ** 63)])
def test_seeds_are_validated_first(group, seed, capsys):
    """sensors.seed=-1 was a ValueError from NumPy's SeedSequence deep in the run."""
    if group == "sea":
        argv = ["--plant", "full", "--departure", "sea.Hs=0.5"]
    else:
        argv = ["--departure", "sensors.sigma_x=0.1"]
    rc, _, err = _run(sim_cmd.main, TINY + ["--sample-time", "0.1", *argv, "--departure",
                                        f"{group}.seed={seed}", "--out", "unused"], capsys)
    assert rc == 2 and err.strip() == (f"error: {group}.seed must be a whole number in "
                                       f"[0, 2^63 - 1]: got {seed}")


@pytest.mark.parametrize("Hs", [0.01, 1.0, 1e3, 1e15])
@pytest.mark.parametrize("Tp", [1e-9, 1e-3, 8.0, 1e6, 1e15])
@pytest.mark.parametrize("gamma", [1.0, 3.3, 32.0])
def test_every_valid_sea_has_a_finite_spectrum(Hs, Tp, gamma):
    """sea.Tp = 1e-300 or sea.Hs = 1e300 overflowed in the spectrum (OverflowError, an internal
    error). Over the corners of what validation admits the wave amplitudes are finite and not
    negative; an amplitude's square is 2 S(w) dw with S >= 0 by its formula."""
    s = _active("sea", "Hs", Hs).replace(sea={"Tp": Tp, "gamma": gamma})
    params.validate(s)
    omega, a, phi = departures.wave_components(s.sea)
    assert np.all(np.isfinite(omega)) and np.all(np.isfinite(a)) and np.all(a >= 0)


@pytest.mark.parametrize("key, value, words", [
    ("Tp", 1e-300, "sea.Tp must be positive, at least the time resolution 1e-09 s"),
    ("Hs", 1e300, "sea.Hs must be finite and at most 1e+15"),
    # A_gamma = 1 - 0.287 ln(gamma): ln 40 = 3.69, A = -0.059 < 0, the spectrum would be < 0
    ("gamma", 40.0, "sea.gamma must be >= 1 and below 32.6"),
])
def test_a_sea_that_would_overflow_or_turn_negative_is_refused(key, value, words, capsys):
    hs = [] if key == "Hs" else ["--departure", "sea.Hs=0.5"]    # a key is given once
    rc, _, err = _run(sim_cmd.main, TINY + ["--sample-time", "0.1", "--plant", "full"] + hs
                      + ["--departure", f"sea.{key}={value!r}", "--out", "unused"], capsys)
    assert rc == 2 and words in err and len(err.strip().splitlines()) == 1, err


# --- --draw: every value a range can give -------------------------------------------------------

def test_draw_range_is_validated_before_any_run(monkeypatch, tmp_path, capsys):
    """--draw sensors.sigma_x=-1:1 ran and reported draws with negative sigma as ok (only run
    0's draw was validated, and it happened to be >= 0)."""
    monkeypatch.setattr(montecarlo, "sweep", lambda *a, **k: pytest.fail("a run started"))
    rc, _, err = _run(montecarlo_cmd.main, MC + ["--sample-time", "0.1", "--draw",
                                             "sensors.sigma_x=-1:1", "--out",
                                             str(tmp_path / "mc")], capsys)
    assert rc == 2 and not (tmp_path / "mc").exists()
    assert err.strip() == ("error: --draw sensors.sigma_x=-1:1: the draw sensors.sigma_x = -1 "
                           "is not a valid run: sensors.sigma_x must be >= 0 and finite: got "
                           "-1.0")


@pytest.mark.parametrize("draws, culprit", [
    # run 0 draws 3.4e14 here (valid); the end -2e15 is beyond the bound
    (["sensors.bias_x=-2e15:0.5e15"], "sensors.bias_x = -2e+15"),
    (["sea.Tp=0:10"], "sea.Tp = 0"),
    # each range alone is fine; the corner current_min = 1 > current_max = 0.5 is not
    (["sea.current_min=0:1", "sea.current_max=0.5:2"], "sea.current_min = 1, "
                                                       "sea.current_max = 0.5"),
])
def test_draw_corners_are_validated(draws, culprit, monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(montecarlo, "sweep", lambda *a, **k: pytest.fail("a run started"))
    argv = MC + ["--sample-time", "0.1", "--plant", "full", "--departure", "sea.Hs=0.5"]
    for d in draws:
        argv += ["--draw", d]
    rc, _, err = _run(montecarlo_cmd.main, argv + ["--out", str(tmp_path / "mc")], capsys)
    assert rc == 2 and f"the draw {culprit}" in err and "is not a valid run" in err, err


def test_every_drawn_value_of_a_valid_range_is_a_valid_run():
    """The property the corners stand for: any value inside valid ranges is a valid run."""
    base = _active("sea", "Hs", 0.5)
    ranges = montecarlo.parse_draws(["sensors.sigma_x=0:0.5", "sea.current_min=0:0.4",
                                     "sea.current_max=0.5:2", "model_error.d_l=0.7:1.3"])
    d = montecarlo.Draws(base, 3, 10.0, False, draws=ranges)
    montecarlo.check_draw_ranges(d)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", params.LoadOutsideBoundsWarning)
        for i in range(200):
            params.validate(d.scenario(i))


# --- work and memory estimated before the run ------------------------------------------------

@pytest.mark.parametrize("argv, words", [
    # 60 s / 1e-9 s = 6e10 periods, x 250 B = 15 TB
    (["--sample-time", "1e-9"], "gives 6e+10 controller periods, more than the cap of "
                                "10,000,000: they would take about 15 TB of memory"),
    (["--sample-time", "1e-7", "--t-final", "60"], "gives 6e+08 controller periods"),
    # 1e9 components are beyond the count cap before any table is built
    (["--sample-time", "0.1", "--plant", "full", "--departure", "sea.Hs=1", "--departure",
      "sea.components=1000000000"], "sea.components must be a whole number in [1, 10,000]"),
    # 1e4 components x 6e4 periods = 6e8 > 2e7
    (["--sample-time", "0.001", "--plant", "full", "--departure", "sea.Hs=1", "--departure",
      "sea.components=10000"], "= 10,000 x 6e+04 = 6e+08, more than the cap of 2e+07"),
    # 1e9 s of simulated time at ~15 steps per second
    (["--t-final", "1e9", "--dt", "1e4"], "solver.t_final (--t-final) = 1e+09 s exceeds the "
                                          "cap of 1e+06 s"),
])
def test_work_is_estimated_and_refused_before_the_run(argv, words, monkeypatch, capsys):
    """--sample-time 1e-9 failed with a generic out-of-memory line; a billion wave components
    likewise; --t-final 1e9 --dt 1e4 ran for minutes. Each is refused at once, naming the
    option and the numbers, before any array is made."""
    monkeypatch.setattr(sampled, "sample_times", lambda s: pytest.fail("the run started"))
    t0 = time.monotonic()
    rc, _, err = _run(sim_cmd.main, ["--no-plot", "--out", "unused"] + argv, capsys)
    assert rc == 2 and words in err and len(err.strip().splitlines()) == 1, err
    assert time.monotonic() - t0 < 5.0


def test_monte_carlo_periods_are_capped_per_run(monkeypatch, capsys):
    monkeypatch.setattr(montecarlo, "sweep", lambda *a, **k: pytest.fail("a run started"))
    rc, _, err = _run(montecarlo_cmd.main, ["-n", "10", "--sample-time", "1e-7", "--out",
                                        "unused"], capsys)
    assert rc == 2 and "--sample-time" in err and "6e+08 controller periods" in err


# --- data that is lost or not marked ---------------------------------------------------------

@pytest.fixture
def mc_previous(tmp_path, capsys):
    out = tmp_path / "mc"
    assert errors.run(montecarlo_cmd.main, MC + ["--out", str(out)]) == 0
    capsys.readouterr()
    return out


def _snapshot(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def test_a_failed_sweep_never_replaces_a_complete_summary(mc_previous, tmp_path, capsys):
    """Every run failing used to replace the previous complete summary, marked complete."""
    before = _snapshot(mc_previous)
    f = tmp_path / "s.toml"
    f.write_text('preset = "fast"\n[solver]\nmax_num_steps = 1\n')
    rc, _, err = _run(montecarlo_cmd.main, MC + ["--scenario", str(f), "--out", str(mc_previous)],
                      capsys)
    partial = mc_previous.with_name(mc_previous.name + ".incomplete")
    assert rc == 1 and "every one of the 4 runs failed" in err
    assert f"rows are in {partial / 'summary.csv'} (marked incomplete; the complete previous " \
           f"results in {mc_previous} are unchanged)" in err
    assert _snapshot(mc_previous) == before
    meta = json.loads((partial / "metadata.json").read_text())
    assert meta["complete"] is False and meta["runs_failed"] == 4
    assert len(list(csv.DictReader(open(partial / "summary.csv")))) == 4


def test_sigterm_is_handled_like_ctrl_c(capsys):
    """The boundary: SIGTERM raises what Ctrl-C raises, exit 143, 'terminated: ...'."""
    def main(argv):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)
        pytest.fail("SIGTERM did not stop the command")
    rc = errors.run(main, [], prog="odin-test")
    assert rc == 143 and capsys.readouterr().err.strip() == "terminated: nothing was written"

    def main2(argv):
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)
        except KeyboardInterrupt:
            raise errors.Interrupted("3 of 10 rows kept in x.csv") from None
    assert errors.run(main2, [], prog="odin-test") == 143
    assert capsys.readouterr().err.strip() == "terminated: 3 of 10 rows kept in x.csv"
    # afterwards SIGTERM is the default again (the handler lives only inside run)
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL


def _start(cmd, env=None):
    return subprocess.Popen(cmd, cwd=ROOT, env=dict(os.environ, PYTHONUNBUFFERED="1",
                                                    **(env or {})),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_rows(parent, name, p, rows=8, wait=60.0):
    t_end = time.monotonic() + wait
    while time.monotonic() < t_end and p.poll() is None:
        for d in parent.iterdir():
            f = d / "summary.csv"
            if d.name.startswith(f".{name}.tmp-") and f.exists() \
                    and len(f.read_text().splitlines()) > rows:
                return d
        time.sleep(0.05)
    pytest.fail(f"no rows appeared: {p.poll()} {p.communicate() if p.poll() is not None else ''}")


LONG_MC = [sys.executable, "-m", "odin", "montecarlo", "-n", "100000", "--chunk", "4",
           "--t-final", "20", "--dt", "0.5", "--no-progress", "--seed", "11"]


@pytest.mark.slow
def test_sigterm_in_a_monte_carlo_keeps_the_rows(mc_previous):
    """SIGTERM (a batch scheduler, systemd, timeout) left a hidden staging folder with the rows,
    no .incomplete and no message; now exit 143 with the rows kept and marked incomplete."""
    before = _snapshot(mc_previous)
    p = _start(LONG_MC + ["--out", str(mc_previous)])
    _wait_for_rows(mc_previous.parent, mc_previous.name, p)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=20)
    partial = mc_previous.with_name(mc_previous.name + ".incomplete")
    assert p.returncode == 143, err
    assert err.startswith("terminated: ") and len(err.strip().splitlines()) == 1, err
    assert f"are kept in {partial / 'summary.csv'}" in err
    rows = list(csv.DictReader(open(partial / "summary.csv")))
    meta = json.loads((partial / "metadata.json").read_text())
    assert meta["complete"] is False and meta["rows_written"] == len(rows) >= 8
    assert _snapshot(mc_previous) == before
    assert not [d for d in mc_previous.parent.iterdir() if ".tmp-" in d.name]


@pytest.mark.slow
def test_a_killed_runs_staging_folder_is_removed_by_the_next_run(tmp_path, capsys):
    out = tmp_path / "mc"
    p = _start(LONG_MC + ["--out", str(out)])
    stale = _wait_for_rows(tmp_path, "mc", p)
    p.kill()                                  # SIGKILL: no handler, nothing cleaned
    p.communicate()
    assert stale.exists()
    # a folder of a live process of this host and one in the older naming stay
    live = tmp_path / f".mc.tmp-{output._owner().rsplit('.', 1)[0]}.{os.getppid()}-abc"
    old = tmp_path / ".mc.tmp-xyz123"
    live.mkdir(), old.mkdir()
    assert errors.run(montecarlo_cmd.main, MC + ["--out", str(out)]) == 0
    assert not stale.exists() and live.exists() and old.exists()


def test_staging_folder_names_its_writer(tmp_path):
    with output.OutputSet(tmp_path / "o") as o:
        host, pid = o.dir.name[len(".o.tmp-"):].rsplit("-", 1)[0].rsplit(".", 1)
        assert int(pid) == os.getpid() and host == output._owner().rsplit(".", 1)[0]
        o.commit({})


@pytest.mark.slow
def test_a_lost_dask_scheduler_is_one_line_and_keeps_the_rows(tmp_path):
    """The scheduler killed mid-sweep: FutureCancelledError or CommClosedError came out as an
    internal error, with distributed's own traceback logged on stderr."""
    pytest.importorskip("dask.distributed",
                        reason=extra_reason("dask", "dask.distributed"))
    import socket
    with socket.socket() as sk:
        sk.bind(("127.0.0.1", 0))
        port = sk.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    quiet = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    sched = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host",
                              "127.0.0.1", "--port", str(port), "--no-dashboard"], **quiet)
    worker = None
    try:
        worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker",
                                   address, "--nthreads", "1", "--no-dashboard"], **quiet)
        out = tmp_path / "mc"
        n = LONG_MC.index("-n") + 1   # 400 runs instead of 100000
        p = _start(LONG_MC[:n] + ["400"] + LONG_MC[n + 1:] + ["--scheduler", address, "--out",
                                                          str(out)])
        _wait_for_rows(tmp_path, "mc", p, rows=4, wait=120.0)
        sched.kill()
        _, err = p.communicate(timeout=120)
    finally:
        for proc in (sched, worker):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait()
    assert p.returncode == 1, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert err.startswith(f"error: the Dask scheduler '{address}' was lost during the sweep")
    rows = list(csv.DictReader(open(out / "summary.csv")))
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["complete"] is False and meta["rows_written"] == len(rows) >= 4
    assert f"{len(rows)} of 400 runs had finished" in err


def test_lost_scheduler_mapping_passes_a_workers_own_error():
    pytest.importorskip("dask.distributed",
                        reason=extra_reason("dask", "dask.distributed"))
    from distributed.client import FutureCancelledError
    with pytest.raises(montecarlo.SchedulerLost, match="was lost during the sweep "
                                                       r"\(FutureCancelledError"):
        with montecarlo._scheduler_lost("tcp://h:1"):
            raise FutureCancelledError("k", reason="scheduler-connection-lost")
    with pytest.raises(params.ParameterError):           # a worker's own error passes
        with montecarlo._scheduler_lost("tcp://h:1"):
            raise params.ParameterError("x")


@pytest.mark.parametrize("code, words", [
    (errno.EFBIG, "file too large (a file-size limit, ulimit -f, or the file system's largest "
                  "file) writing out/x.csv: raise the limit"),
    (errno.EDQUOT, "disk quota exceeded writing out/x.csv"),
    (errno.ENOSPC, "no space left on device writing out/x.csv: free some space"),
])
def test_disk_errors_are_one_line(code, words, capsys):
    def main(argv):
        raise OSError(code, os.strerror(code), "out/x.csv")
    rc = errors.run(main, [], prog="odin-test")
    err = capsys.readouterr().err
    assert rc == 1 and err.startswith(f"error: {words}") and len(err.strip().splitlines()) == 1


def test_file_size_limit_while_writing_keeps_the_previous_results(tmp_path, monkeypatch,
                                                                  capsys):
    out = tmp_path / "out"
    assert errors.run(sim_cmd.main, TINY + ["--out", str(out)]) == 0
    capsys.readouterr()
    before = _snapshot(out)

    def savetxt(fname, *a, **k):
        raise OSError(errno.EFBIG, "File too large", str(fname))
    monkeypatch.setattr(output.np, "savetxt", savetxt)
    rc, _, err = _run(sim_cmd.main, TINY + ["--out", str(out)], capsys)
    assert rc == 1 and "File too large" in err and "nothing was replaced" in err
    assert "raise the limit, write to another file system" in err
    assert _snapshot(out) == before


def test_integrator_messages_go_to_a_report(tmp_path):
    """CVODES printed a line per failed step on stderr before the one error line; now stderr
    holds the error line only, naming the report that keeps the last lines."""
    f = tmp_path / "s.toml"
    f.write_text('preset = "fast"\n[solver]\nmax_num_steps = 3\nintegrator = "cvodes"\n')
    p = subprocess.run([sys.executable, "-m", "odin.sim", "--scenario", str(f), *TINY,
                        "--out", str(tmp_path / "o")], cwd=ROOT, capture_output=True, text=True)
    lines = p.stderr.strip().splitlines()
    lines = [l for l in lines if not l.startswith("compiling generated C once")]
    assert p.returncode == 1 and len(lines) == 1, p.stderr
    m = re.search(r"\((\d+) integrator messages?, the last (\d+) in (\S+)\)$", lines[0])
    assert lines[0].startswith("error: CVODES failed") and m, lines[0]
    report = pathlib.Path(m.group(3)).read_text()
    assert "mxstep steps taken before reaching tout" in report
    assert len(report.strip().splitlines()[4:]) == int(m.group(2)) <= errors.NATIVE_TAIL


def test_messages_of_our_own_still_reach_stderr(capsys):
    def main(argv):
        print("progress 3/4", file=sys.stderr)
        return 0
    assert errors.run(main, [], prog="odin-test") == 0
    assert capsys.readouterr().err == "progress 3/4\n"


# --- the cache: which library, not only whether it is whole -----------------------------------

def _tiny_source(folder, name, value):
    src = folder / f"{name}.c"
    src.write_text(f"int {name}_answer(void) {{ return {value}; }}\n")
    return src


def test_another_valid_library_with_its_record_is_not_loaded(tmp_path):
    """Copying another valid cached library with its record over odin_tanh.so led to an
    internal error from CasADi (the record described the file, not which library it must be)."""
    cc = loader.find_compiler()
    if cc is None:
        pytest.skip("no C compiler")
    a = _tiny_source(tmp_path, "liba", 1)
    b = _tiny_source(tmp_path, "libb", 2)
    cache = tmp_path / "cache"
    pa = loader.compile_source(a, a.read_bytes(), "liba", cc, cache, functions=["liba_answer"])
    pb = loader.compile_source(b, b.read_bytes(), "libb", cc, cache, functions=["libb_answer"])
    shutil.copy(pb, pa)
    shutil.copy(pb.with_name(pb.name + ".json"), pa.with_name(pa.name + ".json"))
    assert loader.cached_library_ok(pa)          # whole and matching its record ...
    assert not loader.cached_library_ok(pa, loader._sha256(a.read_bytes()), "liba",
                                        ["liba_answer"])   # ... but not liba
    with pytest.warns(loader.CacheWarning, match="is not the library wanted: its record names "
                                                 "the source libb.c"):
        again = loader.compile_source(a, a.read_bytes(), "liba", cc, cache,
                                      functions=["liba_answer"])
    import ctypes
    assert again == pa and ctypes.CDLL(str(again)).liba_answer() == 1


def test_the_session_library_records_its_identity(lib):
    if lib.backend != "compiled":
        pytest.skip("no compiled library")
    rec = json.loads(lib.path.with_name(lib.path.name + ".json").read_text())
    entry = loader.manifest()["saturations"][lib.saturation]
    assert rec["library"] == entry["library"]
    assert rec["functions"] == sorted(entry["functions"])
    src = loader.generated_dir() / lib.saturation / entry["sources"][0]
    assert rec["source_sha256"] == loader._sha256(src.read_bytes())


# --- messages ----------------------------------------------------------------------------------

def test_duplicated_toml_key_names_the_key(tmp_path, capsys):
    f = tmp_path / "dup.toml"
    f.write_text('preset = "fast"\n[gains]\nk21 = 500.0\n# k21 again\nk21 = 600.0\n')
    rc, _, err = _run(sim_cmd.main, ["--scenario", str(f), "--out", "unused"], capsys)
    assert rc == 2 and err.strip() == (f"error: {f}: not valid TOML: key 'k21' in [gains] is "
                                       "given twice (lines 3 and 5)")


def test_folder_as_scenario_says_so(tmp_path, capsys):
    rc, _, err = _run(sim_cmd.main, ["--scenario", str(tmp_path), "--out", "unused"], capsys)
    assert rc == 2 and err.strip() == (f"error: --scenario {tmp_path}: is a folder, not a "
                                       "scenario file (give a .toml file)")


def test_warnings_are_one_line_naming_the_culprit(capsys):
    def main(argv):
        warnings.warn("no C compiler found (set CC or install gcc): using the\n serialized "
                      "CasADi functions", loader.CompilerMissingWarning, stacklevel=2)
        return 0
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        assert errors.run(main, [], prog="odin-test") == 0
    assert capsys.readouterr().err == ("warning: no C compiler found (set CC or install gcc): "
                                       "using the serialized CasADi functions\n")
