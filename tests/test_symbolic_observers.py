"""Observers: (25) from (24); (70) from (69); Lemma 3.1's (A1), (A2); Lemma 3.2's (B1) and the
Lyapunov function (B6) with V' = -a x2~^2. The observers are derive/'s (pinned to the printed
(24), (69) in tests/test_symbolic_pinned.py); the plant they run on and every claimed error
dynamics are written here and in tests/symbolic.py from the paper. Each proof holds for an
undefined smooth sigma and is repeated with concrete saturations of derive/saturation.py (the
functions the emitted code uses, tests/test_sat_definition31.py). Refutations are exact
counterexamples."""
import pytest
import sympy as sp

from derive import observers, saturation
from derive.symbols import Symbols
from symbolic import D, Paper, exact_counterexample, is_zero, par, rational_point, real

pytestmark = pytest.mark.symbolic

sigma = sp.Function("sigma")
SIGMAS = [("undefined", sigma)] + sorted(saturation.SATURATIONS.items())
IDS = [n for n, _ in SIGMAS]
# the observer error dynamics on the full plant with sigma = x/sqrt(1 + x^2) expand to large
# radicals; there the proof for an undefined smooth sigma (an identity in an arbitrary
# function) is the instantiation, and tanh is checked concretely as the Section 6 choice
SIGMAS_PLANT = SIGMAS[:1] + [("tanh", saturation.get("tanh"))]
IDS_PLANT = [n for n, _ in SIGMAS_PLANT]
_z = sp.Symbol("z", real=True)
TANH = {sigma: sp.Lambda(_z, saturation.get("tanh")(_z))}
ALGEBRAIC = {sigma: sp.Lambda(_z, saturation.get("algebraic")(_z))}


def dsigma(sig, arg):
    """sigma'(arg) in the form sympy's chain rule produces."""
    z = sp.Dummy("z")
    return sp.diff(sig(z), z).subs(z, arg)


def _plant(tau_u, tau_r):
    """The plant (7), written from the paper (tests/symbolic.py)."""
    x, y, psi, u, v, r = real("x y psi u v r")
    tE = sp.Matrix(real("tau_Eu tau_Ev tau_Er"))
    f = Paper().plant(psi, u, v, r, tau_u, tau_r, tE)
    eta, nu = sp.Matrix([x, y, psi]), sp.Matrix([u, v, r])
    return eta, nu, tE, dict(zip(list(eta) + list(nu), f))


@pytest.mark.parametrize("name,sig", SIGMAS_PLANT, ids=IDS_PLANT)
def test_eq25_from_eq24(name, sig):
    """(25): tau~_El' = -K_El D_El sigma'(.) tau~_El, tau~_Er' = -k_Er Delta_Er sigma'(.) tau~_Er,
    for any control tau_u, tau_r."""
    S = Symbols()
    tau_u, tau_r = real("tau_u tau_r")
    eta, nu, tE, rates = _plant(tau_u, tau_r)
    xi = sp.Matrix([S.obs_sf[n] for n in ("xi_El1", "xi_El2", "xi_r")])
    X2 = Paper.Jl(eta[2]) * sp.Matrix([nu[0], nu[1]])
    hat, xi_dot, args = observers.state_feedback(S, sig, X2, nu[2], eta[2], tau_u, tau_r, xi)
    rates.update(zip(xi, xi_dot))
    tilde = tE - hat
    P = Paper()
    k = [par(n) for n in ("kEl1", "kEl2", "kEr")]
    claim = [-k[i] * P.half[i] * dsigma(sig, args[i]) * tilde[i] for i in range(3)]
    for i in range(3):
        assert is_zero(D(tilde[i], rates) - claim[i])


def _of_setup(sig=sigma):
    S = Symbols()
    tau_u, tau_r = real("tau_u tau_r")
    eta, nu, tE, rates = _plant(tau_u, tau_r)
    o = S.obs_of
    xi_El = sp.Matrix([o["xi_El1"], o["xi_El2"]])
    X2h = sp.Matrix([o["Xhat21"], o["Xhat22"]])
    hat, X2h_dot, rh_dot, xiEl_dot, xir_dot, args = observers.output_feedback(
        S, sig, sp.Matrix([eta[0], eta[1]]), eta[2], X2h, o["r_hat"], tau_u, tau_r, xi_El,
        o["xi_r"])
    rates.update(zip(list(xi_El) + list(X2h) + [o["xi_r"], o["r_hat"]],
                     list(xiEl_dot) + list(X2h_dot) + [xir_dot, rh_dot]))
    X2 = Paper.Jl(eta[2]) * sp.Matrix([nu[0], nu[1]])
    return S, rates, tE - hat, X2 - X2h, nu[2] - o["r_hat"], args, [xi_El[0], xi_El[1], o["xi_r"]]


