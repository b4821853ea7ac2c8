"""Small CasADi test problems in the generated code's DAE layout (inputs t, x, z, p, u;
outputs ode, alg, quad, zero), generated as C and compiled like the project's code, for the C
integrators' tests (tests/test_integrator.py, test_rodas.py, test_adams.py)."""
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
