"""The error boundary (odin.errors.run): every class of failure maps to one line on stderr and
the exit code it means (0 done, 1 failed, 2 bad input, 130 interrupted), never a traceback."""
import errno

import numpy as np
import pytest
from conftest import keep_interrupt_flag

from odin import core, errors, loader, params, scenario


def _run(capsys, exc=None, rc=0, argv=()):
    def main(argv):
        if exc is not None:
            raise exc
        return rc
    code = errors.run(main, list(argv), prog="odin-test")
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return code, err


@pytest.mark.parametrize("exc,code,pattern", [
    (params.ParameterError("gains.k21 must be positive and finite: got nan"), 2, "gains.k21"),
    (scenario.ScenarioFileError("s.toml: unknown key 'x' in [gains]"), 2, "unknown key 'x'"),
    (errors.InputError("--out x: is a file"), 2, "--out x"),
    (SystemExit("error: give either --preset or --scenario"), 2, "give either"),
    (core.SimulationError("CVODES failed after t = 3 s", None), 1, "CVODES failed after t = 3"),
    (loader.CompileError("compiling odin_tanh.c failed"), 1, "compiling odin_tanh.c"),
    (errors.RunError("every one of the 5 runs failed"), 1, "every one of the 5"),
    (OSError(errno.ENOSPC, "No space left on device", "out/sim/timeseries.csv"), 1,
     "no space left on device writing out/sim/timeseries.csv"),
    (np.linalg.LinAlgError("Singular matrix"), 1, "linear algebra failed.*Singular"),
])
def test_expected_failures(capsys, exc, code, pattern):
    rc, err = _run(capsys, exc)
    assert rc == code
    assert err.startswith("error: ")
    assert len(err.strip().splitlines()) == 1
    import re
    assert re.search(pattern, err), err


def test_return_codes_pass_through(capsys):
    assert _run(capsys, rc=0)[0] == 0
    assert _run(capsys, rc=1)[0] == 1
    assert _run(capsys, exc=SystemExit(0))[0] == 0      # --help
    assert _run(capsys, exc=SystemExit(2))[0] == 2      # argparse after its own error line


def test_interrupt_says_what_was_kept(capsys):
    rc, err = _run(capsys, KeyboardInterrupt())
    assert rc == 130 and err.strip() == "interrupted: nothing was written"
    rc, err = _run(capsys, errors.Interrupted("3 of 10 rows kept in x.csv"))
    assert rc == 130 and "3 of 10 rows kept in x.csv" in err


@pytest.mark.parametrize("exc", [
    NotImplementedError("Wrong number or type of arguments for function 'Function_call'."),
    SystemError("<method 'get' of 'dict' objects> returned a result with an exception set")])
def test_ctrl_c_inside_casadi_arriving_as_another_error_is_an_interrupt(capsys, exc,
                                                                       monkeypatch, tmp_path):
    """A Ctrl-C that lands inside CasADi's Python layer can come out as one of these; the
    SIGINT flag says what it was: exit 130, no internal-error report. Without the flag the
    same exception is an internal error."""
    monkeypatch.setenv("ODIN_CACHE", str(tmp_path))     # where its report goes

    def main(argv):
        errors._INTERRUPT.set()      # what the SIGINT handler does
        raise exc
    try:
        code = errors.run(main, [], prog="odin-test")
    finally:
        errors._INTERRUPT.clear()
    err = capsys.readouterr().err
    assert code == 130 and err.strip() == "interrupted: nothing was written"
    rc, err = _run(capsys, exc)
    assert rc == 1 and "internal error" in err


def test_unexpected_exception_writes_a_report(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("ODIN_CACHE", str(tmp_path))

    def main(argv):
        return {}["missing"]
    rc = errors.run(main, ["--flag"], prog="odin-test")
    err = capsys.readouterr().err
    assert rc == 1 and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert "internal error KeyError" in err and "test_reliability_boundary.py" in err
    reports = list((tmp_path / "reports").glob("odin-test-*.txt"))
    assert len(reports) == 1 and str(reports[0]) in err
    text = reports[0].read_text()
    assert "Traceback" in text and "--flag" in text and "KeyError: 'missing'" in text


def test_broken_pipe_is_quiet(capsys):
    rc, err = _run(capsys, BrokenPipeError())
    assert rc == 1 and err == ""


def test_interrupt_flag_is_not_an_integrator_failure(monkeypatch):
    """CasADi reports a Ctrl-C inside CVODES as a RuntimeError; with the SIGINT flag set,
    simulate re-raises KeyboardInterrupt and does not salvage sample by sample."""
    calls = []

    class Interrupted:
        def __call__(self, **kw):
            errors._INTERRUPT.set()
            calls.append(1)
            raise RuntimeError('CVode returned "CV_RHSFUNC_FAIL"')

        def stats(self):
            return {}
    monkeypatch.setattr(core, "segment_integrator", lambda *a, **k: Interrupted())
    monkeypatch.setattr(errors, "watching_sigint", keep_interrupt_flag)
    with pytest.raises(KeyboardInterrupt):
        core.simulate(params.paper(t_final=1.0).replace(solver={"integrator": "cvodes"}))
    assert calls == [1]
    errors._INTERRUPT.clear()


class _FullDisk:
    """A standard output on a full disk: every write fails with ENOSPC (as > /dev/full)."""

    def write(self, text):
        raise OSError(errno.ENOSPC, "No space left on device")

    def flush(self):
        pass


def test_a_full_disk_under_the_standard_output_is_not_taken_for_the_results(capsys,
                                                                             monkeypatch):
    """`odin sim > /dev/full` wrote its results completely, then failed printing the
    summary: the error said the results were unchanged. Now it names the standard output.
    A write of a file that fails the same way (no filename: f.write) still says the
    results are replaced only when complete."""
    def main(argv):
        print("the summary")
        return 0
    monkeypatch.setattr("sys.stdout", _FullDisk())
    rc = errors.run(main, [], prog="odin-test")
    err = capsys.readouterr().err
    assert rc == 1 and err == (
        "error: no space left on device writing the standard output: what the command "
        "printed is cut short; free some space and run again (results are replaced only "
        "when complete: --out's metadata.json says whether they are)\n"), err
    monkeypatch.undo()
    rc, err = _run(capsys, OSError(errno.ENOSPC, "No space left on device"))
    assert rc == 1 and err.startswith("error: no space left on device: free some space") \
        and "previous ones are unchanged" in err, err
