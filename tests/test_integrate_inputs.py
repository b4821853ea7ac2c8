"""The arrays odin.integrate's classes hand to C are checked first: the C code reads and
writes as many values as the function's sizes say, so a short state, parameter vector or
sample index read and wrote past the caller's buffers (heap corruption, found under
AddressSanitizer), unsorted output times read dense-output stages never written (garbage
rows with code 0), and decreasing cut times skipped a segment silently. Each now raises a
ValueError naming the argument and both shapes or the offending values."""
import numpy as np
import pytest

from odin import core, integrate, loader, params

CLASSES = ("dop853", "adams", "rodas", "bdf")


@pytest.fixture(scope="module")
def loop():
    """The Section 6 output-feedback loop: (library, function name, x0, tseg, P, tout)."""
    lib = loader.library("tanh", "compiled")
    s = params.paper().replace(solver={"t_final": 2.0, "dt": 0.5})
    fname = "ode_of"
    segs = core.segments(s)
    tseg = [segs[0][0]] + [b for _, b, _, _ in segs]
    P = np.array([core.parameter_vector(lib, fname, s, c, r) for _, _, c, r in segs])
    return lib, fname, core.initial_state(lib, s), tseg, P, core.output_grid(s)[1:]


def _integrator(lib, fname, which):
    return getattr(integrate, which)(lib, fname)


@pytest.mark.parametrize("which", CLASSES)
def test_a_short_state_is_refused(loop, which):
    lib, fname, x0, tseg, P, tout = loop
    b = _integrator(lib, fname, which)
    with pytest.raises(ValueError, match=r"x0 must have shape \(21,\) \(the state\): got "
                                         r"\(5,\)"):
        b.run(x0[:5], tseg, P, tout, 1e-8, 1e-8)


@pytest.mark.parametrize("which", CLASSES)
def test_a_short_parameter_table_is_refused(loop, which):
    lib, fname, x0, tseg, P, tout = loop
    b = _integrator(lib, fname, which)
    with pytest.raises(ValueError, match=r"pseg must hold \(1, \d+\) values"):
        b.run(x0, tseg, P[:, :-1], tout, 1e-8, 1e-8)


@pytest.mark.parametrize("which", ("dop853", "adams", "bdf"))
def test_a_batch_of_short_states_is_refused(loop, which):
    lib, fname, x0, tseg, P, tout = loop
    b = _integrator(lib, fname, which)
    with pytest.raises(ValueError, match=r"x0s must have shape \(3, 21\) \(runs x the "
                                         r"state\): got \(3, 20\)"):
        b.batch(np.tile(x0[:-1], (3, 1)), tseg, np.tile(P, (3, 1, 1)), tout, 1e-8, 1e-8)
    with pytest.raises(ValueError, match=r"psegs must hold \(3, 1, \d+\) values"):
        b.batch(np.tile(x0, (3, 1)), tseg, np.tile(P, (2, 1, 1)), tout, 1e-8, 1e-8)


@pytest.mark.parametrize("tseg_tout, says", [
    (([0.0, 2.0], [1.0, 0.5, 1.5]), r"tout must not decrease: tout\[0\] = 1.0 > tout\[1\] = "
                                    r"0.5"),
    (([0.0, 2.0, 1.0, 3.0], [0.5, 1.5]), r"tseg must not decrease: tseg\[1\] = 2.0 > "
                                         r"tseg\[2\] = 1.0"),
    (([0.0, 2.0], [0.5, np.nan]), r"tout must be finite: tout\[1\] = nan"),
    (([0.0, np.inf], [0.5]), r"tseg must be finite: tseg\[1\] = inf"),
    (([0.0], [0.5]), r"tseg must be 1-D with at least 2 cut times"),
])
@pytest.mark.parametrize("which", CLASSES)
def test_times_out_of_order_are_refused(loop, which, tseg_tout, says):
    lib, fname, x0, _, P, _ = loop
    tseg, tout = tseg_tout
    b = _integrator(lib, fname, which)
    nseg = max(len(tseg) - 1, 1)
    with pytest.raises(ValueError, match=says):
        b.run(x0, tseg, np.tile(P[0], (nseg, 1)), tout, 1e-8, 1e-8)


@pytest.mark.parametrize("rtol, atol", [(0.0, 1e-8), (1e-8, -1e-8), (np.nan, 1e-8),
                                        (1e-8, np.inf)])
@pytest.mark.parametrize("which", CLASSES)
def test_tolerances_must_be_positive_and_finite(loop, which, rtol, atol):
    lib, fname, x0, tseg, P, tout = loop
    with pytest.raises(ValueError, match="rtol and atol must be finite and > 0"):
        _integrator(lib, fname, which).run(x0, tseg, P, tout, rtol, atol)


def test_one_step_checks_its_arguments(loop):
    lib, fname, x0, _, P, _ = loop
    with pytest.raises(ValueError, match=r"p must have shape \(\d+,\) \(the inputs of a "
                                         r"segment\): got \(3,\)"):
        integrate.dop853(lib, fname).step(0.0, x0, P[0][:3], 0.01)
    with pytest.raises(ValueError, match=r"x must have shape \(21,\) \(the state\): got "
                                         r"\(4,\)"):
        integrate.rodas(lib, fname).step(0.0, x0[:4], P[0], 0.01)


