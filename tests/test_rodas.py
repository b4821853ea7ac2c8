"""odin.integrate's rodas: Hairer's stiffly accurate Rosenbrock method RODAS of order 4(3)
in C (odin/csrc/rodas.c) on the generated exact Jacobian.

Expected values come from elsewhere: the order conditions of Rosenbrock methods (Hairer,
Wanner, Solving ODEs II, Sec. IV.7, Table 7.1) on the coefficients brought back from the
transformed form the code uses; a problem with a known solution (orders 4, 3 and 3 of the
solution, the embedded solution and the dense output); the published reference value of the
stiff Van der Pol problem (Hairer-Wanner's test problem VDPOL, eps = 1e-6, y(2) of the Test
Set for IVP Solvers, which SciPy's Radau at rtol 1e-12 reproduces to the printed digits); and
CVODES at tight tolerances on the project's state-feedback loop (the reference of the closed
loop).
"""
import math

import casadi as ca
import numpy as np
import pytest
from c_functions import check_nan_rhs, check_time_origin, compiled

from odin import core, integrate, loader, params

GAMMA = 0.25


@pytest.fixture(scope="module")
def lib():
    return loader.library("tanh", "compiled")


def _standard_form():
    """(alpha, Gamma, b, b_hat) of RODAS in the standard form k_i = h f(y + sum alpha_ij k_j)
    + h J sum gamma_ij k_j, from the transformed coefficients of the C code (HW IV.7
    (7.25)-(7.26): a = alpha Gamma^-1, C = diag(1/gamma) - Gamma^-1, m = b Gamma^-1). The
    stiffly accurate structure of rodas.f: stage 6's argument is stage 5's + u_5, the
    solution stage 6's + u_6, the embedded solution stage 6's argument."""
    g, a, cc, d, dd = integrate.rodas_tableau()
    gamma = g[0]
    A = np.zeros((6, 6))
    A[:5, :5] = a[:5]
    A[5, :4] = a[4, :4]
    A[5, 4] = 1.0
    Cm = np.zeros((6, 6))
    Cm[:, :5] = cc
    Ginv = np.eye(6) / gamma - Cm
    G = np.linalg.inv(Ginv)
    alpha = A @ G
    m = np.array([*a[4, :4], 1.0, 1.0])
    m_hat = np.array([*a[4, :4], 1.0, 0.0])
    return gamma, alpha, G, m @ G, m_hat @ G, g, d


def test_order_conditions():
    """The solution satisfies the conditions of order 4 (8 trees, HW IV.7 Table 7.1), the
    embedded one those of order 3 and not 4; the stage times c_i = sum_j alpha_ij are
    rodas.f's (0.386, 0.21, 0.63, 1, 1) and the f_t weights d_i = sum_j gamma_ij."""
    gamma, alpha, G, b, bh, g, d = _standard_form()
    assert gamma == GAMMA
    beta = alpha + np.tril(G, -1)
    ai = alpha.sum(axis=1)
    bp = beta.sum(axis=1)
    np.testing.assert_allclose(ai, [0, g[1], g[2], g[3], 1, 1], atol=1e-13)
    np.testing.assert_allclose(d, G.sum(axis=1)[:4], atol=1e-13)
    conds = [
        (lambda w: w.sum(), 1.0),
        (lambda w: w @ bp, 0.5 - gamma),
        (lambda w: w @ ai ** 2, 1 / 3),
        (lambda w: w @ beta @ bp, 1 / 6 - gamma + gamma ** 2),
        (lambda w: w @ ai ** 3, 1 / 4),
        (lambda w: w @ (ai * (alpha @ bp)), 1 / 8 - gamma / 3),
        (lambda w: w @ beta @ ai ** 2, 1 / 12 - gamma / 3),
        (lambda w: w @ beta @ beta @ bp, 1 / 24 - gamma / 2 + 1.5 * gamma ** 2 - gamma ** 3),
    ]
    for k, (lhs, rhs) in enumerate(conds):
        assert math.isclose(float(lhs(b)), rhs, rel_tol=0, abs_tol=1e-12), (k, lhs(b), rhs)
        if k < 4:
            assert math.isclose(float(lhs(bh)), rhs, rel_tol=0, abs_tol=1e-12), (k, lhs(bh))
    assert max(abs(float(lhs(bh)) - rhs) for lhs, rhs in conds[4:]) > 1e-4


