"""The integrators of the closed loop: which one runs, and those in C.

dx/dt = f(t, x, p_k) on each segment [t_k, t_k+1] of constant inputs p_k (s), the state
carried across the cuts and the integrator restarted at each (odin.core's segments; a
sampled-data loop's periods are segments too). Five integrators:

- ``cvodes``: CVODES BDF with the generated exact Jacobian, through CasADi (odin.core).
- ``dop853``: Dormand-Prince 8(5,3) with dense output of order 7 (Hairer, Norsett, Wanner,
  Solving ODEs I, Sec. II.5 and II.10; Hairer's code DOP853), written in C (odin/csrc/dop853.c),
  calling the generated function through its C ABI: one C call runs every segment of a run and
  writes the state at every output time. Its step control is SciPy's solve_ivp(method="DOP853")
  (tests/test_integrator.py compares the accepted steps); its stiffness test is Hairer's.
- ``rodas``: Hairer's RODAS, the stiffly accurate Rosenbrock method of order 4(3) with dense
  output of order 3 (Hairer, Wanner, Solving ODEs II, Sec. IV.7 and VI.3; Hairer's code
  RODAS), in C (odin/csrc/rodas.c) on the generated exact Jacobian (jac_ode_*), one C call per
  run as dop853. Selectable for the continuous loop (core.simulate); ``auto`` never picks it:
  on the Section 6 state-feedback run at 1e-10 it takes about ten times CVODES' steps (its
  order and the tolerance, not stability, set the step; docs/speed.md). The sampled-data
  loop and the Monte Carlo refuse it (ParameterError naming the setting).
- ``adams``: the variable-step, variable-order Adams-Bashforth-Moulton PECE method of
  Shampine and Gordon (Computer Solution of Ordinary Differential Equations, 1975: the codes
  DE/STEP/INTRP, as SLATEC's DDEABM and MATLAB's ode113), orders 1 to 12 with local
  extrapolation, in C (odin/csrc/adams.c), one C call per run as dop853 and with its
  arguments. Two evaluations per step and a step that grows with the order: for the
  non-stiff output-feedback loop it needs a fraction of dop853's evaluations
  (docs/speed.md). Selectable for the continuous loop and the Monte Carlo; ``auto`` does not
  pick it; the sampled-data loop refuses it.
- ``bdf``: the variable-order (1 to 5) backward differentiation formulas in Shampine and
  Reichelt's NDF form, SciPy's scipy.integrate.BDF statement for statement (the same accepted
  steps, evaluations, Jacobians and LU factorizations on stiff test problems,
  tests/test_bdf.py), in C (odin/csrc/bdf.c) on the generated exact Jacobian, one C call per
  run with rodas' arguments (the Monte Carlo: one call per run). Selectable for the
  continuous loop and the Monte Carlo: on the Section 6 state-feedback run at 1e-10 it is
  about 3 times faster than CVODES through CasADi with the same error, but ``auto`` does not
  pick it: with observer gains 200 times the paper's and more, or at loose tolerances, SciPy's
  algorithm is far less accurate or far slower than CVODES (docs/speed.md). The sampled-data
  loop refuses it.

``auto`` chooses by loop: the output-feedback loop is not stiff (its most negative eigenvalue
is about -2.7 1/s along the Section 6 run), so dop853 runs it, with Hairer's stiffness test
switched on: a run it flags as stiff is re-run with CVODES. The state-feedback observers (rate
k_El Delta, about -260 1/s along the run) make that loop stiff: CVODES runs it. dop853 needs the
compiled library; with the serialized backend ``auto`` is CVODES.
"""
from __future__ import annotations

import ctypes
import functools
import threading
import pathlib
import warnings

import casadi as ca
import numpy as np

from . import errors, loader, params

CSRC = pathlib.Path(__file__).resolve().parent / "csrc" / "dop853.c"
RODAS_SRC = CSRC.parent / "rodas.c"      # includes dop853.c
ADAMS_SRC = CSRC.parent / "adams.c"      # includes dop853.c
BDF_SRC = CSRC.parent / "bdf.c"          # includes rodas.c, which includes dop853.c
STATS = ("steps", "rejected_steps", "rhs_evals", "outputs", "stiff_steps", "logged_steps")
RODAS_STATS = ("steps", "rejected_steps", "rhs_evals", "outputs", "jac_evals",
               "decompositions", "logged_steps")
CODES = {0: "ok", 1: "more than max_num_steps steps between two output times",
         2: "step size below 10 ulp of t",
         3: "the right-hand side (or its Jacobian) failed or was not finite",
         4: "the loop is stiff (Hairer's test: h |lambda| > 6.1 on 15 steps)",
         5: "out of memory", 6: "bad input (an output time outside its segment; adams: a "
                           "tolerance below the rounding level, rtol < 4 eps)",
         7: "interrupted", 8: "the iteration matrix is singular (rodas: I/(h gamma) - J 5 "
                              "times in a row; bdf: I - cJ down to a step of 10 ulp)"}
STIFF, INTERRUPTED = 4, 7
# -O3: its loop vectorization makes the stage sums about 1.2x faster than -O2 (the generated
# code keeps the loader's -O2). NATIVE adds the vector instructions of this machine's CPU
# (about 3 % of a Section 6 run) with floating-point contraction off, so the numbers are those
# of the portable build, bit for bit; the CPU's identity is part of the cache key (a cache
# shared by machines of other CPUs never loads a library built for another). A compiler that
# refuses these options gets CFLAGS.
CFLAGS = ("-O3", "-fPIC", "-shared")
NATIVE = ("-march=native", "-ffp-contract=off")


class IntegratorError(errors.RunError):
    """dop853 stopped early. ``code`` is the C return code (see CODES), ``outputs`` the number
    of output samples written before it stopped."""

    def __init__(self, message, code, outputs):
        super().__init__(message)
        self.code, self.outputs = code, outputs


