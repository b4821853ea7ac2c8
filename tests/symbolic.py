"""Helpers for the symbolic proofs: a total time derivative along given rates, and a zero test
that simplifies a difference to exactly 0."""
import sympy as sp


def D(expr, rates):
    """Total time derivative of expr along the vector field {coordinate symbol: rate}."""
    if isinstance(expr, sp.MatrixBase):
        return expr.applyfunc(lambda e: D(e, rates))
    return sum((sp.diff(expr, q) * f for q, f in rates.items()), sp.Integer(0))


def is_zero(expr):
    """True when expr simplifies to exactly 0 (expand first: cheap and often enough)."""
    expr = sp.sympify(expr)
    if isinstance(expr, sp.MatrixBase):
        return all(is_zero(e) for e in expr)
    e = sp.expand(expr)
    if e == 0:
        return True
    e = sp.expand(sp.expand_trig(e))
    if e == 0:
        return True
    return sp.simplify(e) == 0