def _toy_function():
    t, x, p = ca.SX.sym("t"), ca.SX.sym("x", 4), ca.SX.sym("p", 2)
    z, u = ca.SX.sym("z", 0), ca.SX.sym("u", 0)
    ode = ca.vertcat(-x[1], x[0], -x[2] ** 2, p[0] * ca.cos(p[1] * t))
    return ca.Function("toy_ro", [t, x, z, p, u], [ode, ca.SX(0, 1), ca.SX(0, 1), ca.SX(0, 1)],
                       ["t", "x", "z", "p", "u"], ["ode", "alg", "quad", "zero"])


def _vdpol_function():
    """Van der Pol in Hairer-Wanner's stiff scaling: y1' = y2, y2' = ((1 - y1^2) y2 - y1)/eps
    with eps = p."""
    t, x, p = ca.SX.sym("t"), ca.SX.sym("x", 2), ca.SX.sym("p", 1)
    z, u = ca.SX.sym("z", 0), ca.SX.sym("u", 0)
    ode = ca.vertcat(x[1], ((1 - x[0] ** 2) * x[1] - x[0]) / p[0])
    return ca.Function("vdpol_ro", [t, x, z, p, u],
                       [ode, ca.SX(0, 1), ca.SX(0, 1), ca.SX(0, 1)],
                       ["t", "x", "z", "p", "u"], ["ode", "alg", "quad", "zero"])


def _compiled(F, folder):
    """F and its Jacobian (CasADi's jac_<F>, as derive emits them), compiled."""
    return compiled(F, folder, jacobian=True)


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    """x = (cos t, sin t, 1/(5 + t), p0 sin(p1 t)/p1) from x(0) = (1, 0, 0.2, 0); f depends
    on t (the f_t term of the non-autonomous form)."""
    F = _toy_function()
    r = integrate.Rodas(_compiled(F, tmp_path_factory.mktemp("toy_ro")), F)

    def exact(tt, pp):
        return np.array([np.cos(tt), np.sin(tt), 1 / (5 + tt),
                         pp[0] * np.sin(pp[1] * tt) / pp[1]])
    return r, exact


def test_toy_is_non_autonomous_and_loops_autonomous(toy, lib):
    """The t column of the toy's Jacobian is nonzero, those of the closed loops structurally
    zero: rodas adds the f_t term only where it is needed."""
    assert toy[0].autonomous == 0
    assert integrate.rodas(lib, "ode_sf").autonomous == 1


def _fixed(r, exact, N, T=4.0):
    p = np.array([0.7, 1.3])
    h, x = T / N, np.array([1.0, 0.0, 0.2, 0.0])
    for k in range(N):
        x, _, _ = r.step(k * h, x, p, h)
    return np.max(np.abs(x - exact(T, p)))


def test_order_4_with_fixed_steps(toy):
    """Global error at T = 4 s falls by 2^4 when the fixed step halves (log2 ratios in
    [3.6, 4.4]); order 3 or 5 fails this."""
    r, exact = toy
    errs = [_fixed(r, exact, N) for N in (16, 32, 64)]
    ratios = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((ratios > 3.6) & (ratios < 4.4)), (errs, ratios)


def test_embedded_and_dense_local_orders(toy):
    """One step: the embedded solution (order 3) and the dense output at mid-step (order 3)
    have local errors O(h^4) on the rotation and on x3' = -x3^2 (the components whose error
    terms the order-4 trees carry; the quadrature x4 happens to see order 4): they fall by
    about 2^4 when h halves, one power less than the solution's (test_order_4_...)."""
    r, exact = toy
    p, x0 = np.array([0.7, 1.3]), np.array([1.0, 0.0, 0.2, 0.0])
    e_emb, e_den = [], []
    for h in (0.2, 0.1, 0.05):
        _, ye, yd = r.step(0.0, x0, p, h, theta=0.5)
        e_emb.append(np.abs(ye - exact(h, p))[[0, 2]])
        e_den.append(np.abs(yd - exact(h / 2, p))[[0, 2]])
    for errs in (np.array(e_emb), np.array(e_den)):
        ratios = np.log2(errs[:-1] / errs[1:])
        assert np.all((ratios > 3.5) & (ratios < 4.5)), (errs, ratios)