def choose(feedback: str, requested: str, backend: str) -> str:
    """The integrator that runs: ``requested`` unless 'auto' (dop853 for output feedback on
    the compiled backend when the C integrator can be built, cvodes otherwise). An unknown
    ``requested`` is a ParameterError (params.INTEGRATORS)."""
    if not (isinstance(requested, str) and requested in params.INTEGRATORS):
        raise params.ParameterError(f"solver.integrator must be one of {params.INTEGRATORS}: "
                                    f"got {requested!r}")
    if requested != "auto":
        return requested
    return "dop853" if feedback == "output" and backend == "compiled" and available() else "cvodes"


def available() -> bool:
    """True when the C integrator can be built and loaded (a C compiler and odin/csrc/);
    auto falls back to CVODES otherwise, with a warning the first time."""
    if _AVAILABLE:
        return _AVAILABLE[0]
    try:
        _c_library()
        _AVAILABLE.append(True)
    except (loader.CompileError, OSError, AttributeError) as e:   # AttributeError: not ours
        warnings.warn(f"the dop853 integrator is not available ({e}): CVODES runs every "
                      "loop", loader.CacheWarning, stacklevel=3)
        _AVAILABLE.append(False)
    return _AVAILABLE[0]


_AVAILABLE = []


def _poll():
    """Called from C every 32 steps in a worker thread (the Monte Carlo batches): 1 once
    Ctrl-C arrived (the main thread's handler records it; handlers never run here)."""
    return int(errors.interrupted())


_POLL_T = ctypes.c_void_p
_POLL_FN = ctypes.CFUNCTYPE(ctypes.c_int)(_poll)       # kept alive: C holds its address
_POLL_CALLBACK = ctypes.cast(_POLL_FN, ctypes.c_void_p).value
# in the main thread the C call holds the GIL (ctypes.PyDLL) and polls PyErr_CheckSignals:
# Ctrl-C runs the Python handler there, the run stops within 32 steps and the
# KeyboardInterrupt it raised propagates from the call
_CHECK_SIGNALS = ctypes.cast(ctypes.pythonapi.PyErr_CheckSignals, ctypes.c_void_p).value


def _handle_and_poll(py_library=None, c_library=None):
    """(the library to call, the poll function) for the current thread: in the main thread
    the library loaded as a PyDLL (the poll checks Python's signals), else the plain CDLL
    (the poll only reads the flag). Default: the dop853 library."""
    if threading.current_thread() is threading.main_thread():
        return (py_library or _py_library)(), _CHECK_SIGNALS
    return (c_library or _c_library)(), _POLL_CALLBACK


def _run_buffers(integrator, x0, tseg, pseg, tout, n_stats, log_steps, with_initial):
    """The arrays a C run reads and fills: (tseg, tout, nout, pseg, x, full, xout, st,
    hlog); ``full`` holds the samples (its first row x0 ``with_initial``), ``xout`` the rows
    the C code writes, ``st`` the statistics, ``hlog`` the logged step sizes."""
    tseg, tout, nout = Dop853._layout(tseg, tout)
    pseg = _per_segment("pseg", pseg, (), len(tseg) - 1, integrator.np)
    x = _sized("x0", x0, (integrator.n,), "the state").copy()
    full = np.zeros((len(tout) + int(with_initial), integrator.n))
    if with_initial:
        full[0] = x
    xout = full[int(with_initial):]
    st = np.zeros(n_stats, dtype=np.int64)
    hlog = np.zeros(max(log_steps, 1))
    return tseg, tout, nout, pseg, x, full, xout, st, hlog


def _batch_buffers(integrator, x0s, nseg, psegs, nout, n_stats, out):
    """The arrays a batch of runs reads and fills: (x0s, psegs, xout, st, codes), the
    initial states a copy (the C code leaves each run's final state there), every argument
    checked against the integrator's sizes; ``out`` as _out_buffer takes it."""
    x0s = np.array(x0s, float, order="C")
    x0s = _sized("x0s", x0s, (len(x0s), integrator.n), "runs x the state")
    nrun = x0s.shape[0]
    psegs = _per_segment("psegs", psegs, (nrun,), nseg, integrator.np)
    xout = _out_buffer(out, (nrun, nout, integrator.n), "runs x output times x the state",
                       inputs=(("psegs", psegs),))
    return (x0s, psegs, xout, np.zeros((nrun, n_stats), dtype=np.int64),
            np.zeros(nrun, dtype=np.int32))


