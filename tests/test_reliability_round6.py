"""Hostile input, sixth round: errors that named the wrong thing. Each test gives the input
as a user would and checks the exit code and the one-line message (docs/reliability.md)."""
import pytest
from conftest import one_line_error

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
            if not timers:
                arm()
            return self.F.mapaccum(*a)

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
    n = len(kept["t"]) - 2     # the last steps end at another time
    assert n > 5, n
    np.testing.assert_array_equal(kept["t"][:n], clean["t"][:n])
    np.testing.assert_allclose(kept["x"][:n], clean["x"][:n], rtol=1e-9, atol=1e-9)