@pytest.fixture(scope="module")
def vdpol(tmp_path_factory):
    F = _vdpol_function()
    return integrate.Rodas(_compiled(F, tmp_path_factory.mktemp("vdpol_ro")), F)


# Hairer-Wanner's VDPOL, eps = 1e-6, y(0) = (2, 0): y(2) of the Test Set for IVP Solvers
VDPOL_Y2 = np.array([1.706167732170483, -0.8928097010247975])


def test_stiff_van_der_pol_published_result(vdpol):
    """y(2) within 2e-7 of the published value at rtol = atol = 1e-9 (the problem's
    stiffness ratio is about 1e6), and the error shrinks as the tolerance does."""
    errs = []
    for tol in (1e-6, 1e-9):
        _, x, st, code = vdpol.run([2.0, 0.0], [0.0, 2.0], [[1e-6]], [2.0], tol, tol)
        assert code == 0
        errs.append(np.max(np.abs(x - VDPOL_Y2) / np.abs(VDPOL_Y2)))
    assert errs[1] < 2e-7 and errs[1] < errs[0] / 10, errs
    # an explicit method is bound to |h lambda| <~ 6 with |lambda| ~ 1e6 on the slow branch:
    # hundreds of thousands of steps; this L-stable one needs a few ten thousand at most
    assert st["steps"] < 30000, st


def test_agrees_with_cvodes_on_the_state_feedback_loop(lib):
    """The Section 6 state-feedback run at rtol = atol = 1e-10 against CVODES at 1e-13:
    within 1e-8 (largest relative element, every sample), through core.simulate with
    --integrator rodas (recorded in the statistics)."""
    s = params.paper(feedback="state")
    ref = core.simulate(s.replace(solver={"rtol": 1e-13, "atol": 1e-13,
                                          "integrator": "cvodes"}), lib)
    r = core.simulate(s.replace(solver={"integrator": "rodas"}), lib)
    assert r.stats["integrator"] == "rodas" and r.stats["jac_evals"] == r.stats["steps"]
    err = np.max(np.abs(r.x - ref.x) / np.maximum(np.abs(ref.x), 1.0))
    assert err < 1e-8, err
    np.testing.assert_array_equal(r.t, ref.t)


def test_blow_up_stops_with_the_samples_before(toy):
    """x3' = -x3^2 from x3(0) = -1 blows up at t = 1: the run stops there (step size down to
    10 ulp), the samples before t = 1 written and on the exact solution."""
    r, exact = toy
    tout = np.linspace(0.1, 2.0, 20)
    xs, x, st, code = r.run([1.0, 0.0, -1.0, 0.0], [0.0, 2.0], [[0.7, 1.3]], tout, 1e-8, 1e-8)
    assert code in (2, 3), integrate.CODES[code]
    assert st["outputs"] <= 10         # nothing written past the singularity at t = 1.0
    x3 = -1 / (1 - tout[:9])
    np.testing.assert_allclose(xs[:9, 2], x3, rtol=1e-6)


def test_right_hand_side_turning_nan_is_reported_as_such(tmp_path):
    """x' = sqrt(p0 - t): NaN after t = p0. The code says the right-hand side was not finite
    (3), not merely that the step became too small, and the outputs before p0 are on the exact
    solution x = (2/3) (p0^(3/2) - (p0 - t)^(3/2))."""
    check_nan_rhs(integrate.Rodas, tmp_path, "sq_ro", jacobian=True)


def test_refused_where_it_does_not_run(lib):
    """The sampled-data loop and the Monte Carlo do not run rodas: each refuses it with a
    ParameterError naming the setting, rather than running another integrator silently."""
    from odin import montecarlo, sampled
    s = params.fast(t_final=1.0).replace(solver={"integrator": "rodas"})
    with pytest.raises(params.ParameterError, match="integrator = rodas"):
        sampled.simulate(s.replace(controller={"sample_time": 0.01}), lib)
    with pytest.raises(params.ParameterError, match="integrator = rodas"):
        montecarlo.sweep(s, 2, 0, progress=False)


def test_the_time_origin_does_not_matter(tmp_path):
    """The same run from t0 = 0 to 1e7 (c_functions.check_time_origin): the step is the one
    a double can take from t, so t + h is the time of the new state (with Hairer's step by h
    labelled t + h the error grew with t0: 1.6e-8 of the radius at 1e7 against 1.8e-10)."""
    check_time_origin(integrate.Rodas, tmp_path, jacobian=True)