def _run_stats(names, st, hlog, log_steps):
    """The statistics of a C run as a dict of ``names``, with the logged step sizes."""
    stats = dict(zip(names, (int(v) for v in st)))
    if log_steps:
        stats["h"] = hlog[:stats["logged_steps"]].copy()
    return stats


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped a run: ``samples`` are the rows of its samples as ``run`` returns
    them, the first ``rows`` of them written (``extra``: the sampled loop's controls), so a
    caller can keep what was computed. The C runs raise it, and the sampled loop's CVODES
    periods (odin.sampled) too."""

    def __init__(self, samples, rows, extra=None):
        super().__init__("interrupted during integration")
        self.samples, self.rows, self.extra = samples, rows, extra


def _call_keeping(call, samples, rows, extra=None):
    """``call()`` (a C run), its return code; on Ctrl-C (the KeyboardInterrupt the main
    thread's poll raises from the call, or code 7) a RunInterrupted with the rows written,
    ``rows()`` of them."""
    try:
        code = call()
    except KeyboardInterrupt:
        raise RunInterrupted(samples, rows(), extra) from None
    if code == INTERRUPTED:
        raise RunInterrupted(samples, rows(), extra)
    return code


@functools.lru_cache(maxsize=None)
def _c_library() -> ctypes.CDLL:
    """odin/csrc/dop853.c compiled once into the loader's verified cache."""
    return _declare(ctypes.CDLL(str(_build(CSRC, CSRC.read_bytes(), "odin_dop853"))))


def _including_dop853(src, name):
    """The library of ``src``, a file that includes dop853.c, compiled once into the cache
    (the cache key: both files)."""
    return ctypes.CDLL(str(_build(src, CSRC.read_bytes() + src.read_bytes(), name)))


@functools.lru_cache(maxsize=None)
def _rodas_library() -> ctypes.CDLL:
    """odin/csrc/rodas.c (with the dop853.c it includes) compiled once into the cache."""
    return _declare_rodas(_including_dop853(RODAS_SRC, "odin_rodas"))


@functools.lru_cache(maxsize=None)
def _py_rodas_library() -> ctypes.PyDLL:
    """_rodas_library through ctypes.PyDLL (the main thread's runs, see _handle_and_poll)."""
    return _declare_rodas(ctypes.PyDLL(_rodas_library()._name))


@functools.lru_cache(maxsize=None)
def _bdf_library() -> ctypes.CDLL:
    """odin/csrc/bdf.c (with the rodas.c and dop853.c it includes) compiled once into the
    cache (the cache key: the three files)."""
    code = CSRC.read_bytes() + RODAS_SRC.read_bytes() + BDF_SRC.read_bytes()
    return _declare_bdf(ctypes.CDLL(str(_build(BDF_SRC, code, "odin_bdf"))))


@functools.lru_cache(maxsize=None)
def _py_bdf_library() -> ctypes.PyDLL:
    """_bdf_library through ctypes.PyDLL (the main thread's runs, see _handle_and_poll)."""
    return _declare_bdf(ctypes.PyDLL(_bdf_library()._name))


@functools.lru_cache(maxsize=None)
def _adams_library() -> ctypes.CDLL:
    """odin/csrc/adams.c (with the dop853.c it includes) compiled once into the cache."""
    return _declare_adams(_including_dop853(ADAMS_SRC, "odin_adams"))


@functools.lru_cache(maxsize=None)
def _py_adams_library() -> ctypes.PyDLL:
    """_adams_library through ctypes.PyDLL (the main thread's runs, see _handle_and_poll)."""
    return _declare_adams(ctypes.PyDLL(_adams_library()._name))


def _build(src, code, name):
    """The library of ``src`` (cache key ``code``) in the loader's cache, with the native
    flags if the compiler takes them; into the fallback cache when the cache cannot be
    written."""
    compiler = loader.find_compiler()
    if compiler is None:
        raise loader.CompileError("the C integrators (dop853, rodas, adams, bdf) need a C "
                                  "compiler (set CC or install cc/gcc), or choose --integrator "
                                  "cvodes")
    native = CFLAGS[:1] + NATIVE + (f"-DODIN_CPU={_cpu_id()}",) + CFLAGS[1:]
    try:
        return loader.compile_first(src, code, name, compiler, None, (native, CFLAGS))
    except OSError as e:
        second = loader.fallback_cache_dir()
        reason = f"{e.strerror or e}{': ' + str(e.filename) if e.filename else ''}"
        warnings.warn(f"the cache folder {loader.cache_dir()} cannot be used ({reason}): "
                      f"compiling the integrator into {second} instead (set ODIN_CACHE to "
                      "choose another)", loader.CacheWarning, stacklevel=4)
        return loader.compile_first(src, code, name, compiler, second, (native, CFLAGS))


def _cpu_id() -> str:
    """12 hex digits naming this CPU: its model and feature flags (Linux /proc/cpuinfo), else
    what the platform module says."""
    import hashlib
    import platform
    text = f"{platform.machine()} {platform.processor()}"
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            keep = [ln for ln in f.read().splitlines()
                    if ln.split(":")[0].strip() in ("model name", "flags", "Features",
                                                    "CPU part", "vendor_id")]
        text += "\n".join(sorted(set(keep)))
    except OSError:
        pass
    return hashlib.sha256(text.encode()).hexdigest()[:12]


@functools.lru_cache(maxsize=None)
def _py_library() -> ctypes.PyDLL:
    """The same library through ctypes.PyDLL: calls hold the GIL and check Python's error flag
    on return (the main thread's runs, see _handle_and_poll)."""
    return _declare(ctypes.PyDLL(_c_library()._name))


def _declare(c):
    P, I, L = ctypes.c_void_p, ctypes.c_int, ctypes.c_long
    D = ctypes.c_double
    c.odin_dop853_run.argtypes = [P, P, I, P, I, I, I, P, P, L, P, P, P, P, D, D, L, I, P, P, L,
                                  _POLL_T]
    c.odin_dop853_run.restype = I
    c.odin_dop853_batch.argtypes = [P, P, I, P, I, I, I, P, P, L, P, P, L, I, P, P, D, D, L, I,
                                    P, P, _POLL_T]
    c.odin_dop853_batch.restype = I
    c.odin_dop853_tableau.argtypes = [P] * 5
    c.odin_dop853_step.argtypes = [P, P, I, P, I, I, P, D, D, P, D, P, P]
    c.odin_dop853_step.restype = I
    c.odin_sampled_run.argtypes = [P, P, P, P, P, P, P, L, D, D, P, P, P, P, I, P, P, D, D, L,
                                   P, P, _POLL_T, P, P, P, P]
    c.odin_sampled_run.restype = I
    c.odin_eval_samples.argtypes = [P, P, I, P, I, I, P, L, P, P, L, P, P, L]
    c.odin_eval_samples.restype = I
    return c


def _declare_adams(c):
    _declare(c)       # the library holds dop853.c's functions too
    c.odin_adams_run.argtypes = c.odin_dop853_run.argtypes
    c.odin_adams_run.restype = ctypes.c_int
    c.odin_adams_batch.argtypes = c.odin_dop853_batch.argtypes
    c.odin_adams_batch.restype = ctypes.c_int
    return c


def _declare_rodas(c):
    P, I, L, D = ctypes.c_void_p, ctypes.c_int, ctypes.c_long, ctypes.c_double
    c.odin_rodas_run.argtypes = [P, P, I, P, I, I, P, P, I, P, I, I, P, P, I, I, P, P, L, P,
                                 P, P, P, D, D, L, P, P, L, _POLL_T]
    c.odin_rodas_run.restype = I
    c.odin_rodas_step.argtypes = [P, P, I, P, I, I, P, P, I, P, I, I, P, P, I, P, D, D, P, D,
                                  P, P, P]
    c.odin_rodas_step.restype = I
    c.odin_rodas_tableau.argtypes = [P] * 5
    return c


def _declare_bdf(c):
    _declare_rodas(c)     # the library holds rodas.c's functions too
    c.odin_bdf_run.argtypes = c.odin_rodas_run.argtypes
    c.odin_bdf_run.restype = ctypes.c_int
    return c


def rodas_tableau():
    """(gamma and c2..c4, a (6 x 5), c (6 x 5), d1..d4, the dense output's d (2 x 5)) of
    the C code, in rodas.f's transformed form (for the test of the order conditions)."""
    g, a, cc, d, dd = np.zeros(4), np.zeros((6, 5)), np.zeros((6, 5)), np.zeros(4), \
        np.zeros((2, 5))
    _rodas_library().odin_rodas_tableau(*(x.ctypes.data for x in (g, a, cc, d, dd)))
    return g, a, cc, d, dd


def tableau():
    """(c, A, e3, e5, D) of the C code, as arrays (for the test of their transcription)."""
    c, A, e3, e5, D = (np.zeros(16), np.zeros((16, 16)), np.zeros(13), np.zeros(13),
                       np.zeros((4, 16)))
    _c_library().odin_dop853_tableau(*(a.ctypes.data for a in (c, A, e3, e5, D)))
    return c, A, e3, e5, D


def _ptr(a):
    return a.ctypes.data if a is not None else None


def _sized(name, a, shape, what):
    """``a`` as a contiguous float array of ``shape``; a ValueError naming ``name`` and both
    shapes otherwise (the C code reads and writes as many values as the shape says)."""
    a = np.ascontiguousarray(a, float)
    if a.shape != tuple(shape):
        raise ValueError(f"{name} must have shape {tuple(shape)} ({what}): got {a.shape}")
    return a


def _out_buffer(out, shape, what, zero=True, inputs=()):
    """``out`` (zeroed unless not ``zero``) when it is a writeable, C-contiguous float64
    array of ``shape`` (a buffer the caller reuses) that shares no memory with ``inputs``
    ((name, array) pairs the call reads), a new array when it is None; a ValueError naming
    ``out`` otherwise (the C code writes as many values as the shape says, and would
    overwrite an input it is still reading)."""
    if out is None:
        return np.zeros(shape) if zero else np.empty(shape)
    if not (isinstance(out, np.ndarray) and out.dtype == np.float64
            and out.flags.c_contiguous and out.flags.writeable and out.shape == tuple(shape)):
        got = (f"shape {out.shape}, dtype {out.dtype}" if isinstance(out, np.ndarray)
               else type(out).__name__)
        raise ValueError(f"out must be a writeable, C-contiguous float64 array of shape "
                         f"{tuple(shape)} ({what}): got {got}")
    for name, a in inputs:
        if np.shares_memory(out, a):
            raise ValueError(f"out must not share memory with {name}: the call writes out "
                             f"while it reads {name}")
    if zero:
        out.fill(0.0)
    return out


def _per_segment(name, a, lead, nseg, np_):
    """``a`` (lead + (nseg, np_) values) reshaped so; a ValueError naming ``name`` otherwise."""
    a = np.ascontiguousarray(a, float)
    if a.size != int(np.prod(lead, dtype=np.int64)) * nseg * np_:
        raise ValueError(f"{name} must hold {tuple(lead) + (nseg, np_)} values (runs, "
                         f"segments, inputs of a segment): got shape {a.shape}")
    return a.reshape(*lead, nseg, np_)


def _check_tolerances(rtol, atol, max_steps=0):
    """rtol and atol real, finite and > 0; max_steps (the accepted steps allowed between two
    output times, as CVODES' mxstep) a whole number >= 0, 0 for no limit. ValueError."""
    if not (params.is_real(rtol) and params.is_real(atol)):
        raise ValueError(f"rtol and atol must be numbers: got rtol = {rtol!r}, "
                         f"atol = {atol!r}")
    if not (np.isfinite(rtol) and np.isfinite(atol) and rtol > 0 and atol > 0):
        raise ValueError(f"rtol and atol must be finite and > 0: got rtol = {rtol!r}, "
                         f"atol = {atol!r}")
    if not (params.is_whole(max_steps) and 0 <= max_steps <= 2 ** 63 - 1):
        raise ValueError(f"max_steps must be a whole number >= 0 (0: no limit): got "
                         f"{max_steps!r}")


class Dop853:
    """dop853 on a compiled CasADi function f: dx/dt = f(...) where f
    has inputs in the generated order; 't' (if any) and 'x' are the time (s) and state, every
    other input is held constant on a segment and given per segment as one vector (the inputs
    one after the other, their elements in manifest order)."""

    _libraries = (None, None)      # _handle_and_poll's: the dop853 library
    _run_name, _batch_name = "odin_dop853_run", "odin_dop853_batch"

    def __init__(self, path, F, state="x", time="t"):
        """``path``: the compiled library holding the C function named F.name(); ``F``: the
        same function as a casadi.Function (its input names and sizes)."""
        self.c = (self._libraries[1] or _c_library)()
        gen = ctypes.CDLL(str(path))
        fname = F.name()
        self.f = ctypes.cast(getattr(gen, fname), ctypes.c_void_p).value
        self.work = ctypes.cast(getattr(gen, f"{fname}_work"), ctypes.c_void_p).value
        self._gen = gen      # keeps the library loaded while the pointers are used
        names = [F.name_in(i) for i in range(F.n_in())]
        self.sizes = np.array([F.nnz_in(i) for i in range(F.n_in())], dtype=np.int64)
        self.x_index = names.index(state)
        self.t_index = names.index(time) if time in names else -1
        self.n = int(self.sizes[self.x_index])
        self.np = int(sum(s for i, s in enumerate(self.sizes)
                          if i not in (self.x_index, self.t_index)))

    _LAYOUTS = {}

    @classmethod
    def _layout(cls, tseg, tout):
        """(tseg, tout, the number of output times in each segment) as contiguous arrays, kept
        for the next run on the same times (read only: the C code never writes them)."""
        tseg = np.ascontiguousarray(tseg, float)
        tout = np.ascontiguousarray(tout, float)
        key = (tseg.tobytes(), tout.tobytes())
        hit = cls._LAYOUTS.get(key)
        if hit is not None:
            return hit
        if tseg.ndim != 1 or len(tseg) < 2 or tout.ndim != 1:
            raise ValueError(f"tseg must be 1-D with at least 2 cut times and tout 1-D: got "
                             f"shapes {tseg.shape} and {tout.shape}")
        for name, a in (("tseg", tseg), ("tout", tout)):
            if not np.all(np.isfinite(a)):
                i = int(np.argmin(np.isfinite(a)))
                raise ValueError(f"{name} must be finite: {name}[{i}] = {float(a[i])}")
            if np.any(np.diff(a) < 0):
                i = int(np.argmax(np.diff(a) < 0))
                raise ValueError(f"{name} must not decrease: {name}[{i}] = {float(a[i])!r} "
                                 f"> {name}[{i + 1}] = {float(a[i + 1])!r}")
        # output times in (t_k, t_k+1]: a sample at a cut closes the segment before it
        nout = np.diff(np.searchsorted(tout, tseg, side="right")).astype(np.int32)
        if np.any(tout <= tseg[0]) or np.any(tout > tseg[-1]):
            raise ValueError("output times must lie in (t_0, t_end] of the segments")
        out = (tseg.copy(), tout.copy(), np.ascontiguousarray(nout))
        for a in out:
            a.flags.writeable = False
        if len(cls._LAYOUTS) > 64:
            cls._LAYOUTS.clear()
        cls._LAYOUTS[key] = out
        return out

    def run(self, x0, tseg, pseg, tout, rtol, atol, max_steps=100000, detect_stiff=False,
            log_steps=0, with_initial=False):
        """x at every time of ``tout`` (len(tout) x n), the final state, the statistics (dict
        of STATS) and the C return code (0: done). ``tseg`` (nseg + 1 cut times, s),
        ``pseg`` (nseg x np). ``max_steps``: the accepted steps allowed between two output
        times (0: no limit). ``log_steps``: keep the first so many accepted step sizes (s) in
        stats['h']. ``with_initial``: the first row of the samples is x0 (len(tout) + 1 rows;
        the C code writes the others in place). Rows after the last written one (a run that
        stopped early, see stats['outputs']) are zero."""
        _check_tolerances(rtol, atol, max_steps)
        tseg, tout, nout, pseg, x, full, xout, st, hlog = _run_buffers(
            self, x0, tseg, pseg, tout, len(STATS), log_steps, with_initial)
        c, poll = _handle_and_poll(*self._libraries)
        code = _call_keeping(lambda: getattr(c, self._run_name)(
            self.f, self.work, len(self.sizes), _ptr(self.sizes), self.t_index, self.x_index,
            len(tseg) - 1, _ptr(tseg), _ptr(pseg), self.np, _ptr(nout), _ptr(tout), _ptr(x),
            _ptr(xout), rtol, atol, max_steps, int(detect_stiff), _ptr(st),
            _ptr(hlog) if log_steps else None, log_steps, poll),
            full, lambda: int(st[STATS.index("outputs")]) + int(with_initial))
        return full, x, _run_stats(STATS, st, hlog, log_steps), code

    def step(self, t, x, p, h, theta=0.5, direct=False):
        """One step of size h (s) from (t, x) with inputs p, without step control: (x at
        t + h of order 8, the dense output at t + theta h). The dense output is evaluated as
        ``run`` does for a step holding many samples (its coefficients F, then Horner), or
        with ``direct`` as for a step holding few (straight from the stages)."""
        x = _sized("x", x, (self.n,), "the state").copy()
        p = _sized("p", np.ravel(p), (self.np,), "the inputs of a segment")
        y, yd = np.zeros(self.n), np.zeros(self.n)
        code = self.c.odin_dop853_step(self.f, self.work, len(self.sizes), _ptr(self.sizes),
                                       self.t_index, self.x_index, _ptr(p), t, h, _ptr(x),
                                       theta, _ptr(y), _ptr(yd))
        if code:
            raise IntegratorError(CODES.get(code, str(code)), code, 0)
        return x, (yd if direct else y)

    def batch(self, x0s, tseg, psegs, tout, rtol, atol, max_steps=100000, detect_stiff=False,
              out=None):
        """``run`` for many runs (x0s: nrun x n, psegs: nrun x nseg x np) in one C call:
        (xout nrun x len(tout) x n, stats nrun x len(STATS), codes nrun). The GIL is released
        during the call, so threads run batches in parallel. ``out``: an array of xout's
        shape to fill and return as xout (a caller's reused buffer), else a new one."""
        _check_tolerances(rtol, atol, max_steps)
        tseg, tout, nout = self._layout(tseg, tout)
        x0s, psegs, xout, st, codes = _batch_buffers(self, x0s, len(tseg) - 1, psegs,
                                                     len(tout), len(STATS), out)
        nrun = len(x0s)
        c, poll = _handle_and_poll(*self._libraries)
        getattr(c, self._batch_name)(
            self.f, self.work, len(self.sizes), _ptr(self.sizes), self.t_index, self.x_index,
            len(tseg) - 1, _ptr(tseg), _ptr(psegs), self.np, _ptr(nout), _ptr(tout),
            len(tout), nrun, _ptr(x0s), _ptr(xout), rtol, atol, max_steps, int(detect_stiff),
            _ptr(st), _ptr(codes), poll)
        if np.any(codes == INTERRUPTED):
            raise KeyboardInterrupt("interrupted during integration")
        return xout, st, codes


class Adams(Dop853):
    """The Adams-Bashforth-Moulton PECE method of Shampine and Gordon (odin/csrc/adams.c) on a
    compiled CasADi function f, with Dop853's arguments and results: ``run`` and ``batch``
    (stats as STATS: 'stiff_steps' counts the accepted steps that DE's stiffness indicator,
    50 steps in a row at order <= 4, flags; with ``detect_stiff`` a run that exceeds
    max_steps while it is on returns code 4). ``step`` (one dop853 step) is not Adams'."""

    _libraries = (_py_adams_library, _adams_library)
    _run_name, _batch_name = "odin_adams_run", "odin_adams_batch"

    def step(self, *a, **k):
        raise NotImplementedError("Adams is a multistep method: use run")


class Rodas:
    """RODAS (odin/csrc/rodas.c: Hairer's stiffly accurate Rosenbrock method of order 4(3))
    on a compiled CasADi function f (inputs as for Dop853) and its generated exact Jacobian
    jac_<f> (the function CasADi generates beside f: inputs those of f and then seeds of
    zero size, output jac_ode_x its Jacobian with respect to x)."""

    _libraries = (_py_rodas_library, _rodas_library)
    _run_name = "odin_rodas_run"

    def __init__(self, path, F, state="x", time="t", jac_out="jac_ode_x"):
        self.c = self._libraries[1]()
        gen = ctypes.CDLL(str(path))
        self._gen = gen
        fname = F.name()
        J = ca.external(f"jac_{fname}", str(path))
        self.fns = []
        for name in (fname, f"jac_{fname}"):
            self.fns += [ctypes.cast(getattr(gen, name), ctypes.c_void_p).value,
                         ctypes.cast(getattr(gen, f"{name}_work"), ctypes.c_void_p).value]
        names = [F.name_in(i) for i in range(F.n_in())]
        jnames = [J.name_in(i) for i in range(J.n_in())]
        if jnames[:len(names)] != names or any(J.nnz_in(i) for i in range(len(names),
                                                                          J.n_in())):
            raise ValueError(f"jac_{fname}: its inputs do not start with those of {fname}")
        self.sizes = np.array([F.nnz_in(i) for i in range(F.n_in())], dtype=np.int64)
        self.jsizes = np.array([J.nnz_in(i) for i in range(J.n_in())], dtype=np.int64)
        self.x_index = names.index(state)
        self.t_index = names.index(time) if time in names else -1
        self.n = int(self.sizes[self.x_index])
        self.np = int(sum(s for i, s in enumerate(self.sizes)
                          if i not in (self.x_index, self.t_index)))
        self.jn_out = J.n_out()
        self.jx_out = J.index_out(jac_out)
        sp = J.sparsity_out(self.jx_out)
        if sp.size1() != self.n or sp.size2() != self.n:
            raise ValueError(f"jac_{fname}: {jac_out} is not {self.n} x {self.n}")
        colind, row = sp.get_ccs()
        self.colind = np.array(colind, dtype=np.int64)
        self.row = np.array(row, dtype=np.int64)
        # f does not depend on t when the Jacobian's t column is structurally zero
        t_out = f"jac_ode_{time}"
        self.autonomous = int(self.t_index < 0 or (t_out in [J.name_out(i) for i in
                                                              range(J.n_out())]
                                                   and J.nnz_out(t_out) == 0))
        self._J = J

    def _args(self):
        return (*self.fns[:2], len(self.sizes), _ptr(self.sizes), self.t_index, self.x_index,
                *self.fns[2:], len(self.jsizes), _ptr(self.jsizes), self.jn_out, self.jx_out,
                _ptr(self.colind), _ptr(self.row), self.autonomous)

    def run(self, x0, tseg, pseg, tout, rtol, atol, max_steps=100000, log_steps=0,
            with_initial=False):
        """As Dop853.run: (samples, final state, statistics (dict of RODAS_STATS), C return
        code)."""
        _check_tolerances(rtol, atol, max_steps)
        tseg, tout, nout, pseg, x, full, xout, st, hlog = _run_buffers(
            self, x0, tseg, pseg, tout, len(RODAS_STATS), log_steps, with_initial)
        c, poll = _handle_and_poll(*self._libraries)
        code = _call_keeping(lambda: getattr(c, self._run_name)(
            *self._args(), len(tseg) - 1, _ptr(tseg), _ptr(pseg), self.np, _ptr(nout),
            _ptr(tout), _ptr(x), _ptr(xout), rtol, atol, max_steps, _ptr(st),
            _ptr(hlog) if log_steps else None, log_steps, poll),
            full, lambda: int(st[RODAS_STATS.index("outputs")]) + int(with_initial))
        return full, x, _run_stats(RODAS_STATS, st, hlog, log_steps), code

    def step(self, t, x, p, h, theta=0.5):
        """One step of size h from (t, x) without step control: (solution of order 4, the
        embedded one of order 3, the dense output at t + theta h)."""
        x = _sized("x", x, (self.n,), "the state")
        p = _sized("p", np.ravel(p), (self.np,), "the inputs of a segment")
        y, ye, yd = np.zeros(self.n), np.zeros(self.n), np.zeros(self.n)
        code = self.c.odin_rodas_step(*self._args(), _ptr(p), t, h, _ptr(x), theta, _ptr(y),
                                      _ptr(ye), _ptr(yd))
        if code:
            raise IntegratorError(CODES.get(code, str(code)), code, 0)
        return y, ye, yd


class Bdf(Rodas):
    """The variable-order BDF (NDF) of SciPy's scipy.integrate.BDF (odin/csrc/bdf.c) on a
    compiled CasADi function f and its generated exact Jacobian, with Rodas's arguments and
    results (stats as RODAS_STATS; 'rejected_steps' counts the error-test and Newton
    failures). ``step`` (one RODAS step) is not the BDF's."""

    _libraries = (_py_bdf_library, _bdf_library)
    _run_name = "odin_bdf_run"

    def step(self, *a, **k):
        raise NotImplementedError("BDF is a multistep method: use run")

    def batch(self, x0s, tseg, psegs, tout, rtol, atol, max_steps=100000, detect_stiff=False,
              out=None):
        """``run`` for many runs (x0s: nrun x n, psegs: nrun x nseg x np), one C call each,
        as Dop853.batch returns them: (xout nrun x len(tout) x n, stats nrun x
        len(RODAS_STATS), codes nrun); ``out`` as there. ``detect_stiff`` has no meaning
        here (the method is for stiff loops) and is ignored. From a worker thread each call
        releases the GIL."""
        x0s, psegs, xout, st, codes = _batch_buffers(self, x0s, len(np.ravel(tseg)) - 1, psegs,
                                                     len(np.ravel(tout)), len(RODAS_STATS),
                                                     out)
        for k in range(len(x0s)):
            xout[k], _, s, codes[k] = self.run(x0s[k], tseg, psegs[k], tout, rtol, atol,
                                               max_steps)
            st[k] = [s[name] for name in RODAS_STATS]
        return xout, st, codes


def rodas(lib: loader.Library, fname: str) -> Rodas:
    """The Rodas of ``fname`` in ``lib``, built once."""
    key = ("rodas", str(lib.path), fname)
    if key not in _INSTANCES:
        _INSTANCES[key] = Rodas(_compiled(lib, "rodas"), lib.function(fname))
    return _INSTANCES[key]


class SampledLoop:
    """The sampled-data loop of odin.sampled in one C call (odin_sampled_run in dop853.c): at
    every sample the compiled step function, then dop853 on the plant over the period with the
    held control (restarted every period; the plant alone is not stiff in either feedback
    mode: its rates are those of the damping, d/m)."""

    def __init__(self, path, step, plant):
        self.c = _c_library()
        gen = ctypes.CDLL(str(path))
        self._gen = gen
        self.fns = []
        for F in (step, plant):
            name = F.name()
            self.fns += [ctypes.cast(getattr(gen, name), ctypes.c_void_p).value,
                         ctypes.cast(getattr(gen, f"{name}_work"), ctypes.c_void_p).value]
        self.step_in = np.array([step.nnz_in(i) for i in range(step.n_in())], dtype=np.int64)
        self.step_out = np.array([step.nnz_out(i) for i in range(step.n_out())], dtype=np.int64)
        self.plant_in = np.array([plant.nnz_in(i) for i in range(plant.n_in())], dtype=np.int64)
        expect_step = ["Ts", "substeps", "meas", "xi", "ref", "pre", "cmd", "p"]
        if ([step.name_in(i) for i in range(step.n_in())] != expect_step
                or [plant.name_in(i) for i in range(plant.n_in())] != ["x", "tau", "p", "env"]):
            raise ValueError(f"{step.name()}/{plant.name()}: inputs not in the order the C "
                             "sampled-data loop reads them")

    def run(self, z0, cmd, Ts, substeps, p, env, i_meas, delay, rtol, atol, max_steps,
            pp=None, err=None, limits=None, commanded=None):
        """(Z (K + 1) x nz, TAU (K + 1) x 2 with NaN in the last row, periods completed, C
        return code, plant integrator statistics) for K = len(cmd) - 1 periods. The
        departures that keep the plant's equations (see odin_sampled_run): ``pp`` the plant's
        parameters, ``err`` ((K + 1) x 6) the sensor errors, ``limits`` (tau_u_max,
        tau_r_max, rate_u_max Ts, rate_r_max Ts, rate on/off); ``commanded`` ((K + 1) x 2,
        filled) receives the controller's command."""
        _check_tolerances(rtol, atol, max_steps)
        K = len(cmd) - 1
        Z = np.zeros((K + 1, len(z0)))
        Z[0] = z0
        TAU = np.full((K + 1, 2), np.nan)
        opt = [None if a is None else np.ascontiguousarray(a, float)
               for a in (pp, err, limits)]
        if commanded is not None and (commanded.shape != (K + 1, 2)
                                      or not commanded.flags.c_contiguous):
            raise ValueError("commanded must be a C-contiguous (K + 1) x 2 array")
        st = np.zeros(len(STATS), dtype=np.int64)
        done = ctypes.c_long(0)
        cmd = np.ascontiguousarray(cmd, float)
        p, env = np.ascontiguousarray(p, float), np.ascontiguousarray(env, float)
        i_meas = np.ascontiguousarray(i_meas, np.int32)
        c, poll = _handle_and_poll()
        code = _call_keeping(lambda: c.odin_sampled_run(
            *self.fns[:2], _ptr(self.step_in), _ptr(self.step_out), *self.fns[2:],
            _ptr(self.plant_in), K, Ts, float(substeps), _ptr(cmd), _ptr(p), _ptr(env),
            _ptr(i_meas), int(delay), _ptr(Z), _ptr(TAU), rtol, atol, max_steps, _ptr(st),
            ctypes.addressof(done), poll, *(_ptr(a) for a in opt), _ptr(commanded)),
            Z, lambda: done.value + 1, TAU)      # Z's rows 0..done: the periods completed
        return Z, TAU, done.value, code, dict(zip(STATS, (int(v) for v in st)))


def sampled_loop(lib: loader.Library, mode: str, plant: str) -> SampledLoop:
    """The SampledLoop of step_<mode> and ``plant`` in ``lib``, built once."""
    key = ("sampled", str(lib.path), mode, plant)
    if key not in _INSTANCES:
        _INSTANCES[key] = SampledLoop(_compiled(lib), lib.function(f"step_{params.SUFFIX[mode]}"),
                                      lib.function(plant))
    return _INSTANCES[key]


class AtSamples:
    """y_j = g(x_j, p_k(j)) for a compiled CasADi function g (the generated diagnostics
    and cost: inputs x and p) at every sample j, in one C call: the same compiled code
    casadi.external would call for each column of a map, so the same numbers, without
    building a map."""

    def __init__(self, path, G, state="x"):
        self.c = _c_library()
        gen = ctypes.CDLL(str(path))
        gname = G.name()
        self.g = ctypes.cast(getattr(gen, gname), ctypes.c_void_p).value
        self.work = ctypes.cast(getattr(gen, f"{gname}_work"), ctypes.c_void_p).value
        self._gen = gen
        self.names = [G.name_out(i) for i in range(G.n_out())]
        self.in_sizes = np.array([G.nnz_in(i) for i in range(G.n_in())], dtype=np.int64)
        self.out_sizes = np.array([G.nnz_out(i) for i in range(G.n_out())], dtype=np.int64)
        for i in range(G.n_out()):
            if G.size2_out(i) != 1 or G.nnz_out(i) != G.size1_out(i):
                raise ValueError(f"{gname}: output {self.names[i]} is not a dense column")
        self.x_index = [G.name_in(i) for i in range(G.n_in())].index(state)

    def __call__(self, X, pseg, seg, out=None):
        """{output name: array (nsamp x size)} at the rows of X (nsamp x n), segment seg[j]
        of pseg (nseg x np) for sample j. ``out``: an array (nsamp x the outputs' total
        size) to fill (a caller's reused buffer; the arrays returned are views of it)."""
        X = np.ascontiguousarray(X, float)
        nx = int(self.in_sizes[self.x_index])
        X = _sized("X", X, (len(X), nx), "samples x the state")
        width = int(self.in_sizes.sum()) - nx
        pseg = np.ascontiguousarray(pseg, float)
        if pseg.ndim != 2 or pseg.shape[1] < width:
            raise ValueError(f"pseg must be segments x at least {width} values (the inputs "
                             f"other than the state, in order): got shape {pseg.shape}")
        seg = np.ascontiguousarray(seg, np.int32)
        if seg.shape != (len(X),) or (len(seg) and (seg.min() < 0 or seg.max() >= len(pseg))):
            raise ValueError(f"seg must give each of the {len(X)} samples a segment in 0.."
                             f"{len(pseg) - 1}: got shape {seg.shape}"
                             + (f", values {seg.min()}..{seg.max()}" if seg.size else ""))
        row = int(self.out_sizes.sum())
        out = _out_buffer(out, (X.shape[0], row), "samples x the outputs", zero=False,
                          inputs=(("X", X), ("pseg", pseg)))
        code = self.c.odin_eval_samples(
            self.g, self.work, len(self.in_sizes), _ptr(self.in_sizes), self.x_index,
            len(self.out_sizes), _ptr(self.out_sizes), X.shape[0], _ptr(X), _ptr(pseg),
            pseg.shape[1], _ptr(seg), _ptr(out), row)
        if code:
            raise RuntimeError(f"evaluating at the samples failed: {CODES.get(code, code)}")
        cuts = np.cumsum(self.out_sizes)[:-1]
        return dict(zip(self.names, np.split(out, cuts, axis=1)))


_INSTANCES = {}


def _compiled(lib, which="dop853"):
    if lib.backend != "compiled":
        from .params import ParameterError     # a conflict of settings: exit 2
        why = getattr(lib, "why_serialized", None)
        raise ParameterError(f"solver.integrator = {which} (--integrator {which}) calls the "
                             "compiled generated code, "
                             + (f"which cannot run here ({why})" if why else
                                "not the serialized backend (--backend serialized)")
                             + ": choose --integrator cvodes or auto")
    return lib.path


def require_compiled(lib):
    """The path of ``lib``'s compiled library; a ParameterError naming both settings when the
    library is the serialized one (dop853 calls the compiled C)."""
    return _compiled(lib)


def dop853(lib: loader.Library, fname: str) -> Dop853:
    """The Dop853 of ``fname`` in ``lib``, built once."""
    key = ("dop853", str(lib.path), fname)
    if key not in _INSTANCES:
        _INSTANCES[key] = Dop853(_compiled(lib), lib.function(fname))
    return _INSTANCES[key]


def bdf(lib: loader.Library, fname: str) -> Bdf:
    """The Bdf of ``fname`` in ``lib``, built once."""
    key = ("bdf", str(lib.path), fname)
    if key not in _INSTANCES:
        _INSTANCES[key] = Bdf(_compiled(lib, "bdf"), lib.function(fname))
    return _INSTANCES[key]


def adams(lib: loader.Library, fname: str) -> Adams:
    """The Adams of ``fname`` in ``lib``, built once."""
    key = ("adams", str(lib.path), fname)
    if key not in _INSTANCES:
        _INSTANCES[key] = Adams(_compiled(lib, "adams"), lib.function(fname))
    return _INSTANCES[key]


def at_samples(lib: loader.Library, gname: str) -> AtSamples:
    """The AtSamples of ``gname`` in ``lib``, built once."""
    key = ("samples", str(lib.path), gname)
    if key not in _INSTANCES:
        _INSTANCES[key] = AtSamples(_compiled(lib), lib.function(gname))
    return _INSTANCES[key]
