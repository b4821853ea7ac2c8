"""The implementation pinned to the paper: every expression of derive/ that the design proofs
rely on equals, symbolically, the one written independently in tests/symbolic.py (class Paper)
from the equations with the corrections of docs/errata.md.

The identities of tests/test_symbolic_stages.py are proved with the independent expressions;
these tests carry them over to derive/. Every gain is its own symbol (k11 != k12, k21 != k22,
kEl1 != kEl2, ...), so a swapped index or a dropped term leaves a nonzero difference. sigma is
an undefined function and, where the emitted code uses them, each concrete saturation of
derive/saturation.py."""
import pytest
import sympy as sp

from derive import control, lyapunov, model, observers, saturation, stage1, stage2
from derive.symbols import Symbols
from symbolic import Paper, real, trig_zero

pytestmark = pytest.mark.symbolic

sigma = sp.Function("sigma")
SIGMAS = [("undefined", sigma)] + sorted(saturation.SATURATIONS.items())


def _same(a, b):
    """Two expressions (or matrices) of the same shape whose difference is exactly 0. The two
    sides are the same formula written twice, so their difference is 0 as SymPy builds it, or
    a small expression that expansion and trigonometric reduction take to 0
    (symbolic.trig_zero); a large nonzero difference (a wrong implementation) is reported at
    once rather than expanded."""
    a = a if isinstance(a, sp.MatrixBase) else sp.Matrix([a])
    b = b if isinstance(b, sp.MatrixBase) else sp.Matrix([b])
    assert a.shape == b.shape
    return all(d == 0 or (sp.count_ops(d) <= MAX_OPS and trig_zero(sp.expand(d)))
               for d in a - b)


# the largest difference _same reduces (the passing pins leave differences of <= 28 ops)
MAX_OPS = 500


def test_plant_reference_cascade_pinned():
    """model.plant_rhs is (7), model.reference_rhs is (9), model.cascade_rhs is (22)."""
    S, P = Symbols(), Paper()
    x, y, psi, u, v, r = (S.plant[n] for n in ("x", "y", "psi", "u", "v", "r"))
    tau_u, tau_r = real("tau_u tau_r")
    tE = [S.env[n] for n in ("tau_Eu", "tau_Ev", "tau_Er")]
    impl = model.plant_rhs(S, sp.Matrix([x, y, psi]), sp.Matrix([u, v, r]), tau_u, tau_r,
                           sp.Matrix(tE))
    assert _same(impl, P.plant(psi, u, v, r, tau_u, tau_r, tE))
    ref = model.reference_rhs(S, sp.Matrix([x, y, psi]), sp.Matrix([u, v, r]), tau_u, tau_r)
    assert _same(ref, P.plant(psi, u, v, r, tau_u, tau_r, [0, 0, 0]))
    X2 = sp.Matrix(real("X21 X22"))
    got = model.cascade_rhs(S, X2, r, psi, tau_u, tau_r, sp.Matrix(tE[:2]), tE[2])
    want = P.cascade(X2, psi, tau_u, tau_r, r, sp.Matrix(tE[:2]), tE[2])
    assert _same(got[0], want[0]) and _same(got[1], want[1])


@pytest.mark.parametrize("name,sig", SIGMAS, ids=[n for n, _ in SIGMAS])
def test_stage1_pinned(name, sig):
    """stage1: alpha_1 (29), Omega (39), tau_u* (40), alpha_psi (46)."""
    S, P = Symbols(), Paper()
    X1e, X2d, X2e, th = (sp.Matrix(real(n)) for n in ("e1 e2", "X2d1 X2d2", "X2e1 X2e2",
                                                      "th_u th_v"))
    psi, psi_d, tau_ud, O1, O2 = real("psi psi_d tau_ud O1 O2")
    assert _same(stage1.alpha1(S, X1e, X2d), P.alpha1(X1e, X2d))
    assert _same(stage1.Omega(S, sig, X2e, th, psi_d, tau_ud),
                 P.Omega(sig, X2e, th, psi_d, tau_ud))
    Om = sp.Matrix([O1, O2])
    assert _same(stage1.tau_u_star(Om, psi), P.tau_u_star(Om, psi))
    assert _same(stage1.alpha_psi(Om, psi_d), P.alpha_psi(Om, psi_d))


