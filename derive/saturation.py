"""Smooth saturation functions of Definition 3.1.

Each entry maps a name to sigma(x) as a SymPy expression builder. Any function that is smooth,
odd, increasing (sigma' > 0) with limits +-1 qualifies; its derivatives are taken exactly by
sympy.diff wherever the design needs them.
"""
import sympy as sp

SATURATIONS = {
    # tanh, the choice of Section 6.
    "tanh": lambda x: sp.tanh(x),
    # x / sqrt(1 + x^2): algebraic, slower approach to the limits.
    "algebraic": lambda x: x / sp.sqrt(1 + x**2),
}
DEFAULT = "tanh"


def get(name):
    """The saturation builder called ``name``; an unknown name is an error listing the choices."""
    try:
        return SATURATIONS[name]
    except KeyError:
        raise ValueError(f"unknown saturation {name!r}; choose one of {sorted(SATURATIONS)}") from None


def vector(sigma, v):
    """sigma applied elementwise, Definition 3.1: sigma(col(x1..xn)) = col(sigma(x1)..sigma(xn))."""
    return sp.Matrix([sigma(e) for e in v])
