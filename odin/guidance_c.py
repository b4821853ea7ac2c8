"""The mission guidance in C (odin/csrc/guidance.c), called through ctypes.

The C twin of odin.mission's guidance loop: the same law, the same switching, the same RK4 of
(9) and the tau_ud prefilter, compiled with the strict flags of the project's generated C
(C99, -Wall -Wextra -pedantic -Werror, libm only, no heap). tests/test_mission.py checks it
against the Python loop to 1e-9.
"""
from __future__ import annotations

import ctypes
import functools
import pathlib

import numpy as np

from . import errors, loader

CSRC = pathlib.Path(__file__).resolve().parent / "csrc" / "guidance.c"
STRICT = ("-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-O2", "-fPIC", "-shared")
MAX_WP = 64   # ODIN_GUIDANCE_MAX_WP in guidance.c


class Vehicle(ctypes.Structure):
    _fields_ = [("m", ctypes.c_double), ("J", ctypes.c_double), ("d_l", ctypes.c_double),
                ("d_r", ctypes.c_double), ("omega_ud", ctypes.c_double)]


class Cfg(ctypes.Structure):
    _fields_ = [("acceptance_radius", ctypes.c_double), ("lookahead", ctypes.c_double),
                ("tau_rd_max", ctypes.c_double), ("heading_gain", ctypes.c_double),
                ("loiter_tau_rd", ctypes.c_double), ("period", ctypes.c_double),
                ("substeps", ctypes.c_int)]


_D = ctypes.POINTER(ctypes.c_double)
_I = ctypes.POINTER(ctypes.c_int)


@functools.lru_cache(maxsize=None)
def library() -> ctypes.CDLL:
    """guidance.c compiled once into the loader's cache (loader.CompileError without a
    compiler or when it fails)."""
    compiler = loader.find_compiler()
    if compiler is None:
        raise loader.CompileError("the C guidance needs a C compiler (set CC or install "
                                  "cc/gcc); odin.mission falls back to Python")
    path = loader.compile_source(CSRC, CSRC.read_bytes(), "odin_guidance", compiler,
                                 flags=STRICT)
    lib = ctypes.CDLL(str(path))
    lib.odin_guidance_run.restype = ctypes.c_int
    lib.odin_guidance_run.argtypes = [ctypes.POINTER(Vehicle), _D, ctypes.c_int, _D, _D,
                                      ctypes.POINTER(Cfg), ctypes.c_int, _D, ctypes.c_int, _D,
                                      _I, _D, _D, _I, _I]
    lib.odin_guidance_step.restype = None
    lib.odin_guidance_step.argtypes = [_D, ctypes.c_int, _D, ctypes.c_int, _D,
                                       ctypes.POINTER(Cfg), _D, _D]
    lib.odin_guidance_switch.restype = ctypes.c_int
    lib.odin_guidance_switch.argtypes = [_D, ctypes.c_int, _D, ctypes.c_int, ctypes.c_double]
    return lib


_OK = []


def available() -> bool:
    """True when guidance.c compiles and loads here."""
    if not _OK:
        try:
            library()
            _OK.append(True)
        except (loader.CompileError, OSError):
            _OK.append(False)
    return _OK[0]


def _p(a, t=_D):
    return a.ctypes.data_as(t)


def structs(s, cfg):
    v = s.vehicle
    veh = Vehicle(v.m, v.J, v.d_l, v.d_r, s.reference.omega_ud)
    c = Cfg(cfg["acceptance_radius"], cfg["lookahead"], cfg["tau_rd_max"],
            cfg["heading_gain"], cfg["loiter_tau_rd"], cfg["guidance_period"],
            cfg["rk4_substeps"])
    return veh, c


def step(s, m, cfg, z, leg):
    """One evaluation of the C law: (tau_ud_cmd, tau_rd) at reference state z on ``leg``."""
    lib = library()
    _, c = structs(s, cfg)
    wp = np.ascontiguousarray(m.waypoints, float).ravel()
    cmd = np.ascontiguousarray(cfg["tau_ud_cmd"], float)
    zz = np.ascontiguousarray(z[:9], float)
    o1, o2 = ctypes.c_double(), ctypes.c_double()
    lib.odin_guidance_step(_p(zz), int(leg), _p(wp), len(m.waypoints), _p(cmd), ctypes.byref(c),
                           ctypes.byref(o1), ctypes.byref(o2))
    return o1.value, o2.value


class GuidanceInputError(errors.InputError):
    """The C guidance refused its input (more waypoints than MAX_WP)."""


def run(s, m, cfg, z0, n_max, deadlines):
    """The guidance loop in C, returning what odin.mission.run_python returns; ``deadlines``
    (s) the time each leg may take (odin.mission computes them)."""
    lib = library()
    veh, c = structs(s, cfg)
    wp = np.ascontiguousarray(m.waypoints, float).ravel()
    n_wp = len(m.waypoints)
    cmd = np.ascontiguousarray(cfg["tau_ud_cmd"], float)
    dl = np.ascontiguousarray(deadlines, float)
    z = np.ascontiguousarray(z0, float)
    Z = np.empty((n_max, 9))
    LEG = np.zeros(n_max, np.intc)
    CMD, TRD = np.empty(n_max), np.empty(n_max)
    KR = np.zeros(max(n_wp - 1, 1), np.intc)
    out = np.zeros(2, np.intc)
    Tg = cfg["guidance_period"]
    loiter_steps = int(round(m.loiter_time / Tg))
    code = lib.odin_guidance_run(ctypes.byref(veh), _p(wp), n_wp, _p(cmd), _p(dl),
                                 ctypes.byref(c), loiter_steps, _p(z), int(n_max), _p(Z),
                                 _p(LEG, _I), _p(CMD), _p(TRD), _p(KR, _I), _p(out, _I))
    if code == 3:
        raise GuidanceInputError("mission: the C guidance refused its input (waypoints "
                                 f"{n_wp}, at most {MAX_WP})")
    n, leg = int(out[0]), int(out[1])
    n_in = n - 1 if code == 0 else n      # the final sample carries no inputs
    T = [round(k * Tg, 12) for k in range(n)]
    reached = leg if code != 0 else n_wp - 1
    t_reach = [round(int(KR[i]) * Tg, 12) for i in range(min(reached, n_wp - 1))]
    return (T, [list(r) for r in Z[:n]], LEG[:n_in].tolist(), CMD[:n_in].tolist(),
            TRD[:n_in].tolist(), t_reach, code, leg)


def inside_circle_test(z, leg, wps, Ra):
    """odin_guidance_switch from Python (for the tests)."""
    wp = np.ascontiguousarray(wps, float).ravel()
    zz = np.ascontiguousarray(z, float)
    return library().odin_guidance_switch(_p(zz), int(leg), _p(wp), len(wps), float(Ra))

