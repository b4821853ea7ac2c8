"""Hostile input, sixth round: errors that named the wrong thing. Each test gives the input
as a user would and checks the exit code and the one-line message (docs/reliability.md)."""
import numpy as np
import pytest
from conftest import one_line_error

from odin import core, params
from odin.commands import montecarlo as montecarlo_cmd
from odin.commands import sim as sim_cmd


@pytest.mark.parametrize("main, name", [(sim_cmd.main, "sim"),
                                        (montecarlo_cmd.main, "montecarlo")])
def test_a_seed_too_large_names_the_option(main, name, capsys, tmp_path):
    """It was 'sensors.seed must be ...' (odin sim) and 'montecarlo.sweep: seed must be ...',
    after the command had started, for an option the user gave as --seed."""
    assert main(["--seed", "99999999999999999999999", "--no-plot",
                 "--out", str(tmp_path / "o")]) == 2
    err = one_line_error(capsys)
    assert err.startswith("error: ") and (
        f"{name}: argument --seed: must be at most 2^63 - 1: got 99999999999999999999999 "
        "(see ") in err, err


@pytest.mark.parametrize("content, says", [
    ("[reference]\ntau_ud_steps = [[0.0, 1875.0], [10.0, 100.0]]\n",
     "condition (10) fails: |tau_ud| = 100 N (the smallest of reference.tau_ud0 and "
     "reference.tau_ud_steps) is not > ||tau_El^max|| = 318.75 N of the bounds (8) (varpi0 "
     "must be > 0); set by [reference] tau_ud_steps in {f}"),
    ('[solver]\nsaturation = "sigmoid"\n',
     "solver.saturation 'sigmoid' is not generated; choose one of ['algebraic', 'tanh']; set "
     "by [solver] saturation in {f}"),
])
def test_a_value_the_file_set_names_the_file(content, says, capsys, tmp_path):
    """Condition (10) named neither the schedule nor the file; a saturation the file named
    was refused without the file."""
    f = tmp_path / "s.toml"
    f.write_text(content)
    assert sim_cmd.main(["--scenario", str(f), "--no-plot", "--out", str(tmp_path / "o")]) == 2
    assert one_line_error(capsys) == f"error: {says.format(f=f)}\n"


@pytest.mark.parametrize("extra, T, loop", [
    ([], 200000, "dop853, one C call"),
    (["--feedback", "state"], 20000, "CVODES, segment by segment: the segments finished kept"),
    (["--sample-time", "0.01"], 20000, "the sampled loop in C: the periods finished kept"),
    (["--sample-time", "0.01", "--departure", "actuators.lag=0.05"], 20000,
     "the sampled loop by CVODES (a thruster lag): the chunks of periods finished kept")])
