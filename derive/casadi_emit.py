"""SymPy -> CasADi SX converter owned by the project.

Common subexpressions are eliminated with sympy.cse first; every remaining node is mapped
one-to-one onto a CasADi operation. A node without a mapping raises UnsupportedNode naming it,
so nothing is silently approximated (sympy.lambdify would, for Piecewise, Max, sign, ...).

A LieDerivative placeholder dV/dt = (dV/dx) f(x) is converted by CasADi algorithmic
differentiation (casadi.jtimes on the SX graph of V and f), not by sympy.diff.
"""
import casadi as ca
import sympy as sp

# SymPy function class -> CasADi function of the same mathematics.
_FUNCTIONS = {
    sp.sin: ca.sin, sp.cos: ca.cos, sp.tan: ca.tan, sp.atan: ca.atan, sp.asin: ca.asin,
    sp.acos: ca.acos, sp.tanh: ca.tanh, sp.sinh: ca.sinh, sp.cosh: ca.cosh, sp.exp: ca.exp,
    sp.log: ca.log, sp.asinh: ca.asinh, sp.atanh: ca.atanh,
}


class LieDerivative(sp.Dummy):
    """dV/dt = (dV/dx) f(x), the derivative of V along x' = f(x), as a placeholder symbol.

    The SymPy expressions V, x, f ride along; to_sx replaces the symbol by
    casadi.jtimes(V, x, f), the same chain rule by algorithmic differentiation, exact up to
    floating-point rounding. A Dummy: each placeholder is its own symbol, never shared."""

    def __new__(cls, name, V, x, f):
        obj = super().__new__(cls, name, real=True)
        obj.V, obj.x, obj.f = sp.sympify(V), list(x), list(f)
        return obj


class UnsupportedNode(TypeError):
    """A SymPy node the converter has no exact CasADi mapping for."""

    def __init__(self, node):
        self.node = node
        super().__init__(f"cannot convert SymPy node {type(node).__name__} "
                         f"({sp.srepr(node)[:200]}) to CasADi; the converter maps only "
                         f"Add, Mul, Pow, numbers, pi, E, atan2 and "
                         f"{sorted(f.__name__ for f in _FUNCTIONS)}")


def _number(e):
    if e.is_Integer:
        return ca.SX(int(e))
    if e.is_Rational:
        return ca.SX(int(e.p)) / ca.SX(int(e.q))
    if e.is_Float or e in (sp.pi, sp.E):
        return ca.SX(float(e))
    raise UnsupportedNode(e)


def _convert(e, env, memo):
    hit = memo.get(e)
    if hit is not None:
        return hit
    if e.is_Symbol:
        try:
            out = env[e]
        except KeyError:
            raise KeyError(f"symbol {e} is neither an input nor a common subexpression") from None
    elif e.is_Number or e in (sp.pi, sp.E):
        out = _number(e)
    elif e.is_Add:
        args = [_convert(a, env, memo) for a in e.args]
        out = args[0]
        for a in args[1:]:
            out = out + a
    elif e.is_Mul:
        args = [_convert(a, env, memo) for a in e.args]
        out = args[0]
        for a in args[1:]:
            out = out * a
    elif e.is_Pow:
        base = _convert(e.base, env, memo)
        ex = e.exp
        if ex == sp.Rational(1, 2):
            out = ca.sqrt(base)
        elif ex == -sp.Rational(1, 2):
            out = 1 / ca.sqrt(base)
        elif ex == -1:
            out = 1 / base
        elif ex.is_Integer and ex < 0:
            out = 1 / ca.constpow(base, int(-ex))
        elif ex.is_Integer:
            out = ca.constpow(base, int(ex))
        elif ex.is_Rational:
            out = ca.constpow(base, _number(ex))
        else:
            out = ca.power(base, _convert(ex, env, memo))
    elif isinstance(e, sp.atan2):
        out = ca.atan2(_convert(e.args[0], env, memo), _convert(e.args[1], env, memo))
    elif isinstance(e, sp.Function) and type(e) in _FUNCTIONS:
        out = _FUNCTIONS[type(e)](_convert(e.args[0], env, memo))
    else:
        raise UnsupportedNode(e)
    memo[e] = out
    return out


def to_sx(exprs, inputs):
    """Convert a list of SymPy expressions to CasADi SX.

    ``inputs`` maps each SymPy symbol to an SX scalar. Returns a list of SX scalars, one per
    expression, with common subexpressions shared."""
    env = dict(inputs)
    exprs = [sp.sympify(e) for e in exprs]
    lie = sorted({d for e in exprs for d in e.atoms(LieDerivative)}, key=sp.default_sort_key)
    # the derivatives along the same (x, f) in one forward sweep: jtimes of the stacked V's
    # (one directional derivative of f's graph instead of one per V)
    groups = {}
    for d in lie:
        groups.setdefault((tuple(d.x), tuple(d.f)), []).append(d)
    for (xs, fs), ds in groups.items():
        conv = to_sx([d.V for d in ds] + list(fs), env)
        Vs, f = conv[:len(ds)], conv[len(ds):]
        J = ca.jtimes(ca.vertcat(*Vs), ca.vertcat(*[env[s] for s in xs]), ca.vertcat(*f))
        for i, d in enumerate(ds):
            env[d] = J[i]
    replacements, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("_cse"), order="canonical")
    memo = {}
    for sym, sub in replacements:
        env[sym] = _convert(sub, env, memo)
    return [_convert(e, env, memo) for e in reduced]
