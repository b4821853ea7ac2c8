"""Observers: (25) from (24); (70) from (69); Lemma 3.1's (A1), (A2); Lemma 3.2's (B1) and the
Lyapunov function (B6) with V' = -a x2~^2. sigma is an undefined function: the proofs hold for
every smooth saturation."""
import pytest
import sympy as sp

from derive import model, observers
from derive.symbols import Symbols
from symbolic import D, is_zero

pytestmark = pytest.mark.symbolic

sigma = sp.Function("sigma")


def dsigma(arg):
    """sigma'(arg) in the form sympy's chain rule produces."""
    z = sp.Dummy("z")
    return sp.diff(sigma(z), z).subs(z, arg)


def _plant(S, tau_u, tau_r):
    eta = sp.Matrix([S.plant[n] for n in ("x", "y", "psi")])
    nu = sp.Matrix([S.plant[n] for n in ("u", "v", "r")])
    tE = sp.Matrix([S.env[n] for n in ("tau_Eu", "tau_Ev", "tau_Er")])
    f = model.plant_rhs(S, eta, nu, tau_u, tau_r, tE)
    return eta, nu, tE, dict(zip(list(eta) + list(nu), f))


def test_eq25_from_eq24():
    """(25): tau~_El' = -K_El D_El sigma'(.) tau~_El, tau~_Er' = -k_Er Delta_Er sigma'(.) tau~_Er,
    for any control tau_u, tau_r."""
    S = Symbols()
    tau_u, tau_r = sp.symbols("tau_u tau_r", real=True)
    eta, nu, tE, rates = _plant(S, tau_u, tau_r)
    xi = sp.Matrix([S.obs_sf[n] for n in ("xi_El1", "xi_El2", "xi_r")])
    X2 = model.rotation_l(eta[2]) * sp.Matrix([nu[0], nu[1]])
    hat, xi_dot, args = observers.state_feedback(S, sigma, X2, nu[2], eta[2], tau_u, tau_r, xi)
    rates.update(zip(xi, xi_dot))
    tilde = tE - hat
    (Du, Dv), _, Dr, _ = observers.bounds(S)
    p = S.p
    claim = [-p["kEl1"] * Du * dsigma(args[0]) * tilde[0],
             -p["kEl2"] * Dv * dsigma(args[1]) * tilde[1],
             -p["kEr"] * Dr * dsigma(args[2]) * tilde[2]]
    for k in range(3):
        assert is_zero(D(tilde[k], rates) - claim[k])


def _of_setup():
    S = Symbols()
    tau_u, tau_r = sp.symbols("tau_u tau_r", real=True)
    eta, nu, tE, rates = _plant(S, tau_u, tau_r)
    o = S.obs_of
    xi_El = sp.Matrix([o["xi_El1"], o["xi_El2"]])
    X2h = sp.Matrix([o["Xhat21"], o["Xhat22"]])
    hat, X2h_dot, rh_dot, xiEl_dot, xir_dot, args = observers.output_feedback(
        S, sigma, sp.Matrix([eta[0], eta[1]]), eta[2], X2h, o["r_hat"], tau_u, tau_r, xi_El,
        o["xi_r"])
    rates.update(zip(list(xi_El) + list(X2h) + [o["xi_r"], o["r_hat"]],
                     list(xiEl_dot) + list(X2h_dot) + [xir_dot, rh_dot]))
    X2 = model.rotation_l(eta[2]) * sp.Matrix([nu[0], nu[1]])
    return S, rates, tE - hat, X2 - X2h, nu[2] - o["r_hat"], args


def test_eq70_from_eq69_corrected():
    """(70) as it truly is: tau~_El' = -K_1El D_El sigma'(.) X2~ (K_1El, the gain on X1, not
    K_2El as printed), X2~' = +M_l^-1(-D_l X2~ + tau~_El), tau~_Er' = -k_1Er Delta_Er sigma'(.) r~,
    r~' = +(1/J)(-d_r r~ + tau~_Er) (the print has leading minus signs)."""
    S, rates, tt, X2t, rt, args = _of_setup()
    p = S.p
    (Du, Dv), _, Dr, _ = observers.bounds(S)
    assert is_zero(D(tt[0], rates) + p["k1El1"] * Du * dsigma(args[0]) * X2t[0])
    assert is_zero(D(tt[1], rates) + p["k1El2"] * Dv * dsigma(args[1]) * X2t[1])
    assert is_zero(D(X2t, rates) - (-p["d_l"] * X2t + sp.Matrix([tt[0], tt[1]])) / S.m)
    assert is_zero(D(tt[2], rates) + p["k1Er"] * Dr * dsigma(args[2]) * rt)
    assert is_zero(D(rt, rates) - (-p["d_r"] * rt + tt[2]) / S.J)