def _stage2_coordinates():
    names = "psi_d r_d tau_ud dtau_ud ddtau_ud tau_rd tau_hat_Er psi_e r_e"
    c = dict(zip(names.split(), real(names)))
    A = sp.Function("alpha_psi")(c["psi_d"], c["tau_ud"], *real("th_u th_v X2e1 X2e2"))
    return c, A


def test_stage2_pinned():
    """stage2: alpha_r (57) with tau_ud', tau_r2 (64), tau_r* (65), for an arbitrary smooth
    alpha_psi(psi_d, tau_ud, tau_hat_El, X2e)."""
    S, P = Symbols(), Paper()
    c, A = _stage2_coordinates()
    ar = stage2.alpha_r(S, A, c["psi_e"], c["psi_d"], c["r_d"], c["tau_ud"], c["dtau_ud"])
    ar_p = P.alpha_r(A, c["psi_e"], c["psi_d"], c["r_d"], c["tau_ud"], c["dtau_ud"])
    assert _same(ar, ar_p)
    args = (c["psi_d"], c["r_d"], c["tau_ud"], c["dtau_ud"], c["ddtau_ud"], c["tau_rd"],
            c["tau_hat_Er"])
    t2 = stage2.tau_r2(S, A, ar, *args)
    assert _same(t2, P.tau_r2(A, ar_p, *args))
    assert _same(stage2.tau_r_star(S, c["r_e"], t2), P.tau_r_star(c["r_e"], t2))


@pytest.mark.parametrize("name,sig", SIGMAS, ids=[n for n, _ in SIGMAS])
def test_control_law_pinned(name, sig):
    """control.law, the assembled controller the emitted code evaluates: X1e, X2e (26),
    alpha_1, Omega, alpha_psi, psi_e, alpha_r, r_e (52), tau_u* (40), tau_r* (65), with the
    estimates in their own slots (tau_hat_Eu, tau_hat_Ev, tau_hat_Er distinct symbols)."""
    S, P = Symbols(), Paper()
    X1 = sp.Matrix(real("x y"))
    X2 = sp.Matrix(real("X21 X22"))
    psi, r = real("psi r")
    tau_hat = sp.Matrix(real("tau_hat_Eu tau_hat_Ev tau_hat_Er"))
    ref = [S.ref[n] for n in ("x_d", "y_d", "psi_d", "u_d", "v_d", "r_d")]
    tauref = [S.tauref[n] for n in ("tau_ud", "dtau_ud", "ddtau_ud", "tau_rd")]
    impl = control.law(S, sig, X1, psi, X2, r, tau_hat)
    want = P.law(sig, X1, psi, X2, r, tau_hat, ref, tauref)
    assert set(impl) == set(want)
    for key in ("X1e", "X2e", "alpha1", "Omega", "alpha_psi", "psi_e", "tau_u", "alpha_r",
                "r_e", "tau_r"):
        assert _same(impl[key], want[key]), key


def test_lyapunov_functions_pinned():
    """lyapunov.V_all is V1 (27), V2 (33), V3 (54), V4 (61)."""
    S, P = Symbols(), Paper()
    X1e, X2e = sp.Matrix(real("e1 e2")), sp.Matrix(real("X2e1 X2e2"))
    psi_e, r_e = real("psi_e r_e")
    assert _same(lyapunov.V_all(S, X1e, X2e, psi_e, r_e), sp.Matrix(P.V(X1e, X2e, psi_e, r_e)))


@pytest.mark.parametrize("mode", ["sf", "of"])
def test_observer_centre_pinned(mode):
    """closed_loop's observer initialization 'centre': with xi = xi0 every argument of sigma is
    0, so each estimate starts at delta, the centre of its bounds (8); the observer states that
    are not behind a sigma (Xhat2, r_hat) pass through."""
    from derive import closed_loop
    from derive.symbols import MEAS_OF, OBS_OF, OBS_SF, PLANT
    S = Symbols()
    names, meas_names = (OBS_SF, PLANT) if mode == "sf" else (OBS_OF, MEAS_OF)
    meas, xi = S.vec(S.plant, meas_names), S.vec(S.obs_sf if mode == "sf" else S.obs_of, names)
    build = closed_loop._controller_sf if mode == "sf" else closed_loop._controller_of
    args = build(S, sigma, meas, xi)[3]
    xi0 = closed_loop._xi0(S, sigma, mode, meas, xi, args)
    assert all(sp.expand(a.xreplace(dict(zip(xi, xi0)))) == 0 for a in args)
    if mode == "of":
        assert [xi0[k] for k in (2, 3, 5)] == [xi[k] for k in (2, 3, 5)]


