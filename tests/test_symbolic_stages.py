"""The backstepping stages of Section 4 along the state-feedback closed loop, proved
symbolically: (30), (31), (34), (49)-(51) on the physical model; (43)-(44) and the choice (46);
(C1); and Stage 2, (53), (55)-(67), for an arbitrary smooth alpha_psi, so the proof covers the
exact (46) and every alternative. sigma is an undefined function throughout."""
import pytest
import sympy as sp

from derive import model, stage1, stage2
from derive.symbols import Symbols
from symbolic import D, is_zero

pytestmark = pytest.mark.symbolic

sigma = sp.Function("sigma")


# --------------------------------------------------------------------------- Stage 1
def stage1_loop():
    """Physical coordinates and rates: plant (7) with tau_u = tau_u* (40), reference (9),
    tau_ud with rate tau_ud', estimates tau_hat_El with abstract rates."""
    S = Symbols()
    p, ref = S.p, S.ref
    P = S.plant
    eta = sp.Matrix([P["x"], P["y"], P["psi"]])
    nu = sp.Matrix([P["u"], P["v"], P["r"]])
    eta_d = sp.Matrix([ref["x_d"], ref["y_d"], ref["psi_d"]])
    nu_d = sp.Matrix([ref["u_d"], ref["v_d"], ref["r_d"]])
    tau_ud, dtau, tau_rd = S.tauref["tau_ud"], S.tauref["dtau_ud"], S.tauref["tau_rd"]
    th = sp.Matrix(sp.symbols("tau_hat_Eu tau_hat_Ev", real=True))
    Th = sp.Matrix(sp.symbols("Thdot_u Thdot_v", real=True))
    tau_r = sp.Symbol("tau_r", real=True)
    tE = sp.Matrix([S.env[n] for n in ("tau_Eu", "tau_Ev", "tau_Er")])
    X1 = sp.Matrix([eta[0], eta[1]])
    X1d = sp.Matrix([eta_d[0], eta_d[1]])
    X2 = model.rotation_l(eta[2]) * sp.Matrix([nu[0], nu[1]])
    X2d = model.rotation_l(eta_d[2]) * sp.Matrix([nu_d[0], nu_d[1]])
    X1e = X1 - X1d
    a1 = stage1.alpha1(S, X1e, X2d)
    X2e = X2 - a1
    Om = stage1.Omega(S, sigma, X2e, th, eta_d[2], tau_ud)
    tau_u = stage1.tau_u_star(Om, eta[2])
    rates = dict(zip(list(eta) + list(nu), model.plant_rhs(S, eta, nu, tau_u, tau_r, tE)))
    rates.update(zip(list(eta_d) + list(nu_d),
                     model.reference_rhs(S, eta_d, nu_d, tau_ud, tau_rd)))
    rates.update({tau_ud: dtau, th[0]: Th[0], th[1]: Th[1]})
    K1 = sp.diag(p["k11"], p["k12"])
    K2 = sp.diag(p["k21"], p["k22"])
    tt = sp.Matrix([tE[0], tE[1]]) - th
    A = model.rotation_l(eta[2]) * sp.Matrix([tau_u, 0]) - Om   # corrected residual of (43)
    return dict(S=S, rates=rates, X1e=X1e, X2e=X2e, K1=K1, K2=K2, tt=tt, A=A, Om=Om,
                tau_u=tau_u, th=th, psi=eta[2], psi_d=eta_d[2], tau_ud=tau_ud, eta=eta, nu=nu,
                tE=tE, tau_r=tau_r)


@pytest.fixture(scope="module")
def L1():
    return stage1_loop()


def _E1(L):
    S, X1e, X2e, K1 = L["S"], L["X1e"], L["X2e"], L["K1"]
    p, m = S.p, S.m
    Dl = p["d_l"] * sp.eye(2)
    return (p["rho1"] * (X1e.T * X2e)[0]
            + (X2e.T * (-(Dl - m * K1) * X2e + (Dl * K1 - m * K1**2) * X1e))[0]
            + (X2e.T * L["tt"])[0])     # (35): the print's X2e^T E~1 is X2e^T tau~_El


def test_eq31_and_eq30(L1):
    X1e, X2e, K1, r = L1["X1e"], L1["X2e"], L1["K1"], L1["rates"]
    assert is_zero(D(X1e, r) - (-K1 * X1e + X2e))
    V1 = (X1e.T * X1e)[0] / 2
    assert is_zero(D(V1, r) - (-(X1e.T * K1 * X1e)[0] + (X1e.T * X2e)[0]))