def test_eq70_as_printed_is_false():
    S, rates, tt, X2t, rt, args = _of_setup()
    p = S.p
    (Du, Dv), _, Dr, _ = observers.bounds(S)
    assert not is_zero(D(tt[0], rates) + p["k2El1"] * Du * dsigma(args[0]) * X2t[0])
    assert not is_zero(D(X2t[0], rates) + (-p["d_l"] * X2t[0] + tt[0]) / S.m)
    assert not is_zero(D(rt, rates) + (-p["d_r"] * rt + tt[2]) / S.J)


def test_eq69b_printed_sign_breaks_the_estimate():
    """With the printed r_hat' = -(1/J)(...), r~' is not -(d_r/J) r~ + tau~_Er/J: the estimate
    error would be driven by 2(-d_r r + tau_Er + tau_r)/J, which does not vanish."""
    S, rates, tt, X2t, rt, args = _of_setup()
    r_hat = S.obs_of["r_hat"]
    rates_printed = dict(rates)
    rates_printed[r_hat] = -rates[r_hat]
    assert not is_zero(D(rt, rates_printed) - (-S.p["d_r"] * rt + tt[2]) / S.J)


def _lemma_symbols():
    return sp.symbols("x1 x2 x2h xi F theta k k1 k2 a Delta delta", real=True)


def test_lemma31_A1_A2():
    """(A1): X' = -k Delta sigma(X) + k(theta - delta) with X = xi + k x2; (A2):
    theta~' = -k Delta sigma'(X) theta~ (sigma' > 0: the print's 'sigma' < 0' is wrong)."""
    x1, x2, x2h, xi, F, theta, k, k1, k2, a, Dl, dl = _lemma_symbols()
    hat, xi_dot, X = observers.lemma31(sigma, Dl, dl, k, x2, F, xi)
    rates = {x2: F + theta, xi: xi_dot}
    assert is_zero(D(X, rates) - (-k * Dl * sigma(X) + k * (theta - dl)))
    assert is_zero(D(theta - hat, rates) + k * Dl * dsigma(X) * (theta - hat))


def test_lemma32_B1():
    """(B1): theta~' = -k1 Delta sigma'(X) x2~, x2~' = -a x2~ + theta~, and X' = k1 x2~ (the
    printed third line, -k2 Delta sigma(X) - k2 delta + k2 theta_hat + k1 x2~, equals k1 x2~)."""
    x1, x2, x2h, xi, F, theta, k, k1, k2, a, Dl, dl = _lemma_symbols()
    hat, x2h_dot, xi_dot, X = observers.lemma32(sigma, Dl, dl, k1, k2, a, x1, x2h, F, xi)
    rates = {x1: x2, x2: -a * x2 + F + theta, x2h: x2h_dot, xi: xi_dot}
    x2t, tht = x2 - x2h, theta - hat
    assert is_zero(D(tht, rates) + k1 * Dl * dsigma(X) * x2t)
    assert is_zero(D(x2t, rates) - (-a * x2t + tht))
    assert is_zero(D(X, rates) - k1 * x2t)
    assert is_zero(D(X, rates) - (-k2 * Dl * sigma(X) - k2 * dl + k2 * hat + k1 * x2t))


def test_B6_lyapunov_function():
    """In the coordinates (B2), phi_hat = X and phi constant, (B3) reads phi~' = -k1 x2~,
    x2~' = -a x2~ + Delta [sigma(phi) - sigma(phi - phi~)]. The function
    V = (Delta/k1) int_0^phi~ [sigma(phi) - sigma(phi - s)] ds + x2~^2/2 (positive definite,
    sigma increasing) has V' = -a x2~^2. The printed integrand
    [sigma(phi) - sigma(phi_hat)]/(phi - phi_hat) chi does not give that."""
    phi, pt, x2t, s, k1, a, Dl = sp.symbols("phi phit x2t s k1 a Delta", real=True)
    rates = {pt: -k1 * x2t, x2t: -a * x2t + Dl * (sigma(phi) - sigma(phi - pt))}
    V = Dl / k1 * sp.Integral(sigma(phi) - sigma(phi - s), (s, 0, pt)) + x2t**2 / 2
    assert is_zero(D(V, rates) + a * x2t**2)
    chi = sp.Symbol("chi")
    V_printed = (Dl / k1 * sp.Integral((sigma(phi) - sigma(phi - pt)) / pt * chi, (chi, 0, pt))
                 + x2t**2 / 2)
    resid = (D(V_printed, rates) + a * x2t**2).doit()
    val = resid.subs(sigma, sp.tanh).doit().subs({phi: 2, pt: 1,
                                                  x2t: 1, k1: 1, a: 1, Dl: 1}).doit().evalf(30)
    # the residual is (Delta x2~ / 2)[sigma(phi) - sigma(phi - phi~) - phi~ sigma'(phi - phi~)]
    assert abs(val) > 1e-3