@pytest.mark.parametrize("name,sig", SIGMAS, ids=[n for n, _ in SIGMAS])
def test_observers_pinned(name, sig):
    """observers.state_feedback is (24); observers.output_feedback is (69) with errata 17, 18."""
    S, P = Symbols(), Paper()
    X1, X2 = sp.Matrix(real("x y")), sp.Matrix(real("X21 X22"))
    psi, r, tau_u, tau_r = real("psi r tau_u tau_r")
    xi = sp.Matrix(real("xi_El1 xi_El2 xi_r"))
    for got, want in zip(observers.state_feedback(S, sig, X2, r, psi, tau_u, tau_r, xi),
                         P.observers_sf(sig, X2, r, psi, tau_u, tau_r, xi)):
        assert _same(got, want)
    X2h, r_h = sp.Matrix(real("Xhat21 Xhat22")), real("r_hat")[0]
    xi_El, xi_r = sp.Matrix(real("xi_El1 xi_El2")), real("xi_r")[0]
    for got, want in zip(observers.output_feedback(S, sig, X1, psi, X2h, r_h, tau_u, tau_r,
                                                   xi_El, xi_r),
                         P.observers_of(sig, X1, psi, X2h, r_h, tau_u, tau_r, xi_El, xi_r)):
        assert _same(got, want)


@pytest.mark.parametrize("mode", ["sf", "of"])
def test_controllers_pinned(mode):
    """closed_loop's controllers, as emitted: the measurement, the observer states (in the
    order of derive.symbols.OBS_SF / OBS_OF) and the estimates reach the law in their own
    slots. State feedback: X2 = J_l(psi) col(u, v), estimates (24), control (40), (65).
    Output feedback: the law with Xhat2, r_hat, estimates (69); xi' = col(xi_El', Xhat2',
    xi_r', r_hat')."""
    from derive import closed_loop
    from derive.symbols import MEAS_OF, OBS_OF, OBS_SF, PLANT
    S, P = Symbols(), Paper()
    ref = [S.ref[n] for n in ("x_d", "y_d", "psi_d", "u_d", "v_d", "r_d")]
    tauref = [S.tauref[n] for n in ("tau_ud", "dtau_ud", "ddtau_ud", "tau_rd")]
    if mode == "sf":
        meas, xi = S.vec(S.plant, PLANT), S.vec(S.obs_sf, OBS_SF)
        law, tau_hat, xi_dot, args, _, _ = closed_loop._controller_sf(S, sigma, meas, xi)
        x, y, psi, u, v, r = meas
        X2 = P.Jl(psi) * sp.Matrix([u, v])
        that = P.observers_sf(sigma, X2, r, psi, 0, 0, xi)[0]
        want = P.law(sigma, sp.Matrix([x, y]), psi, X2, r, that, ref, tauref)
        _, w_xi_dot, w_args = P.observers_sf(sigma, X2, r, psi, want["tau_u"], want["tau_r"], xi)
    else:
        meas, xi = S.vec(S.plant, MEAS_OF), S.vec(S.obs_of, OBS_OF)
        law, tau_hat, xi_dot, args, _, _ = closed_loop._controller_of(S, sigma, meas, xi)
        x, y, psi = meas
        xi_El, X2h, xi_r, r_h = sp.Matrix(xi[:2]), sp.Matrix(xi[2:4]), xi[4], xi[5]
        X1 = sp.Matrix([x, y])
        that = P.observers_of(sigma, X1, psi, X2h, r_h, 0, 0, xi_El, xi_r)[0]
        want = P.law(sigma, X1, psi, X2h, r_h, that, ref, tauref)
        _, dX2h, dr_h, dxi_El, dxi_r, w_args = P.observers_of(
            sigma, X1, psi, X2h, r_h, want["tau_u"], want["tau_r"], xi_El, xi_r)
        w_xi_dot = sp.Matrix([dxi_El[0], dxi_El[1], dX2h[0], dX2h[1], dxi_r, dr_h])
    assert _same(tau_hat, that)
    assert _same(args, w_args)
    for key in ("tau_u", "tau_r"):
        assert _same(law[key], want[key]), key
    assert _same(xi_dot, w_xi_dot)