def test_eq51_X2e_dynamics(L1):
    """(51): X2e' = M_l^-1[-K2 sigma(X2e) - D_l(X2e - K1 X1e) + tau~_El + col(A1, A2)]
    + K1(-K1 X1e + X2e), with col(A1, A2) = J_l(psi) col(tau_u*, 0) - Omega."""
    S, X1e, X2e, K1, K2 = L1["S"], L1["X1e"], L1["X2e"], L1["K1"], L1["K2"]
    sig = sp.Matrix([sigma(X2e[0]), sigma(X2e[1])])
    f2 = (-K2 * sig - S.p["d_l"] * (X2e - K1 * X1e) + L1["tt"] + L1["A"]) / S.m \
        + K1 * (-K1 * X1e + X2e)
    assert is_zero(D(X2e, L1["rates"]) - f2)


def test_eq34_and_eq49_50(L1):
    """(34) for any tau_u, and (49)-(50) with tau_u* of (40):
    V2' = -rho1 X1e^T K1 X1e - X2e^T K2 sigma(X2e) + E2, E2 = E1 + X2e^T col(A1, A2)."""
    S, X1e, X2e, K1, K2 = L1["S"], L1["X1e"], L1["X2e"], L1["K1"], L1["K2"]
    p = S.p
    V2 = p["rho1"] * (X1e.T * X1e)[0] / 2 + S.m * (X2e.T * X2e)[0] / 2
    # (34) with the control left free
    rates = dict(L1["rates"])
    tu = sp.Symbol("tau_u_free", real=True)
    eta, nu = L1["eta"], L1["nu"]
    rates.update(zip(list(eta) + list(nu),
                     model.plant_rhs(S, eta, nu, tu, L1["tau_r"], L1["tE"])))
    tdl = model.rotation_l(L1["psi_d"]) * sp.Matrix([L1["tau_ud"], 0])
    rhs34 = (-p["rho1"] * (X1e.T * K1 * X1e)[0] + _E1(L1)
             + (X2e.T * (-tdl + L1["th"] + model.rotation_l(L1["psi"]) * sp.Matrix([tu, 0])))[0])
    assert is_zero(D(V2, rates) - rhs34)
    sig = sp.Matrix([sigma(X2e[0]), sigma(X2e[1])])
    E2 = _E1(L1) + (X2e.T * L1["A"])[0]
    rhs49 = -p["rho1"] * (X1e.T * K1 * X1e)[0] - (X2e.T * K2 * sig)[0] + E2
    assert is_zero(D(V2, L1["rates"]) - rhs49)


# ------------------------------------------------------------- (43)-(44), (46), (48)
O1, O2, al, pe, e1, e2 = sp.symbols("Omega1 Omega2 alpha psi_e X2e1 X2e2", real=True)


def _residual_split(A1, A2):
    """X2e^T[-Omega + J_l(psi) col(tau_u*, 0)] - X2e^T col(A1, A2) - X2e^T(the term (46)
    kills), psi = alpha + psi_e."""
    psi = al + pe
    tu = O1 * sp.cos(psi) + O2 * sp.sin(psi)
    lhs = e1 * (-O1 + sp.cos(psi) * tu) + e2 * (-O2 + sp.sin(psi) * tu)
    kill = (e1 * sp.sin(al) * (-sp.sin(al) * O1 + sp.cos(al) * O2)
            + e2 * sp.cos(al) * (sp.sin(al) * O1 - sp.cos(al) * O2))
    return lhs - (e1 * A1 + e2 * A2) - kill


def _brackets():
    b1 = (sp.cos(pe) - 1) * sp.cos(al) - sp.sin(pe) * sp.sin(al)
    b2 = (sp.cos(pe) - 1) * sp.sin(al) + sp.sin(pe) * sp.cos(al)
    tu = O1 * sp.cos(al + pe) + O2 * sp.sin(al + pe)
    return b1, b2, tu


def test_eq43_44_as_printed_is_false():
    b1, b2, tu = _brackets()
    printed = _residual_split((tu + O1 * sp.cos(al)) * b1, (tu + O2 * sp.sin(al)) * b2)
    assert not is_zero(printed)
    # what is missing is exactly Omega2 cos(alpha) b2 in A1 and Omega1 sin(alpha) b1 in A2
    assert is_zero(printed - (e1 * O2 * sp.cos(al) * b2 + e2 * O1 * sp.sin(al) * b1))


