"""Small CasADi test problems in the generated code's DAE layout (inputs t, x, z, p, u;
outputs ode, alg, quad, zero), generated as C and compiled like the project's code, for the C
integrators' tests (tests/test_integrator.py, test_rodas.py, test_adams.py, test_bdf.py)."""
import signal
import threading
import time

import casadi as ca
import numpy as np

from odin import errors, integrate, loader


def dae(name, t, x, p, ode):
    """dx/dt = ode(t, x, p) as a Function laid out like the generated ode_* functions."""
    z, u = ca.SX.sym("z", 0), ca.SX.sym("u", 0)
    return ca.Function(name, [t, x, z, p, u], [ode, ca.SX(0, 1), ca.SX(0, 1), ca.SX(0, 1)],
                       ["t", "x", "z", "p", "u"], ["ode", "alg", "quad", "zero"])


def compiled(F, folder, jacobian=False):
    """F (and its Jacobian jac_<F>, as derive emits it, with ``jacobian``) generated as C and
    compiled like the project's code: the library's path."""
    name = F.name()
    cg = ca.CodeGenerator(f"{name}.c")
    cg.add(F)
    if jacobian:
        cg.add(F.jacobian())
    cg.generate(str(folder) + "/")
    src = folder / f"{name}.c"
    return loader.compile_source(src, src.read_bytes(), name, loader.find_compiler(), folder)


def check_nan_rhs(make, folder, name, jacobian=False):
    """x' = sqrt(p0 - t), NaN after t = p0 = 2, run by ``make(path, F)`` (an integrator of
    odin.integrate): it stops with code 3 (the right-hand side was not finite, not merely a
    step too small), and every output before p0 is on the exact solution
    x = (2/3) (p0^(3/2) - (p0 - t)^(3/2))."""
    t, x, p = ca.SX.sym("t"), ca.SX.sym("x", 1), ca.SX.sym("p", 1)
    F = dae(name, t, x, p, ca.sqrt(p[0] - t))
    integrator = make(compiled(F, folder, jacobian), F)
    tout = np.arange(1, 31) * 0.1
    X, _, st, code = integrator.run([0.0], [0.0, 3.0], [[2.0]], tout, 1e-10, 1e-10)
    assert code == 3, integrate.CODES.get(code)
    k = st["outputs"]
    assert 19 <= k <= 20
    exact = 2 / 3 * (2.0 ** 1.5 - (2.0 - tout[:k]) ** 1.5)
    np.testing.assert_allclose(X[:k, 0], exact, rtol=1e-7, atol=1e-9)


def check_ctrl_c(main_call, worker_calls):
    """``main_call()``, a run of many seconds, raises KeyboardInterrupt within a second of a
    Ctrl-C in the main thread (the C code polls Python's signals every 32 steps; the call
    holds the GIL, so the signal comes from the kernel, a timer, and its handler is Python's
    Ctrl-C handler); each of ``worker_calls`` raises it in a worker thread when the flag that
    odin.errors' handler sets is up."""
    import pytest
    old = signal.signal(signal.SIGALRM, signal.default_int_handler)
    t0 = time.monotonic()
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.3)
        with pytest.raises(KeyboardInterrupt):
            main_call()
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    assert time.monotonic() - t0 < 1.0
    caught = []

    def worker():
        for call in worker_calls:
            try:
                call()
            except KeyboardInterrupt as e:
                caught.append(e)
    errors._INTERRUPT.set()
    try:
        th = threading.Thread(target=worker)
        th.start()
        th.join(10)
    finally:
        errors._INTERRUPT.clear()
    assert len(caught) == len(worker_calls)


def check_time_origin(make, folder, jacobian=False, origins=(0.0, 1e3, 1e4, 1e5, 1e6, 1e7)):
    """A rotation of radius 1000 at 1 rad/s, x = 1000 (cos(t - t0), sin(t - t0)), over 20 s
    at rtol = atol = 1e-10 from each origin t0, by ``make(path, F)`` (an integrator of
    odin.integrate): the same error against the exact solution (within 2x) and the same work
    (within 2 %) from every origin. At t = 1e7 a double's spacing is 1.9e-9 s, in which x
    moves by 1.9e-6: an integrator that steps by h but labels the result t + h rounded drifts
    by up to half of it a step."""
    t, x, p = ca.SX.sym("t"), ca.SX.sym("x", 2), ca.SX.sym("p", 1)
    F = dae("rotation", t, x, p, ca.vertcat(-p[0] * x[1], p[0] * x[0]))
    integ = make(compiled(F, folder, jacobian=jacobian), F)
    A, runs = 1000.0, {}
    for t0 in origins:
        tout = t0 + np.linspace(0.0, 20.0, 41)[1:]
        X, _, st, code = integ.run([A, 0.0], [t0, t0 + 20.0], [[1.0]], tout, 1e-10, 1e-10,
                                   10 ** 5)
        assert code == 0 and st["outputs"] == 40, (t0, code, st)
        exact = A * np.c_[np.cos(tout - t0), np.sin(tout - t0)]
        runs[t0] = (np.max(np.abs(X - exact)) / A, st["steps"])
    err0, steps0 = runs[origins[0]]
    assert err0 < 1e-7, runs
    for err, steps in runs.values():
        assert err < 2 * err0 and abs(steps / steps0 - 1) < 0.02, runs
