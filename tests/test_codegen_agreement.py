"""Codegen check: the three faces of every generated function agree, element by element.

The reference is the SymPy face, closed_loop.specs(sigma) (the very expressions the C code and
the serialized functions were generated from), evaluated with mpmath at 30 digits. So these
tests show that the conversion SymPy -> CasADi -> C (and the serialized CasADi function) is
faithful to the derivation; they do not show that the derivation is right. That is the job of
the symbolic proofs (tests/test_symbolic_*.py, with derive/ pinned to independent expressions
in tests/test_symbolic_pinned.py).

Elements that hold a LieDerivative placeholder (in cost_*: V_Sigma_dot, ell, W, V4_dot, whose
dV/dt the emitter computes by CasADi AD, derive/casadi_emit.py) have no SymPy value to compare
with; they are left out here and checked independently against the mpmath reference of
odin/lyapunov.py by tests/test_reference.py::test_cost. Every placeholder-free element is
compared, and the C and serialized faces are compared on every element."""
import mpmath
import numpy as np
import pytest
import sympy as sp

from derive import casadi_emit, closed_loop
from conftest import RTOL_BACKENDS, RTOL_CODEGEN
from points import draw

SIGMAS = ("tanh", "algebraic")
SPECS = {sig: {s[0]: s for s in closed_loop.specs(sig)} for sig in SIGMAS}
N_POINTS = 3
# Absolute floor of the per-element comparison: an element passes when
# |a - b| <= rtol |b| + ATOL_CODEGEN_FLOOR. Only elements below about 1e-2 (rtol 1e-10) are
# judged by the floor rather than by rtol, so every element of size ~1 or more is checked to
# the full relative tolerance (measured worst relative error 2e-14, worst absolute error of an
# element below 1: 4e-16).
ATOL_CODEGEN_FLOOR = 1e-12


def _placeholder_free(spec):
    """Mask over the flat outputs: True where the element holds no LieDerivative placeholder."""
    flat = [sp.sympify(e) for _, es in spec[3] for e in es]
    return np.array([not e.atoms(casadi_emit.LieDerivative) for e in flat], dtype=bool)


def _sympy_eval(spec, point_inputs):
    """The placeholder-free elements of the SymPy face, at 30 digits."""
    _, _, inputs, outputs, _ = spec
    syms = [s for _, ss in inputs for s in ss]
    keep = _placeholder_free(spec)
    flat = [e for (_, es) in outputs for e in es]
    flat = [e for e, k in zip(flat, keep) if k]
    if not flat:
        return np.array([])
    f = sp.lambdify(syms, flat, modules="mpmath", cse=True)
    with mpmath.workdps(30):
        vals = f(*[mpmath.mpf(float(v)) for v in point_inputs])
    return np.array([float(v) for v in vals])


def _inputs(rng, spec):
    return [draw(rng, [str(s) for s in ss]) for _, ss in spec[2]]


def _close(a, b, rtol):
    """|a_i - b_i| <= rtol |b_i| + ATOL_CODEGEN_FLOOR for every element i: relative per
    element, not scaled by the largest element of the output."""
    assert a.shape == b.shape
    return bool(np.all(np.abs(a - b) <= rtol * np.abs(b) + ATOL_CODEGEN_FLOOR))


def _worst(a, b):
    """The element with the largest relative deviation, for the failure message."""
    rel = np.abs(a - b) / np.maximum(np.abs(b), ATOL_CODEGEN_FLOOR)
    i = int(np.argmax(rel)) if rel.size else 0
    return {"element": i, "got": a[i], "reference": b[i], "relative": rel[i]} if rel.size else {}


@pytest.mark.parametrize("sigma", SIGMAS)
@pytest.mark.parametrize("name", sorted(SPECS["tanh"]))
def test_three_faces_agree(name, sigma, rng):
    """compiled C == SymPy face (RTOL_CODEGEN) on every placeholder-free element and compiled
    C == serialized (RTOL_BACKENDS) on every element, at N_POINTS seeded points."""
    from odin import loader
    spec = SPECS[sigma][name]
    keep = _placeholder_free(spec)
    fc = loader.library(sigma, "compiled").function(name)
    fs = loader.library(sigma, "serialized").function(name)
    for _ in range(N_POINTS):
        args = _inputs(rng, spec)
        c = np.concatenate([np.array(o).ravel() for o in fc.call(args)])
        s = np.concatenate([np.array(o).ravel() for o in fs.call(args)])
        ref = _sympy_eval(spec, np.concatenate(args))
        assert _close(c[keep], ref, RTOL_CODEGEN), (name, _worst(c[keep], ref))
        assert _close(c, s, RTOL_BACKENDS), (name, _worst(c, s))


@pytest.mark.parametrize("name", ["ode_sf", "ode_of"])
def test_jacobian_compiled_matches_serialized(name, lib, lib_serialized, rng):
    spec = SPECS["tanh"][name]
    jc = lib.function(name).jacobian()
    js = lib_serialized.function(name).jacobian()
    args = _inputs(rng, spec)
    outs = [np.array(o) for o in lib.function(name).call(args)]
    a = np.array(jc.call(args + outs)[1])  # d ode / d x
    b = np.array(js.call(args + outs)[1])
    assert a.shape == (len(spec[2][1][1]),) * 2
    assert _close(a.ravel(), b.ravel(), RTOL_BACKENDS), _worst(a.ravel(), b.ravel())


def test_saturation_alternative_runs():
    """The algebraic saturation x/sqrt(1+x^2) derives, generates and drives a simulation."""
    from odin import core, loader, params
    s = params.fast(feedback="state", saturation="algebraic", t_final=60.0)
    r = core.simulate(s, loader.library("algebraic"))
    assert np.abs(r.diag["errors"][-1]).max() < 1e-3
    # the estimates obey the bounds with this sigma too (Theorem 4.1, item 2)
    _within_bounds(r)


def _within_bounds(r):
    b = r.scenario.bounds
    for i, comp in enumerate(("Eu", "Ev", "Er")):
        col = r.diag["tau_hat"][:, i]
        assert col.min() >= getattr(b, f"tau_{comp}_min")
        assert col.max() <= getattr(b, f"tau_{comp}_max")