def test_eq43_44_corrected():
    """(43) holds with A1 = (tau_u* + Omega1 cos a) b1 + Omega2 cos a b2,
    A2 = (tau_u* + Omega2 sin a) b2 + Omega1 sin a b1, i.e. col(A1, A2) =
    J_l(psi) col(tau_u*, 0) - Omega - (the term (46) kills); it vanishes at psi_e = 0."""
    b1, b2, tu = _brackets()
    A1 = (tu + O1 * sp.cos(al)) * b1 + O2 * sp.cos(al) * b2
    A2 = (tu + O2 * sp.sin(al)) * b2 + O1 * sp.sin(al) * b1
    assert is_zero(_residual_split(A1, A2))
    assert is_zero(A1.subs(pe, 0)) and is_zero(A2.subs(pe, 0))


def test_eq46_solves_the_condition():
    """alpha_psi of (46) makes -sin(alpha_psi) Omega1 + cos(alpha_psi) Omega2 = 0 wherever
    Omega1 cos psi_d + Omega2 sin psi_d > 0 (guaranteed by (47)), and there
    col(Omega1, Omega2) = |Omega| col(cos alpha_psi, sin alpha_psi)."""
    psi_d = sp.Symbol("psi_d", real=True)
    Dn = sp.Symbol("Dn", positive=True)
    Nn = sp.Symbol("Nn", real=True)
    # Omega in the frame of psi_d: Dn = Omega1 cos psi_d + Omega2 sin psi_d > 0 and
    # Nn = -Omega1 sin psi_d + Omega2 cos psi_d
    Om1 = Dn * sp.cos(psi_d) - Nn * sp.sin(psi_d)
    Om2 = Dn * sp.sin(psi_d) + Nn * sp.cos(psi_d)
    a = stage1.alpha_psi(sp.Matrix([Om1, Om2]), psi_d)
    assert is_zero(-sp.sin(a) * Om1 + sp.cos(a) * Om2)
    norm = sp.sqrt(Dn**2 + Nn**2)
    assert is_zero(norm * sp.cos(a) - Om1) and is_zero(norm * sp.sin(a) - Om2)


def test_residual_bound():
    """With col(Omega1, Omega2) = rho col(cos a, sin a) (what (46) gives), the residual
    col(A1, A2) = J_l(a + psi_e) col(tau_u*, 0) - Omega has norm rho |sin psi_e|
    <= rho |psi_e|, rho = |Omega| <= tau_u^max of (41) under (47)."""
    rho = sp.Symbol("rho", positive=True)
    psi = al + pe
    Om = rho * sp.Matrix([sp.cos(al), sp.sin(al)])
    tu = Om[0] * sp.cos(psi) + Om[1] * sp.sin(psi)
    A = model.rotation_l(psi) * sp.Matrix([tu, 0]) - Om
    assert is_zero((A.T * A)[0] - rho**2 * sp.sin(pe)**2)


def test_C1_partials_of_alpha_psi():
    """(C1): d alpha_psi/d. = (-dOmega1/d. Omega2 + dOmega2/d. Omega1)/(Omega1^2 + Omega2^2)
    for . in tau_hat_El, X2e, psi_d, tau_ud. Proof: with Omega held fixed, alpha_psi of (46)
    has d/dOmega1 = -Omega2/|Omega|^2, d/dOmega2 = Omega1/|Omega|^2 and d/dpsi_d = 0, so the
    chain rule through Omega of (39) gives (C1) for every variable."""
    psi_d = sp.Symbol("psi_d", real=True)
    a = stage1.alpha_psi(sp.Matrix([O1, O2]), psi_d)
    n2 = O1**2 + O2**2
    assert is_zero(sp.diff(a, O1) + O2 / n2)
    assert is_zero(sp.diff(a, O2) - O1 / n2)
    assert is_zero(sp.diff(a, psi_d))
    # supplement: the exact composite at a seeded point, with sigma = tanh
    S = Symbols()
    X2e = sp.Matrix(sp.symbols("X2e1 X2e2", real=True))
    th = sp.Matrix(sp.symbols("tau_hat_Eu tau_hat_Ev", real=True))
    tau_ud = S.tauref["tau_ud"]
    Om = stage1.Omega(S, sp.tanh, X2e, th, S.ref["psi_d"], tau_ud)
    a = stage1.alpha_psi(Om, S.ref["psi_d"])
    R = sp.Rational
    pt = {X2e[0]: R(3, 10), X2e[1]: R(-11, 10), th[0]: 120, th[1]: 70, S.ref["psi_d"]: R(7, 10),
          tau_ud: 1875, S.p["k21"]: 300, S.p["k22"]: 200}
    for v in (th[0], th[1], X2e[0], X2e[1], S.ref["psi_d"], tau_ud):
        c1 = (-sp.diff(Om[0], v) * Om[1] + sp.diff(Om[1], v) * Om[0]) / (Om[0]**2 + Om[1]**2)
        assert abs(sp.N((sp.diff(a, v) - c1).subs(pt), 30)) < 1e-25


