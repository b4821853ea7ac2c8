"""odin.lyapunov: the error-space states it builds have exactly the requested errors, and the
V4' it evaluates is the derivative of V4 along trajectories."""
import csv
import json

import numpy as np
import pytest

from odin import cli, core, lyapunov, params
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
    assert "along the run of the preset paper (" in out and "circle" in out


# --- the vectorized error states, the cap, interrupts, loads outside their bounds ------------

import math
import os
import signal
import subprocess
import sys
import time

import pytest

from odin import errors
from odin.commands import lyapunov as lyapunov_cmd  # noqa: F811 (as above)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_error_states_in_chunks_are_the_pointwise_ones(lib, rng, monkeypatch):
    """Chunked evaluation gives bit for bit what one call per point gives (the order and the
    chunk boundaries change nothing): 7 points in chunks of 3, against each point alone."""
    s = params.fast(feedback="output")
    errs = lyapunov.sample_errors(rng, 7, 10.0)
    lo, hi = (np.array(v) for v in s.bounds.lo_hi())
    th = lo + (hi - lo) * rng.uniform(0.05, 0.95, (7, 3))
    monkeypatch.setattr(lyapunov, "CHUNK", 3)
    X, P = lyapunov.error_states(lib, s, errs, th, "circle", "output")
    for k in range(7):
        Xk, Pk = lyapunov.error_states(lib, s, errs[k:k + 1], th[k:k + 1], "circle", "output")
        assert np.array_equal(X[k], Xk[0]) and np.array_equal(P[k], Pk[0])


class _Swallowing:
    """A library whose observer_centre swallows the KeyboardInterrupt of a signal that arrives
    during its first call, as CasADi's argument conversion (SWIG's DM_from_array) does."""

    def __init__(self, lib, signum):
        self.lib, self.signum, self.sent = lib, signum, False

    def __getattr__(self, name):
        return getattr(self.lib, name)

    def function(self, name):
        f = self.lib.function(name)
        if not name.startswith("observer_centre"):
            return f
        outer = self

        class Mapped:
            def map(self, n):
                g = f.map(n)

                def call(*args):
                    if not outer.sent:
                        outer.sent = True
                        try:
                            os.kill(os.getpid(), outer.signum)
                            time.sleep(1.0)            # the handler runs here and raises
                        except KeyboardInterrupt:
                            pass                       # ... and CasADi clears it
                    return g(*args)
                return call
        return Mapped()


@pytest.mark.parametrize("signum, word", [(signal.SIGTERM, "terminated"),
                                          (signal.SIGINT, "interrupted")])
def test_a_swallowed_interrupt_still_stops_the_sampling(lib, rng, signum, word):
    """SIGTERM (or Ctrl-C) whose KeyboardInterrupt is lost inside a CasADi call: the flag the
    handler sets (odin.errors) stops the sampling at the end of the chunk."""
    s = params.paper(feedback="state")
    errs = lyapunov.sample_errors(rng, 5, 10.0)
    L = s.loads
    th = np.tile([L.tau_Eu, L.tau_Ev, L.tau_Er], (5, 1))
    fake = _Swallowing(lib, signum)
    with errors.watching_sigint():
        with pytest.raises(KeyboardInterrupt):
            lyapunov.error_states(fake, s, errs, th, "line")
        assert fake.sent and errors.interrupt_word() == word


@pytest.mark.parametrize("signum, code, word", [(signal.SIGTERM, 143, "terminated"),
                                                (signal.SIGINT, 130, "interrupted")])
def test_a_signal_during_the_sampling_ends_the_command(tmp_path, signum, code, word):
    """`odin lyapunov -n 1000000` (minutes of sampling) stops within two seconds of SIGTERM
    (exit 143) or SIGINT (exit 130) sent while it samples, and writes nothing."""
    out = tmp_path / "ly"
    cmd = [sys.executable, "-m", "odin", "lyapunov", "--no-plot", "--no-progress", "--out",
           str(out), "-n", "1000000"]
    p = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, env=dict(os.environ, PYTHONUNBUFFERED="1"),
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        lines = [p.stdout.readline() for _ in range(2)]     # the header: sampling has begun
        assert lines[1].lstrip().startswith("scale"), lines
        time.sleep(0.5)
        assert p.poll() is None
        t0 = time.monotonic()
        p.send_signal(signum)
        _, err = p.communicate(timeout=10)
        took = time.monotonic() - t0
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == code, err
    assert err.strip() == f"{word}: nothing was written"
    assert took < 2.0, took
    assert not out.exists()