def test_ctrl_c_keeps_the_samples_computed(extra, T, loop, tmp_path, capsys, monkeypatch):
    """Ctrl-C in a long `odin sim` said "interrupted: nothing was written" and kept nothing
    (a failure kept its samples in .incomplete). Now the samples before it are written,
    marked incomplete, exit 130; they are a clean run's samples over the same time (the
    same steps up to there). A real SIGINT, 0.2 s after the integration starts."""
    import json
    import os
    import signal

    import numpy as np

    from odin import core, integrate, sampled
    base = ["--preset", "fast", "--dt", "1", "--no-plot", *extra]
    timers = []

    def arm():
        # a kernel timer, then SIGINT from its handler: a thread could not send it while the
        # C call holds the GIL, and a terminal's Ctrl-C comes from the kernel too
        timers.append(signal.signal(signal.SIGALRM,
                                    lambda *a: os.kill(os.getpid(), signal.SIGINT)))
        signal.setitimer(signal.ITIMER_REAL, 0.2)
    keeping, segment, periods = (integrate._call_keeping, core.segment_integrator,
                                 sampled.period_function)

    def call_keeping(*a, **k):
        arm()
        return keeping(*a, **k)

    def segment_integrator(lib, fname, t0, *a):
        if t0 > 0:             # the second segment: the first is kept
            arm()
        return segment(lib, fname, t0, *a)
    class Armed:      # the period function, armed once its chunks are built
        def __init__(self, F):
            self.F = F

        def mapaccum(self, *a):
            fm = self.F.mapaccum(*a)

            def first_chunk_then_arm(*args):
                # armed once a chunk is done: under load building the map and the first
                # chunk took more than the 0.2 s, and the interrupt then came before any
                # period had finished ("nothing was written")
                out = fm(*args)
                if not timers:
                    arm()
                return out
            return first_chunk_then_arm

        def __call__(self, *a):
            return self.F(*a)

    def period_function(*a, **k):
        return Armed(periods(*a, **k))
    monkeypatch.setattr(sampled, "period_function", period_function)
    monkeypatch.setattr(integrate, "_call_keeping", call_keeping)
    monkeypatch.setattr(core, "segment_integrator", segment_integrator)
    out = tmp_path / "o"
    try:
        rc = sim_cmd.main(base + ["--t-final", str(T), "--out", str(out)])
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        if timers:
            signal.signal(signal.SIGALRM, timers[0])
    monkeypatch.undo()
    err = capsys.readouterr().err
    assert (out / "metadata.json").exists(), (loop, rc, err)
    meta = json.loads((out / "metadata.json").read_text())
    end = meta["completed"]["t_end_s"]
    assert rc == 130 and err == (f"interrupted: the samples up to t = {end:g} s are kept in "
                                 f"{out} (marked incomplete)\n"), (loop, err)
    assert meta["complete"] is False and 0 < end < T, meta
    kept = np.load(out / "timeseries.npz")
    assert sim_cmd.main(base + ["--t-final", f"{end:g}", "--out", str(tmp_path / "clean")]) == 0
    clean = np.load(tmp_path / "clean" / "timeseries.npz")
    # at least what was finished when the interrupt was armed: the sampled CVODES loop keeps
    # whole chunks of sampled.CHUNK periods (5 s of 10-ms periods: 6 samples at dt = 1 s,
    # all that is kept when the machine is so loaded that the second chunk is still running
    # 0.2 s later); the state-feedback CVODES loop keeps at least its first segment (12 s),
    # and the C loops what ran in the 0.2 s after their call started (hundreds of seconds)
    assert len(kept["t"]) >= sampled.CHUNK * 0.01 / 1 + 1, len(kept["t"])
    n = len(kept["t"]) - 2     # the last steps end at another time
    np.testing.assert_array_equal(kept["t"][:n], clean["t"][:n])
    np.testing.assert_allclose(kept["x"][:n], clean["x"][:n], rtol=1e-9, atol=1e-9)


def _casadi_swallows_the_interrupt():
    """A real SIGINT inside a call, turned into the SystemError that CasADi's Python layer
    (SWIG) raises when the handler's KeyboardInterrupt lands inside it."""
    import os
    import signal
    import time
    try:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(5)                       # the handler raises here
    except KeyboardInterrupt as e:
        raise SystemError("<built-in function Function_call> returned a result with an "
                          "exception set") from e
    raise AssertionError("SIGINT did not arrive")