# --------------------------------------------------------------------------- Stage 2
def stage2_loop(alpha_r_builder=stage2.alpha_r, tau_r=None):
    """Coordinates (X1e, X2e, psi, r, psi_d, r_d, tau_ud, tau_ud', tau_ud'', tau_hat) with
    X1e' by (31), X2e' = F (abstract: (51) is proved above), tau_hat' abstract, alpha_psi an
    undefined smooth function of (psi_d, tau_ud, tau_hat_El, X2e)."""
    S = Symbols()
    p, J = S.p, S.J
    c = {n: sp.Symbol(n, real=True) for n in (
        "X1e1", "X1e2", "X2e1", "X2e2", "psi", "r", "psi_d", "r_d", "tau_ud", "dtau_ud",
        "ddtau_ud", "tau_hat_Eu", "tau_hat_Ev", "tau_hat_Er", "F1", "F2", "Th_u", "Th_v",
        "Th_r", "dddtau_ud", "PSIE", "tau_Er", "tau_rd")}
    A = sp.Function("alpha_psi")(c["psi_d"], c["tau_ud"], c["tau_hat_Eu"], c["tau_hat_Ev"],
                                 c["X2e1"], c["X2e2"])
    X1e = sp.Matrix([c["X1e1"], c["X1e2"]])
    X2e = sp.Matrix([c["X2e1"], c["X2e2"]])
    K1 = sp.diag(p["k11"], p["k12"])
    ar_d = alpha_r_builder(S, A, c["PSIE"], c["psi_d"], c["r_d"], c["tau_ud"], c["dtau_ud"])
    tr2_d = stage2.tau_r2(S, A, ar_d, c["psi_d"], c["r_d"], c["tau_ud"], c["dtau_ud"],
                          c["ddtau_ud"], c["tau_rd"], c["tau_hat_Er"])
    psi_e = c["psi"] - A
    at = {c["PSIE"]: psi_e}
    a_r = ar_d.xreplace(at)
    r_e = c["r"] - a_r
    if tau_r is None:
        tau_r = stage2.tau_r_star(S, r_e, tr2_d.xreplace(at))
    rates = {X1e[0]: (-K1 * X1e + X2e)[0], X1e[1]: (-K1 * X1e + X2e)[1],
             X2e[0]: c["F1"], X2e[1]: c["F2"], c["psi"]: c["r"],
             c["r"]: (-p["d_r"] * c["r"] + c["tau_Er"] + tau_r) / J,
             c["psi_d"]: c["r_d"], c["r_d"]: (-p["d_r"] * c["r_d"] + c["tau_rd"]) / J,
             c["tau_ud"]: c["dtau_ud"], c["dtau_ud"]: c["ddtau_ud"],
             c["ddtau_ud"]: c["dddtau_ud"], c["tau_hat_Eu"]: c["Th_u"],
             c["tau_hat_Ev"]: c["Th_v"], c["tau_hat_Er"]: c["Th_r"]}
    d = sp.diff
    f3_d = (-p["k3"] * c["PSIE"] + sp.Symbol("RE")
            - d(A, c["tau_hat_Eu"]) * c["Th_u"] - d(A, c["tau_hat_Ev"]) * c["Th_v"]
            - d(A, c["X2e1"]) * c["F1"] - d(A, c["X2e2"]) * c["F2"])
    f3 = f3_d.xreplace({c["PSIE"]: psi_e, sp.Symbol("RE"): r_e})
    return dict(S=S, c=c, A=A, X1e=X1e, X2e=X2e, K1=K1, ar_d=ar_d, psi_e=psi_e, a_r=a_r,
                r_e=r_e, rates=rates, f3=f3, at=at, tau_r=tau_r)


@pytest.fixture(scope="module")
def L2():
    return stage2_loop()