def test_samples_must_name_a_segment_that_exists(loop):
    lib, fname, x0, _, P, _ = loop
    g = integrate.at_samples(lib, "diagnostics_of")
    X = np.tile(x0, (3, 1))
    with pytest.raises(ValueError, match=r"seg must give each of the 3 samples a segment in "
                                         r"0..0: got shape \(3,\), values 0..1"):
        g(X, P, [0, 0, 1])
    with pytest.raises(ValueError, match=r"X must have shape \(3, 21\)"):
        g(X[:, :-1], P, [0, 0, 0])
    # the checks do not refuse what is right: the same values as one call per sample
    rows = g(X, P, [0, 0, 0])
    one = g(X[:1], P, [0])
    for name, v in rows.items():
        np.testing.assert_array_equal(v, np.tile(one[name], (3, 1)))


@pytest.mark.parametrize("which", CLASSES)
def test_a_state_that_is_not_finite_fails_the_run(loop, which):
    """Code 3 from every integrator; adams returned 0 with non-finite rows."""
    lib, fname, x0, tseg, P, tout = loop
    x = x0.copy()
    x[0] = np.inf
    _, _, st, code = _integrator(lib, fname, which).run(x, tseg, P, tout, 1e-8, 1e-8)
    assert code == 3 and st["outputs"] == 0, (code, st)


@pytest.mark.parametrize("which", ("dop853", "adams", "bdf"))
def test_a_batch_fills_a_reused_buffer_as_a_new_array(loop, which):
    """``out`` (the Monte Carlo reuses its buffers): the same samples as a new array, whatever
    the buffer held, and a run that stops at once leaves zero rows there too (the rows after
    the last written one are zero, as in a new array)."""
    lib, fname, x0, tseg, P, tout = loop
    b = _integrator(lib, fname, which)
    x0s = np.array([x0, np.full_like(x0, np.nan), x0 * 0.5])     # run 1 fails at t = 0
    fresh, st, codes = b.batch(x0s, tseg, np.tile(P, (3, 1, 1)), tout, 1e-8, 1e-8)
    assert codes[1] != 0 and codes[0] == codes[2] == 0 and np.all(fresh[1] == 0.0)
    buf = np.full((3, len(tout), len(x0)), np.nan)
    got, st2, codes2 = b.batch(x0s, tseg, np.tile(P, (3, 1, 1)), tout, 1e-8, 1e-8, out=buf)
    assert got is buf and np.array_equal(got, fresh) and np.array_equal(codes2, codes)


@pytest.mark.parametrize("bad, says", [
    (lambda k: np.zeros((3, k + 1, 21)), r"got shape \(3, 5, 21\), dtype float64"),
    (lambda k: np.zeros((3, k, 21), np.float32), r"got shape \(3, 4, 21\), dtype float32"),
    (lambda k: np.zeros((3, 21, k)).transpose(0, 2, 1), r"got shape \(3, 4, 21\), dtype "
                                                        r"float64"),       # not contiguous
    (lambda k: [[0.0]], r"got list"),
])
def test_a_batch_refuses_an_unfit_buffer(loop, bad, says):
    lib, fname, x0, tseg, P, tout = loop
    assert len(tout) == 4
    b = _integrator(lib, fname, "dop853")
    with pytest.raises(ValueError, match=r"out must be a writeable, C-contiguous float64 array "
                                         r"of shape \(3, 4, 21\) \(runs x output times x the "
                                         r"state\): " + says):
        b.batch(np.tile(x0, (3, 1)), tseg, np.tile(P, (3, 1, 1)), tout, 1e-8, 1e-8,
                out=bad(len(tout)))


def test_diagnostics_fill_a_reused_buffer(loop):
    lib, fname, x0, tseg, P, tout = loop
    d = integrate.at_samples(lib, "diagnostics_of")
    X = np.array([x0, x0 * 0.9, x0 * 1.1])
    Pd = P[:1]
    fresh = d(X, Pd, [0, 0, 0])
    row = sum(v.shape[1] for v in fresh.values())
    buf = np.full((3, row), np.nan)
    got = d(X, Pd, [0, 0, 0], out=buf)
    assert all(np.array_equal(got[k], fresh[k]) for k in fresh)
    with pytest.raises(ValueError, match=rf"out must be .* of shape \(3, {row}\) \(samples x "
                                         r"the outputs\): got shape \(2, "):
        d(X, Pd, [0, 0, 0], out=np.zeros((2, row)))


def test_a_buffer_that_shares_memory_with_an_input_is_refused(loop):
    """``out`` overlapping the parameters (a batch) or the samples (the diagnostics) would be
    overwritten while the C code reads them: the runs failed with code 3, the diagnostics
    came out wrong. Now a ValueError names both."""
    lib, fname, x0, tseg, P, tout = loop
    b = _integrator(lib, fname, "dop853")
    P3 = np.tile(P, (3, 1, 1))
    buf = np.zeros((3, len(tout), len(x0)))
    inside = buf.reshape(-1)[:P3.size].reshape(P3.shape)
    inside[...] = P3
    with pytest.raises(ValueError, match=r"out must not share memory with psegs"):
        b.batch(np.tile(x0, (3, 1)), tseg, inside, tout, 1e-8, 1e-8, out=buf)
    d = integrate.at_samples(lib, "diagnostics_of")
    X = np.tile(x0, (4, 1))
    out = np.zeros((4, int(d.out_sizes.sum())))
    Xin = out.reshape(-1)[-X.size:].reshape(X.shape)
    Xin[...] = X
    with pytest.raises(ValueError, match=r"out must not share memory with X"):
        d(Xin, P[:1], [0, 0, 0, 0], out=out)