def _gains():
    P = Paper()
    g = {n: sp.Symbol(n, positive=True) for n in ("k1El1", "k1El2", "k2El1", "k1Er", "k2Er")}
    return P, g


@pytest.mark.parametrize("name,sig", SIGMAS_PLANT, ids=IDS_PLANT)
def test_eq70_from_eq69_corrected(name, sig):
    """(70) as it truly is: tau~_El' = -K_1El D_El sigma'(.) X2~ (K_1El, the gain on X1, not
    K_2El as printed), X2~' = +M_l^-1(-D_l X2~ + tau~_El), tau~_Er' = -k_1Er Delta_Er sigma'(.) r~,
    r~' = +(1/J)(-d_r r~ + tau~_Er) (the print has leading minus signs)."""
    S, rates, tt, X2t, rt, args, _ = _of_setup(sig)
    P, g = _gains()
    assert is_zero(D(tt[0], rates) + g["k1El1"] * P.half[0] * dsigma(sig, args[0]) * X2t[0])
    assert is_zero(D(tt[1], rates) + g["k1El2"] * P.half[1] * dsigma(sig, args[1]) * X2t[1])
    assert is_zero(D(X2t, rates) - (-P.d_l * X2t + sp.Matrix([tt[0], tt[1]])) / P.m)
    assert is_zero(D(tt[2], rates) + g["k1Er"] * P.half[2] * dsigma(sig, args[2]) * rt)
    assert is_zero(D(rt, rates) - (-P.d_r * rt + tt[2]) / P.J)


def _counterexample(expr, args, xis, functions=TANH, fixed=None):
    """Exact value of expr (sigma = tanh) at a rational point where every sigma argument is 0
    (the xi's are solved for), so tanh and tanh' take the exact values 0 and 1."""
    e = expr.replace(sigma, functions[sigma]).doit()
    pt = rational_point(e.free_symbols | set().union(*(a.free_symbols for a in args)),
                        fixed or {real("psi")[0]: 0})
    for a, xi in zip(args, xis):
        rest = {k: v for k, v in pt.items() if k != xi}
        pt[xi] = sp.solve(a.xreplace(rest), xi)[0]
    assert all(a.xreplace(pt) == 0 for a in args)
    return exact_counterexample(e, pt)


def test_eq70_as_printed_is_false():
    S, rates, tt, X2t, rt, args, xis = _of_setup()
    P, g = _gains()
    # tau~_Eu' with K_2El: off by (k2El1 - k1El1) Delta_Eu sigma'(.) X2~_1
    printed = D(tt[0], rates) + g["k2El1"] * P.half[0] * dsigma(sigma, args[0]) * X2t[0]
    assert _counterexample(printed, args, xis) != 0
    # X2~' = -M_l^-1(-D_l X2~ + tau~_El): off by 2 M_l^-1(-D_l X2~ + tau~_El)
    printed = D(X2t[0], rates) + (-P.d_l * X2t[0] + tt[0]) / P.m
    assert _counterexample(printed, args, xis) != 0
    # r~' = -(1/J)(-d_r r~ + tau~_Er)
    printed = D(rt, rates) + (-P.d_r * rt + tt[2]) / P.J
    assert _counterexample(printed, args, xis) != 0


def test_eq69b_printed_sign_breaks_the_estimate():
    """With the printed r_hat' = -(1/J)(...), r~' is not -(d_r/J) r~ + tau~_Er/J: the error
    would be driven by 2(-d_r r_hat + tau_hat_Er + tau_r)/J, which does not vanish (proved, and
    nonzero at an exact point)."""
    S, rates, tt, X2t, rt, args, xis = _of_setup()
    r_hat = S.obs_of["r_hat"]
    rates_printed = dict(rates)
    rates_printed[r_hat] = -rates[r_hat]
    resid = D(rt, rates_printed) - (-Paper().d_r * rt + tt[2]) / Paper().J
    assert is_zero(resid - 2 * rates[r_hat])
    assert _counterexample(resid, args, xis) != 0


def _lemma_symbols():
    return sp.symbols("x1 x2 x2h xi F theta k k1 k2 a Delta delta", real=True)