def test_eq53_and_eq59(L2):
    c, A, d = L2["c"], L2["A"], sp.diff
    dpsi_e = D(L2["psi_e"], L2["rates"])
    rhs53 = (L2["a_r"] + L2["r_e"] - d(A, c["psi_d"]) * c["r_d"]
             - d(A, c["tau_ud"]) * c["dtau_ud"] - d(A, c["tau_hat_Eu"]) * c["Th_u"]
             - d(A, c["tau_hat_Ev"]) * c["Th_v"] - d(A, c["X2e1"]) * c["F1"]
             - d(A, c["X2e2"]) * c["F2"])
    assert is_zero(dpsi_e - rhs53)
    assert is_zero(dpsi_e - L2["f3"])


def test_eq57_as_printed_fails():
    """(57) prints d alpha_psi/d tau_ud * tau_ud; then (59) fails by
    d alpha_psi/d tau_ud (tau_ud' - tau_ud)."""
    def printed(S, a_psi, psi_e, psi_d, r_d, tau_ud, dtau_ud):
        return (-S.p["k3"] * psi_e + sp.diff(a_psi, psi_d) * r_d
                + sp.diff(a_psi, tau_ud) * tau_ud)
    L = stage2_loop(printed)
    c = L["c"]
    resid = D(L["psi_e"], L["rates"]) - L["f3"]
    assert not is_zero(resid)
    assert is_zero(resid - sp.diff(L["A"], c["tau_ud"]) * (c["tau_ud"] - c["dtau_ud"]))


def _V(L):
    S, X1e, X2e = L["S"], L["X1e"], L["X2e"]
    p = S.p
    V2 = p["rho1"] * (X1e.T * X1e)[0] / 2 + S.m * (X2e.T * X2e)[0] / 2
    V3 = V2 + p["rho2"] * L["psi_e"]**2 / 2
    V4 = V3 + p["rho3"] * S.J * L["r_e"]**2 / 2
    # E2 defined through (49): V2' = -rho1 X1e^T K1 X1e - X2e^T K2 sigma(X2e) + E2
    K2 = sp.diag(p["k21"], p["k22"])
    sKs = (X2e.T * K2 * sp.Matrix([sigma(X2e[0]), sigma(X2e[1])]))[0]
    base = -p["rho1"] * (X1e.T * L["K1"] * X1e)[0] - sKs
    E2 = D(V2, L["rates"]) - base
    return V2, V3, V4, E2, base


def _E3(L, E2):
    c, A, d = L["c"], L["A"], sp.diff
    return E2 + L["S"].p["rho2"] * L["psi_e"] * (
        L["r_e"] - d(A, c["tau_hat_Eu"]) * c["Th_u"] - d(A, c["tau_hat_Ev"]) * c["Th_v"]
        - d(A, c["X2e1"]) * c["F1"] - d(A, c["X2e2"]) * c["F2"])


def _E4(L, E3):
    S, c, ar, at, d = L["S"], L["c"], L["ar_d"], L["at"], sp.diff
    p, J = S.p, S.J
    unknown = (d(ar, c["tau_hat_Eu"]) * c["Th_u"] + d(ar, c["tau_hat_Ev"]) * c["Th_v"]
               + d(ar, c["X2e1"]) * c["F1"] + d(ar, c["X2e2"]) * c["F2"]).xreplace(at) \
        + d(ar, c["PSIE"]).xreplace(at) * L["f3"]
    tt_r = c["tau_Er"] - c["tau_hat_Er"]
    return E3 + p["rho3"] * J * L["r_e"] * (
        (-p["d_r"] * (L["r_e"] - p["k3"] * L["psi_e"]) + tt_r) / J - unknown)


def test_eq58(L2):
    """(58) with E3 of (56) (the print's tau_hat_El there is its derivative)."""
    V2, V3, V4, E2, base = _V(L2)
    p = L2["S"].p
    rhs = base - p["rho2"] * p["k3"] * L2["psi_e"]**2 + _E3(L2, E2)
    assert is_zero(D(V3, L2["rates"]) - rhs)