def test_too_many_points_are_refused_at_once(capsys):
    """-n 10^8 at the three default scales: 1.2e9 points, refused before any work (exit 2)
    with the time and memory it would take. The numbers, by hand: 4 rows x 3 scales x 1e8 =
    1.2e9 points; at 25 us a point 3e4 s; 150 B x 1e8 + 95 B x 1.2e9 = 129 GB with the figure,
    15 GB without."""
    t0 = time.monotonic()
    assert cli_main(["lyapunov", "-n", "100000000", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert time.monotonic() - t0 < 5
    assert err.startswith("error: -n x 4 rows x 3 --scales = 100,000,000 x 4 x 3 = "
                          "1,200,000,000 sampled points, more than the cap of 12,000,000")
    assert "about 3e+04 s (8.33 h)" in err and "about 129 GB of memory" in err
    assert "at most 1,000,000 with 3 scales" in err
    assert cli_main(["lyapunov", "-n", "100000000", "--no-plot"]) == 2
    assert "about 15 GB of memory;" in capsys.readouterr().err
    # the cap is on points: -n 10^6 is fine at 3 scales, not at 4
    assert cli_main(["lyapunov", "-n", "1000000", "--scales", "1,0.5,0.1,0.01"]) == 2
    assert "at most 750,000 with 4 scales" in capsys.readouterr().err


def cli_main(argv):
    from odin import cli
    return cli.main(argv)


@pytest.mark.filterwarnings("default::odin.params.LoadOutsideBoundsWarning")
def test_a_load_outside_its_bounds_is_refused(tmp_path, capsys):
    """tau~ = 0 needs the estimate at the true load, which an estimator strictly inside its
    bounds never reaches: refused (exit 2) naming the load, its value and the bounds (paper:
    tau_Eu in [93.75, 281.25]); no NumPy warning."""
    f = tmp_path / "o8b.toml"
    f.write_text("[loads]\ntau_Eu = 400\n")
    assert cli_main(["lyapunov", "--scenario", str(f), "-n", "10", "--no-plot",
                     "--out", str(tmp_path / "ly")]) == 2
    err = capsys.readouterr().err
    assert "arctanh" not in err and "invalid value" not in err
    assert err.startswith("warning: true load tau_Eu = 400 lies outside")   # params.validate
    assert ("error: loads.tau_Eu = 400 lies outside its bounds [93.75, 281.25] "
            "(bounds.tau_Eu_min, bounds.tau_Eu_max): the rows tau~ = 0") in err


def test_a_scale_that_pushes_estimates_out_is_refused(capsys):
    """The rows tau~ != 0 put tau_hat = true + scale (u - true), u in [0.02, 0.98] of the bounds.
    Paper, tau_Eu: true 125 in [93.75, 281.25], 1/6 of the width above the lower bound; u up to
    93.75 + 0.98 x 187.5 = 277.5, so the estimate stays below 281.25 while 125 + scale x 152.5
    < 281.25: scale < 156.25 / 152.5 = (5/6) / (5/6 - 0.02) = 1.02459. tau_Er (8 in [6, 18])
    also sits at 1/6 and gives the same limit; tau_Ev (62.5 in [37.5, 150], at 2/9) a larger
    one, (7/9) / (7/9 - 0.02) = 1.0264; the lower side, (1/6) / (1/6 - 0.02) = 1.136, more."""
    limit, comp = lyapunov.scale_limit(params.paper())
    assert limit == pytest.approx((5 / 6) / (5 / 6 - 0.02), rel=1e-12) and comp in ("Eu", "Er")
    assert cli_main(["lyapunov", "--scales", "1,1.1", "-n", "10"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --scales 1.1: ") and "must be below 1.02459" in err


@pytest.mark.parametrize("at, finished", [("second scale", 4), ("run along the reference", 8)])
def test_an_interrupt_keeps_the_rows_that_finished(at, finished, tmp_path, monkeypatch, capsys):
    """Ctrl-C in odin lyapunov lost every row already computed ("nothing was written"): now
    exit 130 with the finished rows in lyapunov.csv, metadata.json complete false."""
    evaluate = lyapunov.evaluate
    calls = []

    def second_scale_interrupted(*args, **kw):
        calls.append(1)
        if at == "second scale" and len(calls) == 2:
            raise KeyboardInterrupt
        return evaluate(*args, **kw)

    def along_run(*args, **kw):
        raise KeyboardInterrupt
    monkeypatch.setattr(lyapunov, "evaluate", second_scale_interrupted)
    if at != "second scale":
        monkeypatch.setattr(lyapunov, "along_run", along_run)
    out = tmp_path / "ly"
    assert cli.main(["lyapunov", "-n", "40", "--scales", "1,0.1", "--no-plot", "--no-progress",
                     "--out", str(out)]) == 130
    err = capsys.readouterr().err
    assert f"{finished} of 8 rows had finished" in err and str(out / "lyapunov.csv") in err
    rows = list(csv.DictReader(open(out / "lyapunov.csv")))
    assert len(rows) == finished
    assert [r["scale"] for r in rows] == ["1.0"] * 4 + ["0.1"] * (finished - 4)
    assert [r["segment"] + " " + r["case"] for r in rows[:4]] == [
        "line tau~ = 0", "line tau~ != 0", "circle tau~ = 0", "circle tau~ != 0"]
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["complete"] is False and meta["along_run"] is None
    assert len(meta["rows"]) == finished


def test_an_interrupt_before_any_row_writes_nothing(tmp_path, monkeypatch, capsys):
    def interrupted(*args, **kw):
        raise KeyboardInterrupt
    monkeypatch.setattr(lyapunov, "evaluate", interrupted)
    out = tmp_path / "ly"
    assert cli.main(["lyapunov", "-n", "40", "--no-plot", "--no-progress",
                     "--out", str(out)]) == 130
    assert "nothing was written" in capsys.readouterr().err and not out.exists()