@pytest.mark.parametrize("name,sig", SIGMAS, ids=IDS)
def test_lemma31_A1_A2(name, sig):
    """(A1): X' = -k Delta sigma(X) + k(theta - delta) with X = xi + k x2; (A2):
    theta~' = -k Delta sigma'(X) theta~ (sigma' > 0: the print's 'sigma' < 0' is wrong; that
    sigma' > 0 is proved for each saturation in tests/test_sat_definition31.py)."""
    x1, x2, x2h, xi, F, theta, k, k1, k2, a, Dl, dl = _lemma_symbols()
    hat, xi_dot, X = observers.lemma31(sig, Dl, dl, k, x2, F, xi)
    rates = {x2: F + theta, xi: xi_dot}
    assert is_zero(X - (xi + k * x2)) and is_zero(hat - (Dl * sig(X) + dl))
    assert is_zero(D(X, rates) - (-k * Dl * sig(X) + k * (theta - dl)))
    assert is_zero(D(theta - hat, rates) + k * Dl * dsigma(sig, X) * (theta - hat))


@pytest.mark.parametrize("name,sig", SIGMAS, ids=IDS)
def test_lemma32_B1(name, sig):
    """(B1): theta~' = -k1 Delta sigma'(X) x2~, x2~' = -a x2~ + theta~, and X' = k1 x2~ (the
    printed third line, -k2 Delta sigma(X) - k2 delta + k2 theta_hat + k1 x2~, equals k1 x2~)."""
    x1, x2, x2h, xi, F, theta, k, k1, k2, a, Dl, dl = _lemma_symbols()
    hat, x2h_dot, xi_dot, X = observers.lemma32(sig, Dl, dl, k1, k2, a, x1, x2h, F, xi)
    assert is_zero(X - (xi + k1 * x1 + k2 * x2h)) and is_zero(hat - (Dl * sig(X) + dl))
    rates = {x1: x2, x2: -a * x2 + F + theta, x2h: x2h_dot, xi: xi_dot}
    x2t, tht = x2 - x2h, theta - hat
    assert is_zero(D(tht, rates) + k1 * Dl * dsigma(sig, X) * x2t)
    assert is_zero(D(x2t, rates) - (-a * x2t + tht))
    assert is_zero(D(X, rates) - k1 * x2t)
    assert is_zero(D(X, rates) - (-k2 * Dl * sig(X) - k2 * dl + k2 * hat + k1 * x2t))


@pytest.mark.parametrize("name,sig", SIGMAS, ids=IDS)
def test_B6_lyapunov_function(name, sig):
    """In the coordinates (B2), phi_hat = X and phi constant, (B3) reads phi~' = -k1 x2~,
    x2~' = -a x2~ + Delta [sigma(phi) - sigma(phi - phi~)]. The function
    V = (Delta/k1) int_0^phi~ [sigma(phi) - sigma(phi - s)] ds + x2~^2/2 (positive definite,
    sigma increasing) has V' = -a x2~^2. The printed integrand
    [sigma(phi) - sigma(phi_hat)]/(phi - phi_hat) chi does not give that: its residual is
    (Delta x2~/2)[sigma(phi) - sigma(phi - phi~) - phi~ sigma'(phi - phi~)] (proved), nonzero at
    an exact point with sigma = x/sqrt(1 + x^2)."""
    phi, pt, x2t, s, k1, a, Dl = sp.symbols("phi phit x2t s k1 a Delta", real=True)
    rates = {pt: -k1 * x2t, x2t: -a * x2t + Dl * (sig(phi) - sig(phi - pt))}
    V = Dl / k1 * sp.Integral(sig(phi) - sig(phi - s), (s, 0, pt)) + x2t**2 / 2
    assert is_zero(D(V, rates) + a * x2t**2)
    if name != "undefined":
        return
    chi = sp.Symbol("chi")
    V_printed = (Dl / k1 * sp.Integral((sig(phi) - sig(phi - pt)) / pt * chi, (chi, 0, pt))
                 + x2t**2 / 2)
    resid = (D(V_printed, rates) + a * x2t**2).doit()
    claim = Dl * x2t / 2 * (sig(phi) - sig(phi - pt) - pt * dsigma(sig, phi - pt))
    assert is_zero(resid - claim)
    Q = sp.Rational
    # sigma(4/3) = 4/5, sigma(3/4) = 3/5, sigma'(3/4) = 64/125: residual (Delta x2~/2)(-37/375)
    point = {phi: Q(4, 3), pt: Q(4, 3) - Q(3, 4), x2t: 1, k1: 1, a: 1, Dl: 1}
    assert exact_counterexample(resid, point, ALGEBRAIC) != 0