def test_eq62_with_free_tau_r():
    """(62) for any tau_r: it shows what tau_r2 of (64) must cancel."""
    tau_r = sp.Symbol("tau_r_free", real=True)
    L = stage2_loop(tau_r=tau_r)
    S, c, ar, at, A, d = L["S"], L["c"], L["ar_d"], L["at"], L["A"], sp.diff
    p, J = S.p, S.J
    V2, V3, V4, E2, base = _V(L)
    bracket = (-p["d_r"] * (d(A, c["psi_d"]) * c["r_d"] + d(A, c["tau_ud"]) * c["dtau_ud"])
               + c["tau_hat_Er"] + tau_r
               - (J * d(ar, c["psi_d"]) * c["r_d"]
                  + d(ar, c["r_d"]) * (-p["d_r"] * c["r_d"] + c["tau_rd"])
                  + J * d(ar, c["tau_ud"]) * c["dtau_ud"]
                  + J * d(ar, c["dtau_ud"]) * c["ddtau_ud"]).xreplace(at))
    rhs = base - p["rho2"] * p["k3"] * L["psi_e"]**2 + p["rho3"] * L["r_e"] * bracket \
        + _E4(L, _E3(L, E2))
    assert is_zero(D(V4, L["rates"]) - rhs)


def test_eq66_and_eq67(L2):
    """With tau_r* = beta_r1 tau_r1 + tau_r2 (65): V4' = ... - rho3 beta_r1 k4 r_e^2 + E4 and
    r_e' = (1/J)[-beta_r1 k4 r_e - d_r(r_e - k3 psi_e) + tau~_Er] - (unknown terms). The print's
    (66), (67) carry k4 alone: they hold for the stabilizing tau_r of (64) (beta_r1 = 1)."""
    S, c, ar, at, d = L2["S"], L2["c"], L2["ar_d"], L2["at"], sp.diff
    p, J = S.p, S.J
    V2, V3, V4, E2, base = _V(L2)
    E4 = _E4(L2, _E3(L2, E2))
    rhs66 = base - p["rho2"] * p["k3"] * L2["psi_e"]**2 \
        - p["rho3"] * p["beta_r1"] * p["k4"] * L2["r_e"]**2 + E4
    assert is_zero(D(V4, L2["rates"]) - rhs66)
    unknown = (d(ar, c["tau_hat_Eu"]) * c["Th_u"] + d(ar, c["tau_hat_Ev"]) * c["Th_v"]
               + d(ar, c["X2e1"]) * c["F1"] + d(ar, c["X2e2"]) * c["F2"]).xreplace(at) \
        + d(ar, c["PSIE"]).xreplace(at) * L2["f3"]
    rhs67 = (-p["beta_r1"] * p["k4"] * L2["r_e"] - p["d_r"] * (L2["r_e"] - p["k3"] * L2["psi_e"])
             + c["tau_Er"] - c["tau_hat_Er"]) / J - unknown
    assert is_zero(D(L2["r_e"], L2["rates"]) - rhs67)
    # the printed coefficient is off by (beta_r1 - 1) rho3 k4 r_e^2 unless beta_r1 = 1
    printed = rhs66 + p["rho3"] * (p["beta_r1"] - 1) * p["k4"] * L2["r_e"]**2
    assert not is_zero(D(V4, L2["rates"]) - printed)
    assert is_zero((D(V4, L2["rates"]) - printed).subs(p["beta_r1"], 1))


def test_C1_partials_of_alpha_r(L2):
    """(C1), second line: d alpha_r/d<> = d/d<>(d alpha_psi/d psi_d) r_d
    + d/d<>(d alpha_psi/d tau_ud) tau_ud' for <> in X2e, tau_hat_El."""
    c, A, ar, d = L2["c"], L2["A"], L2["ar_d"], sp.diff
    for v in (c["X2e1"], c["X2e2"], c["tau_hat_Eu"], c["tau_hat_Ev"]):
        assert is_zero(d(ar, v) - (d(d(A, c["psi_d"]), v) * c["r_d"]
                                   + d(d(A, c["tau_ud"]), v) * c["dtau_ud"]))


def test_text_after_44_is_not_an_identity():
    """The identity quoted after (44) adds Omega1(-sin a Omega1 + cos a Omega2) +
    Omega2(sin a Omega1 - cos a Omega2) to Omega1 cos a + Omega2 sin a: quadratic in Omega, it is
    not tau_u* = Omega1 cos psi + Omega2 sin psi, not even at psi_e = 0."""
    printed = (O1 * sp.cos(al) + O2 * sp.sin(al) + O1 * (-sp.sin(al) * O1 + sp.cos(al) * O2)
               + O2 * (sp.sin(al) * O1 - sp.cos(al) * O2))
    tu = O1 * sp.cos(al + pe) + O2 * sp.sin(al + pe)
    assert not is_zero((printed - tu).subs(pe, 0))