def test_an_interrupt_inside_casadi_keeps_the_monte_carlos_rows(tmp_path, capsys,
                                                                monkeypatch):
    """SIGTERM in a sweep said "terminated: nothing was written" although 8 rows were staged
    (a run of .ci/run, 1 in 40 in a loop of it): it landed inside the CasADi call of the
    observers' initial centres, and CasADi's Python layer turned the KeyboardInterrupt into
    an AttributeError or a SystemError, which passed the handler that keeps the rows. Now the
    rows of the chunks finished are kept, marked incomplete, exit 130."""
    import json

    from odin import core
    calls, real = [], core.initial_states

    def initial_states(lib, scen):
        calls.append(1)
        if len(calls) == 3:                 # two chunks of 4 runs finished
            _casadi_swallows_the_interrupt()
        return real(lib, scen)
    monkeypatch.setattr(core, "initial_states", initial_states)
    out = tmp_path / "mc"
    rc = montecarlo_cmd.main(["-n", "1000", "--chunk", "4", "--t-final", "2", "--dt", "0.5",
                              "--no-progress", "--no-plot", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 130 and err.startswith("interrupted: 8 of 1000 runs had finished"), err
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["complete"] is False and meta["rows_written"] == 8
    assert len((out / "summary.csv").read_text().splitlines()) == 9


def test_an_interrupt_inside_casadi_keeps_what_compare_finished(tmp_path, capsys,
                                                                monkeypatch):
    """The same for odin compare: its finished runs kept, marked incomplete."""
    import json

    from odin import compare
    from odin.commands import compare as compare_cmd

    def interrupted_compare(*a, acc, **k):
        acc.update(tuned={}, rows=[], mc=[])
        _casadi_swallows_the_interrupt()
    monkeypatch.setattr(compare, "compare", interrupted_compare)
    out = tmp_path / "cmp"
    rc = compare_cmd.main(["--contenders", "paper", "--scenarios", "nominal", "-n", "0",
                           "--budget", "0", "--no-plot", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 130 and err.startswith("interrupted: 0 contenders tuned, 0 scenario runs"), err
    assert json.loads((out / "metadata.json").read_text())["complete"] is False


@pytest.mark.parametrize("extra", [[], ["--sample-time", "0.05"],
                                   ["--sample-time", "0.05", "--departure", "actuators.lag=0.05"]])
def test_an_interrupt_inside_casadi_at_the_last_evaluation_keeps_the_samples(extra, tmp_path,
                                                                              capsys,
                                                                              monkeypatch):
    """On the serialized backend the diagnostics and the cost of a finished run are CasADi
    calls from Python; a Ctrl-C there arrived as a SystemError and `odin sim` said
    "interrupted: nothing was written" although every sample was computed. Now they are
    kept, marked incomplete, exit 130: all of them, equal to a clean run's."""
    import json

    import numpy as np

    from odin import core
    calls, real = [], core.evaluate

    def evaluate(*a, **k):
        calls.append(1)
        if len(calls) == 1:        # the finished run's diagnostics
            _casadi_swallows_the_interrupt()
        return real(*a, **k)
    base = ["--preset", "fast", "--t-final", "4", "--dt", "0.5", "--no-plot", "--backend",
            "serialized", *extra]
    monkeypatch.setattr(core, "evaluate", evaluate)
    out = tmp_path / "o"
    rc = sim_cmd.main(base + ["--out", str(out)])
    monkeypatch.undo()
    err = capsys.readouterr().err
    assert rc == 130 and err == (f"interrupted: the samples up to t = 4 s are kept in {out} "
                                 "(marked incomplete)\n"), err
    assert len(calls) == 2
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["complete"] is False and meta["completed"]["t_end_s"] == 4.0
    assert sim_cmd.main(base + ["--out", str(tmp_path / "clean")]) == 0
    kept, clean = np.load(out / "timeseries.npz"), np.load(tmp_path / "clean" / "timeseries.npz")
    assert len(kept["t"]) == len(clean["t"]) == 9
    for name in ("t", "x", "V_Sigma"):
        np.testing.assert_array_equal(kept[name], clean[name])


def _sigint_swallowed():
    """A real SIGINT whose KeyboardInterrupt CasADi's argument conversion clears: the call
    carries on and returns, only the flag says it came."""
    import os
    import signal
    import time
    try:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(5)
    except KeyboardInterrupt:
        return
    raise AssertionError("SIGINT did not arrive")


@pytest.mark.parametrize("where, how, says", [
    ("time_constant", "swallowed", "while computing the summary"),
    ("time_constant", "as another error", "while computing the summary"),
    ("write_files", "mid-way", "while writing the samples"),
    ("draw_here", "after a partial fig2.png", "while drawing the figure")])
def test_an_interrupt_after_the_run_keeps_the_samples(where, how, says, tmp_path, capsys,
                                                      monkeypatch):
    """After the run `odin sim` still computes the summary's time constant (CasADi calls from
    Python), writes the files and draws the figure, most of a short run's time; a Ctrl-C there
    said "interrupted: nothing was written", or went unnoticed and exited 0 when CasADi
    swallowed it. Now the samples are kept, whole and equal to a clean run's, marked
    incomplete, exit 130, and what the interrupt stopped leaves no partial file."""
    import json
    import os
    import pathlib
    import signal

    import numpy as np

    from odin import output, render
    from odin import summary as summary_mod
    target = {"time_constant": summary_mod, "write_files": output, "draw_here": render}[where]
    real = getattr(target, where)

    def step(*a, **k):
        if how == "swallowed":          # at the end, where nothing else would look
            done = real(*a, **k)
            _sigint_swallowed()
            return done
        if where == "write_files":
            os.kill(os.getpid(), signal.SIGINT)       # held until the files are whole
            return real(*a, **k)
        if where == "draw_here":
            pathlib.Path(f"{a[1]}.png").write_bytes(b"\x89PNG partial")
        _casadi_swallows_the_interrupt()
    monkeypatch.setattr(target, where, step)
    base = ["--preset", "fast", "--t-final", "4", "--dt", "0.5"]
    plot = [] if where == "draw_here" else ["--no-plot"]
    out = tmp_path / "o"
    rc = sim_cmd.main(base + plot + ["--out", str(out)])
    monkeypatch.undo()
    err = capsys.readouterr().err
    assert rc == 130 and err == (f"interrupted: the samples up to t = 4 s are kept in {out} "
                                 f"(marked incomplete; interrupted after the run, {says})\n"), err
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["complete"] is False and meta["completed"]["t_end_s"] == 4.0
    assert not list(out.glob("fig2*"))
    assert sim_cmd.main(base + ["--no-plot", "--out", str(tmp_path / "clean")]) == 0
    for name in ("timeseries.npz", "timeseries.csv"):
        if name.endswith(".npz"):
            kept, clean = np.load(out / name), np.load(tmp_path / "clean" / name)
            for k in ("t", "x", "V_Sigma"):
                np.testing.assert_array_equal(kept[k], clean[k])
        else:
            assert (out / name).read_bytes() == (tmp_path / "clean" / name).read_bytes()


def test_a_flag_left_from_an_earlier_interrupt_does_not_turn_an_error_into_one(monkeypatch):
    """errors.is_interrupt counts the signal's flag only while a watch is active: with a flag
    left set (an earlier Ctrl-C, handled) and no watch, an error in the diagnostics is that
    error, in the sampled loop and in a run on a worker thread, not an interrupted run."""
    import threading

    from odin import core, errors, params, sampled
    calls, real = [], core.evaluate

    def evaluate(*a, **k):
        calls.append(1)
        if len(calls) == 1:
            raise ValueError("the diagnostics' arrays")
        return real(*a, **k)
    monkeypatch.setattr(core, "evaluate", evaluate)
    errors._INTERRUPT.set()
    try:
        s = params.fast(t_final=1.0, dt=0.5).replace(controller={"sample_time": 0.05})
        # caught as BaseException: an InterruptedRun is a KeyboardInterrupt, which would stop
        # pytest instead of failing the test
        assert isinstance(_raised(lambda: sampled.simulate(s)), ValueError)
        calls.clear()
        got = []
        worker = threading.Thread(target=lambda: got.append(_raised(
            lambda: core.simulate(params.fast(t_final=1.0, dt=0.5)))))
        worker.start()
        worker.join()
        assert isinstance(got[0], ValueError), got
    finally:
        errors._INTERRUPT.clear()


def _raised(call):
    try:
        call()
    except BaseException as e:       # noqa: BLE001 - what the thread saw
        return e
    return None


def test_a_cvodes_failure_after_an_earlier_interrupt_is_a_failure():
    """CasADi's RuntimeError is taken for an interrupt only while a watch is active and its
    flag is set: with a flag left from an earlier, handled interrupt and no watch (a library
    call on a worker thread) it is the integrator failure it says, which the callers salvage
    and report; inside a watch it is the interrupt."""
    import threading

    from conftest import keep_interrupt_flag

    from odin import errors
    failure = RuntimeError('CVode returned "CV_CONV_FAILURE"')
    errors._INTERRUPT.set()
    try:
        got = []
        worker = threading.Thread(target=lambda: got.append(_raised(
            lambda: errors.reraise_if_interrupted(failure))))
        worker.start()
        worker.join()
        assert got == [None]
        with keep_interrupt_flag():
            assert isinstance(_raised(lambda: errors.reraise_if_interrupted(failure)),
                              KeyboardInterrupt)
    finally:
        errors._INTERRUPT.clear()


def test_ctrl_c_in_a_library_call_of_the_sampled_loop_stops_it(monkeypatch):
    """odin.sampled.simulate watches the signal as core.simulate does: a real SIGINT inside
    CasADi's CVODES periods (a thruster lag), which CasADi reports as a RuntimeError, stops
    the run with its periods kept instead of being taken for a failed chunk re-run period by
    period, also when it is called as a library, outside a command."""
    import os
    import signal
    import time

    from odin import core, params, sampled
    periods, armed = sampled.period_function, []

    class Armed:
        def __init__(self, F):
            self.F = F

        def mapaccum(self, *a):
            fm = self.F.mapaccum(*a)

            def first_chunk_then_arm(*args):
                # armed once a chunk is done, so that there are periods to keep: on a loaded
                # machine the first chunk took more than 0.2 s, and the interrupt inside it
                # rightly kept none
                out = fm(*args)
                if not armed:
                    armed.append(signal.signal(signal.SIGALRM,
                                               lambda *a: os.kill(os.getpid(), signal.SIGINT)))
                    signal.setitimer(signal.ITIMER_REAL, 0.2)
                return out
            return first_chunk_then_arm

        def __call__(self, *a):
            return self.F(*a)
    monkeypatch.setattr(sampled, "period_function", lambda *a, **k: Armed(periods(*a, **k)))
    s = params.fast(t_final=20000.0, dt=1.0).replace(controller={"sample_time": 0.01},
                                                     actuators={"lag": 0.05})
    t0 = time.monotonic()
    try:
        got = _raised(lambda: sampled.simulate(s))
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        if armed:
            signal.signal(signal.SIGALRM, armed[0])
    assert isinstance(got, core.InterruptedRun), got
    assert 0 < got.result.t[-1] < 20000.0 and time.monotonic() - t0 < 30


def test_auto_keeps_the_samples_of_dop853_when_cvodes_then_stops_earlier():
    """auto: dop853 reached t = 0.5 s and stopped, CVODES restarted from 0 and failed at once,
    and the error kept CVODES' one sample: the 11 samples dop853 had computed were lost."""
    s = params.fast(t_final=1.0).replace(reference={"omega_ud": 1e15,
                                                    "tau_ud_steps": ((0.5, 2000.0),)})
    with pytest.raises(core.SimulationError) as auto:
        core.simulate(s)
    with pytest.raises(core.SimulationError) as dop:
        core.simulate(s.replace(solver={"integrator": "dop853"}))
    r, d = auto.value.result, dop.value.result
    assert len(r.t) == len(d.t) == 11 and r.t[-1] == d.t[-1] == 0.5
    assert np.array_equal(r.x, d.x) and not r.complete
    assert r.stats["integrator"] == "cvodes" and r.stats["samples_from"] == "dop853"
    assert str(auto.value).startswith("CVODES (run because dop853 stopped at t = 0.5 s")
    assert "Samples up to t = 0.5 s are kept in this error's result." in str(auto.value)


@pytest.mark.parametrize("text, says", [
    ("[bounds]\ntau_Eu_min = 300.0\ntau_Eu_max = 200.0\n",
     "error: bounds (8): bounds.tau_Eu_min < bounds.tau_Eu_max fails: 300.0 >= 200.0; set by "
     "[bounds] tau_Eu_min, [bounds] tau_Eu_max in {f}"),
    ("[gains]\nk21 = 5000.0\nk22 = 5000.0\n",
     "(gains.k21 = 5000, gains.k22 = 5000); set by [gains] k21, [gains] k22 in {f}"),
])
def test_a_bound_or_47_the_file_broke_names_the_file(text, says, tmp_path, capsys):
    """A bound pair or the gains of (47) set wrong by a scenario file were refused without
    naming the file ('a bad value that a scenario file sets is named with the file')."""
    f = tmp_path / "s.toml"
    f.write_text(text)
    assert sim_cmd.main(["--scenario", str(f), "--no-plot", "--out", str(tmp_path / "o")]) == 2
    assert one_line_error(capsys).rstrip("\n").endswith(says.format(f=f))
