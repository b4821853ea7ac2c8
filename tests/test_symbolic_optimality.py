"""Lemma 3.3 and Appendix C.3: the Hamilton-Jacobi-Bellman equation for generic f, G, R, V;
tau_r1 of the form (17) with R_r1 of (C12); what truly holds for tau_u1."""
import mpmath
import pytest
import sympy as sp

from derive import saturation

from symbolic import is_zero

pytestmark = pytest.mark.symbolic


def _generic(n=3, m=2):
    f = sp.Matrix(sp.symbols(f"f1:{n + 1}", real=True))
    G = sp.Matrix(n, m, sp.symbols(f"g1:{n * m + 1}", real=True))
    r11, r12, r22 = sp.symbols("r11 r12 r22", real=True)
    R = sp.Matrix([[r11, r12], [r12, r22]])
    dV = sp.Matrix(sp.symbols(f"dV1:{n + 1}", real=True)).T   # dV/dx, a row
    beta = sp.Symbol("beta", positive=True)
    return f, G, R, dV, beta


def test_lemma33_hjb():
    """With u = -R^-1 (dV/dx G)^T (17), u* = beta u (18) and l of (20), the HJB equation of the
    cost (19) with value function 2 beta V holds: w = u* minimizes
    l + w^T R w + 2 beta dV/dx (f + G w), and the minimum is 0."""
    f, G, R, dV, beta = _generic()
    Ri = R.inv()
    a = dV * G
    u = -Ri * a.T
    u_star = beta * u
    ell = (-2 * beta * dV * (f + G * u) + beta * (beta - 2) * a * Ri * a.T)[0]
    w = sp.Matrix(sp.symbols("w1 w2", real=True))
    H = ell + (w.T * R * w)[0] + 2 * beta * (dV * (f + G * w))[0]
    grad = sp.Matrix([sp.diff(H, wi) for wi in w])
    at = dict(zip(w, u_star))
    assert is_zero(grad.subs(at))
    assert is_zero(H.subs(at))
    # the Hessian in w is 2R: u* is the minimizer for positive definite R
    assert sp.hessian(H, w) == 2 * R
    # along x' = f + G u*: l + u*^T R u* = -2 beta V', so the cost (19) from t0 equals
    # 2 beta V(x(t0)) when V(x(t)) -> 0
    Vdot = (dV * (f + G * u_star))[0]
    assert is_zero(ell + (u_star.T * R * u_star)[0] + 2 * beta * Vdot)


def test_tau_r1_has_form_17():
    """(C12): tau_r1 = -R_r1^-1 L_g V with g = 1/J on the r_e row of V4 = ... + rho3 J r_e^2/2
    and R_r1^-1 = k4/rho3 gives tau_r1 = -k4 r_e of (64)."""
    k4, rho3, J, r_e = sp.symbols("k4 rho3 J r_e", positive=True)
    LgV = sp.diff(rho3 * J * r_e**2 / 2, r_e) / J
    assert is_zero(-(k4 / rho3) * LgV - (-k4 * r_e))


def test_planar_force_has_form_17_and_tau_u1_is_its_projection():
    """What holds for the surge channel: the planar force v = -K2bar sigma(X2e) of (36) is
    -R^-1 (L_G V)^T with G = M_l^-1 on the X2e rows of V2 = ... + m|X2e|^2/2 and
    R^-1 = K2bar diag(sigma(X2ie)/X2ie) (positive definite); tau_u1 of (37) is its projection
    col(cos psi, sin psi)^T v on the heading."""
    sigma = sp.Function("sigma")
    x1, x2, psi = sp.symbols("X2e1 X2e2 psi", real=True)
    k1, k2, m = sp.symbols("k21bar k22bar m", positive=True)
    X2e = sp.Matrix([x1, x2])
    LGV = (sp.Matrix([sp.diff(m * (x1**2 + x2**2) / 2, x) for x in X2e]) / m).T
    Rinv = sp.diag(k1 * sigma(x1) / x1, k2 * sigma(x2) / x2)
    v = -Rinv * LGV.T
    assert is_zero(v - sp.Matrix([-k1 * sigma(x1), -k2 * sigma(x2)]))
    tau_u1 = -k1 * sigma(x1) * sp.cos(psi) - k2 * sigma(x2) * sp.sin(psi)
    assert is_zero(sp.Matrix([sp.cos(psi), sp.sin(psi)]).dot(v) - tau_u1)


def test_scalar_tau_u1_is_not_of_form_17():
    """For the scalar surge input with direction g = col(cos psi, sin psi)/m, tau_u1 =
    -R^-1 L_g V forces R^-1 = tau_u1 / (-L_g V). At psi = atan(3/4) (cos = 4/5, sin = 3/5),
    X2e = (4/3, -12/5), K2bar = I it is negative: exactly -3/13 with sigma = x/sqrt(1 + x^2)
    (sigma(4/3) = 4/5, sigma(-12/5) = -12/13), and in a rigorous interval enclosure with
    sigma = tanh. No positive R exists, so (C12)'s claim for tau_u1 fails (its printed form
    equates a scalar with a 2-vector)."""
    Q = sp.Rational
    psi, x1, x2 = sp.atan(Q(3, 4)), Q(4, 3), Q(-12, 5)
    LgV = x1 * sp.cos(psi) + x2 * sp.sin(psi)
    assert LgV == Q(-28, 75)
    alg = saturation.get("algebraic")
    tau_u1 = -alg(x1) * sp.cos(psi) - alg(x2) * sp.sin(psi)
    Rinv = tau_u1 / (-LgV)
    assert Rinv == Q(-3, 13)
    # tanh: interval arithmetic encloses R^-1 in an interval of negative numbers
    iv = mpmath.iv
    c, s_, X1, X2 = iv.mpf(4) / 5, iv.mpf(3) / 5, iv.mpf(4) / 3, iv.mpf(-12) / 5

    def tanh(x):
        return (iv.exp(2 * x) - 1) / (iv.exp(2 * x) + 1)

    enclosure = (-tanh(X1) * c - tanh(X2) * s_) / (-(X1 * c + X2 * s_))
    assert enclosure.b < 0
