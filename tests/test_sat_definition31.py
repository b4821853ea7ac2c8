"""Definition 3.1 for every saturation of derive/saturation.py, proved symbolically, and proof
that the emitted code uses exactly these functions.

Definition 3.1 (11): sigma is smooth and
 1) sigma(0) = 0, sigma(x) x > 0 for x != 0;
 2) sigma(-x) = -sigma(x), (x - y)[sigma(x) - sigma(y)] >= 0;
 3) lim_{x -> +-oo} sigma(x) = +-1, |sigma(x)| <= 1, sigma'(x) > 0,
for all (x, y) in R^2. (The definition also names a constant eps0 that plays no role in it.)
Each property is shown by a difference simplified to exactly 0 and SymPy's assumption system
on closed forms (positive symbols, cosh(x) > 0, 1 + x^2 > 0), or by the exact argument stated.
"""
import ast
import inspect
import json

import pytest
import sympy as sp

from derive import closed_loop, emit, saturation
from derive.symbols import Symbols

pytestmark = pytest.mark.symbolic

x = sp.Symbol("x", real=True)
xp = sp.Symbol("xp", positive=True)

# sigma'(x) and 1 - sigma(x)^2 in closed form, each visibly positive, derived by hand:
# tanh' = 1 - tanh^2 = 1/cosh^2; (x/sqrt(1 + x^2))' = (1 + x^2)^(-3/2),
# 1 - x^2/(1 + x^2) = 1/(1 + x^2).
CLOSED = {
    "tanh": {"dsigma": 1 / sp.cosh(x)**2, "one_minus_sq": 1 / sp.cosh(x)**2,
             "denominators": [sp.cosh(x)]},
    "algebraic": {"dsigma": (1 + x**2)**sp.Rational(-3, 2), "one_minus_sq": 1 / (1 + x**2),
                  "denominators": [1 + x**2]},
}
NAMES = sorted(saturation.SATURATIONS)


def test_every_saturation_has_a_closed_form_here():
    """A saturation added to derive/ without its proof here fails this test."""
    assert set(NAMES) == set(CLOSED)


@pytest.mark.parametrize("name", NAMES)
def test_definition31(name):
    s = saturation.get(name)(x)
    c = CLOSED[name]
    # smooth: built from smooth functions (tanh = sinh/cosh, sqrt) with a denominator or
    # radicand that is positive on R, hence never 0
    assert all(d.is_positive for d in c["denominators"])
    # 1) sigma(0) = 0; sigma(x) x > 0 for x > 0, and for x < 0 by oddness (2)
    assert s.subs(x, 0) == 0
    assert (saturation.get(name)(xp) * xp).is_positive
    # 2) odd
    assert sp.simplify(saturation.get(name)(-x) + s) == 0
    # 3) sigma' in closed form, positive on R
    ds = sp.diff(s, x)
    assert sp.simplify((ds - c["dsigma"]).rewrite(sp.exp)) == 0
    assert c["dsigma"].is_positive
    # |sigma| <= 1 (strictly < 1): 1 - sigma^2 in closed form, positive on R
    assert sp.simplify((1 - s**2 - c["one_minus_sq"]).rewrite(sp.exp)) == 0
    assert c["one_minus_sq"].is_positive
    # limits +-1
    assert sp.limit(s, x, sp.oo) == 1 and sp.limit(s, x, -sp.oo) == -1
    # 2) (x - y)[sigma(x) - sigma(y)] >= 0: by the mean value theorem sigma(x) - sigma(y) =
    # sigma'(z)(x - y) for some z between them, so the product is sigma'(z)(x - y)^2 >= 0, with
    # sigma' > 0 proved above. The exact factorization for the two functions:
    y = sp.Symbol("y", real=True)
    sy = saturation.get(name)(y)
    if name == "tanh":
        # tanh x - tanh y = sinh(x - y)/(cosh x cosh y), and t sinh t >= 0
        assert sp.simplify((s - sy - sp.sinh(x - y) / (sp.cosh(x) * sp.cosh(y)))
                           .rewrite(sp.exp)) == 0
        assert (xp * sp.sinh(xp)).is_positive
    else:
        # sigma is increasing: sigma(x) - sigma(y) has the sign of x - y because sigma' > 0
        assert c["dsigma"].is_positive


def test_vector_sigma_is_elementwise():
    """Definition 3.1, last sentence: sigma(col(x1..xn)) = col(sigma(x1)..sigma(xn))."""
    sig = sp.Function("sigma")
    v = sp.Matrix(sp.symbols("v1:4", real=True))
    assert saturation.vector(sig, v) == sp.Matrix([sig(e) for e in v])


def test_emitted_code_uses_exactly_the_checked_functions():
    """generated/ holds one library per entry of saturation.SATURATIONS (the dict proved above)
    and nothing else; emit.main iterates over that dict; closed_loop.specs takes its sigma from
    saturation.get(name) alone and hands that same object to every builder; and the builders
    apply only the sigma they are given (with an undefined sigma the controllers contain no
    tanh and no sqrt). tests/test_codegen_agreement.py then shows the compiled code of each
    library equal to closed_loop.specs(name)."""
    manifest = json.loads((emit.ROOT / "generated" / "manifest.json").read_text())
    assert set(manifest["saturations"]) == set(NAMES)
    assert manifest["default_saturation"] == saturation.DEFAULT == "tanh"   # Section 6
    assert "saturation.SATURATIONS" in inspect.getsource(emit.main)
    tree = ast.parse(inspect.getsource(closed_loop.specs))
    gets = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
            and ast.unparse(n.func) == "saturation.get"]
    assert [ast.unparse(g) for g in gets] == ["saturation.get(sigma_name)"]
    assert "sigma = saturation.get(sigma_name)" in ast.unparse(tree)
    # no other saturation reaches the expressions: the builders use the sigma passed in
    S = Symbols()
    sig = sp.Function("sigma")
    v = S.vec
    for mode, build, obs, meas in (("sf", closed_loop._controller_sf, S.obs_sf, closed_loop.PLANT),
                                   ("of", closed_loop._controller_of, S.obs_of,
                                    closed_loop.MEAS_OF)):
        names = closed_loop.OBS_SF if mode == "sf" else closed_loop.OBS_OF
        law, tau_hat, xi_dot, args, _, _ = build(S, sig, v(S.plant, meas), v(obs, names))
        exprs = [law["tau_u"], law["tau_r"], *tau_hat, *xi_dot]
        for e in exprs:
            assert not e.atoms(sp.tanh)
            assert not any(p.exp == sp.Rational(-1, 2) or p.exp == sp.Rational(1, 2)
                           for p in e.atoms(sp.Pow))
        assert any(e.atoms(sig) for e in exprs)
