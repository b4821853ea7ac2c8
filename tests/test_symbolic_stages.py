"""The backstepping stages of Section 4 along the state-feedback closed loop, proved
symbolically: (30), (31), (34), (45), (49)-(51) on the physical model; (43)-(44) and the choice
(46); (C1); and Stage 2, (53), (55)-(67), for an arbitrary smooth alpha_psi, so the proof covers
the exact (46) and every alternative. sigma is an undefined function throughout.

Every ingredient (the plant (7), tau_u* (40), alpha_psi (46), col(A1, A2) of (44) as corrected
in docs/errata.md, alpha_r (57), tau_r* (65), V1..V4) is written independently in
tests/symbolic.py (class Paper) from the equations; nothing here comes from derive/.
tests/test_symbolic_pinned.py proves derive/'s expressions equal to these, so every identity
below holds for the implementation too."""
import pytest
import sympy as sp

from symbolic import D, Paper, exact_counterexample, is_zero, par, real, trig_zero

pytestmark = pytest.mark.symbolic

sigma = sp.Function("sigma")
ALG = sp.Lambda(sp.Symbol("s", real=True),
                sp.Symbol("s", real=True) / sp.sqrt(1 + sp.Symbol("s", real=True)**2))


# --------------------------------------------------------------------------- Stage 1
def stage1_loop(tau_u=None):
    """Physical coordinates and rates: plant (7) with tau_u = tau_u* (40) (or a free tau_u),
    reference (9), tau_ud with rate tau_ud', estimates tau_hat_El with abstract rates. The
    heading alpha at which (43) splits the residual is a free symbol: (43)-(45) hold for every
    alpha, and (46) makes the last term of (45) vanish (test_eq46_solves_the_condition).

    Omega enters tau_u*, col(A1, A2) and the last term of (45) as two symbols Omega1, Omega2;
    ``Om_sub`` replaces them by Omega of (39) once the trigonometry is expanded (an identity in
    Omega1, Omega2 stays one after substituting any expressions for them)."""
    P = Paper()
    x, y, psi, u, v, r = real("x y psi u v r")
    x_d, y_d, psi_d, u_d, v_d, r_d = real("x_d y_d psi_d u_d v_d r_d")
    tau_ud, dtau, tau_rd, tau_r = real("tau_ud dtau_ud tau_rd tau_r")
    th = sp.Matrix(real("tau_hat_Eu tau_hat_Ev"))
    Th = sp.Matrix(real("Thdot_u Thdot_v"))
    tE = real("tau_Eu tau_Ev tau_Er")
    al = real("alpha")[0]
    Om_s = sp.Matrix(real("Omega1 Omega2"))
    X1e = sp.Matrix([x - x_d, y - y_d])
    X2 = P.Jl(psi) * sp.Matrix([u, v])
    X2d = P.Jl(psi_d) * sp.Matrix([u_d, v_d])
    X2e = X2 - P.alpha1(X1e, X2d)
    Om = P.Omega(sigma, X2e, th, psi_d, tau_ud)
    tu = P.tau_u_star(Om_s, psi) if tau_u is None else tau_u
    rates = dict(zip((x, y, psi, u, v, r), P.plant(psi, u, v, r, tu, tau_r, tE)))
    rates.update(zip((x_d, y_d, psi_d, u_d, v_d, r_d),
                     P.plant(psi_d, u_d, v_d, r_d, tau_ud, tau_rd, (0, 0, 0))))
    rates.update({tau_ud: dtau, th[0]: Th[0], th[1]: Th[1]})
    tt = sp.Matrix([tE[0], tE[1]]) - th
    A = P.A(P.tau_u_star(Om_s, psi), Om_s, al, psi - al)      # (44), errata 9
    return dict(P=P, rates=rates, X1e=X1e, X2e=X2e, tt=tt, A=A, Om=Om, tau_u=tu, th=th,
                psi=psi, psi_d=psi_d, tau_ud=tau_ud, alpha=al, kill=P.kill(Om_s, al),
                Om_sub=dict(zip(Om_s, Om)), uv=(u, v), Om_s=Om_s)


def zero_in_Omega(expr, L):
    """expr, an identity in the symbols Omega1, Omega2 after the trigonometry is expanded,
    is exactly 0 with Omega of (39) substituted."""
    return trig_zero(expr, L["Om_sub"])


@pytest.fixture(scope="module")
def L1():
    return stage1_loop()


def _E1(L):
    P, X1e, X2e = L["P"], L["X1e"], L["X2e"]
    K1, m = P.K1, P.m
    Dl = P.d_l * sp.eye(2)
    return (P.rho1 * (X1e.T * X2e)[0]
            + (X2e.T * (-(Dl - m * K1) * X2e + (Dl * K1 - m * K1**2) * X1e))[0]
            + (X2e.T * L["tt"])[0])     # (35): the print's X2e^T E~1 is X2e^T tau~_El


def test_eq31_and_eq30(L1):
    P, X1e, X2e, r = L1["P"], L1["X1e"], L1["X2e"], L1["rates"]
    assert is_zero(D(X1e, r) - (-P.K1 * X1e + X2e))
    V1 = P.V(X1e, X2e, 0, 0)[0]
    assert is_zero(D(V1, r) - (-(X1e.T * P.K1 * X1e)[0] + (X1e.T * X2e)[0]))


def _f2(L):
    """f2 of (51) with col(A1, A2) of (44) (errata 9)."""
    P, X1e, X2e = L["P"], L["X1e"], L["X2e"]
    return (-P.K2 * P.sig(sigma, X2e) - P.d_l * (X2e - P.K1 * X1e) + L["tt"] + L["A"]) / P.m \
        + P.K1 * (-P.K1 * X1e + X2e)


def test_eq51_X2e_dynamics(L1):
    """(51): X2e' = M_l^-1[-K2 sigma(X2e) - D_l(X2e - K1 X1e) + tau~_El + col(A1, A2)]
    + K1(-K1 X1e + X2e) once alpha_psi satisfies (46); for any heading alpha the rest is
    M_l^-1 times the last term of (45). col(A1, A2) is the corrected (44), written from its
    components, not from tau_u: with a wrong tau_u in the plant the identity fails."""
    resid = D(L1["X2e"], L1["rates"]) - _f2(L1) - L1["kill"] / L1["P"].m
    assert zero_in_Omega(resid, L1)


def test_eq51_fails_for_a_wrong_tau_u():
    """The identity above pins tau_u: with cos and sin swapped in (40) the residual is
    J_l(psi) col(tau_wrong - tau_u*, 0)/m, nonzero at an exact point (X2e = 0 there, so
    sigma(X2e) = 0 for every saturation; angles atan(3/4), atan(5/12))."""
    ok = stage1_loop()
    Om_s, psi = ok["Om_s"], ok["psi"]
    wrong_tu = Om_s[0] * sp.sin(psi) + Om_s[1] * sp.cos(psi)
    L = stage1_loop(tau_u=wrong_tu)
    P = L["P"]
    resid = (D(L["X2e"], L["rates"]) - _f2(L) - L["kill"] / P.m)
    gap = P.Jl(psi) * sp.Matrix([wrong_tu - P.tau_u_star(Om_s, psi), 0]) / P.m
    assert zero_in_Omega(resid - gap, L)
    e = resid[0].xreplace(L["Om_sub"])
    pt = {s: Q(1, 2) for s in e.free_symbols}
    pt.update({psi: sp.atan(Q(3, 4)), L["psi_d"]: sp.atan(Q(5, 12)), L["alpha"]: 0})
    u, v = L["uv"]
    sol = sp.solve([c.xreplace({k: w for k, w in pt.items() if k not in (u, v)})
                    for c in L["X2e"]], [u, v], dict=True)[0]
    pt.update(sol)
    assert all(c.xreplace(pt) == 0 for c in L["X2e"])
    assert exact_counterexample(e, pt) != 0


def test_eq34_and_eq49_50(L1):
    """(34) for any tau_u, and (45), hence (49)-(50) under (46), with tau_u* of (40):
    V2' = -rho1 X1e^T K1 X1e - X2e^T K2 sigma(X2e) + E2 + X2e^T(last term of (45)),
    E2 = E1 + X2e^T col(A1, A2)."""
    P, X1e, X2e = L1["P"], L1["X1e"], L1["X2e"]
    V2 = P.V(X1e, X2e, 0, 0)[1]
    tu = real("tau_u_free")[0]
    free = stage1_loop(tau_u=tu)
    tdl = P.Jl(L1["psi_d"]) * sp.Matrix([L1["tau_ud"], 0])
    rhs34 = (-P.rho1 * (X1e.T * P.K1 * X1e)[0] + _E1(L1)
             + (X2e.T * (-tdl + L1["th"] + P.Jl(L1["psi"]) * sp.Matrix([tu, 0])))[0])
    assert is_zero(D(V2, free["rates"]) - rhs34)
    E2 = _E1(L1) + (X2e.T * L1["A"])[0]
    rhs49 = -P.rho1 * (X1e.T * P.K1 * X1e)[0] - (X2e.T * P.K2 * P.sig(sigma, X2e))[0] + E2
    assert zero_in_Omega(D(V2, L1["rates"]) - rhs49 - (X2e.T * L1["kill"])[0], L1)


# ------------------------------------------------------------- (43)-(44), (46), (48)
O1, O2, al, pe, e1, e2 = sp.symbols("Omega1 Omega2 alpha psi_e X2e1 X2e2", real=True)
Q = sp.Rational
# an exact point for the refutations: sines and cosines of atan(3/4), atan(5/12) are rational
PT43 = {O1: 2, O2: -3, al: sp.atan(Q(3, 4)), pe: sp.atan(Q(5, 12)), e1: 1, e2: 1}


def _residual_split(A1, A2):
    """X2e^T[-Omega + J_l(psi) col(tau_u*, 0)] - X2e^T col(A1, A2) - X2e^T(the term (46)
    kills), psi = alpha + psi_e."""
    psi = al + pe
    tu = O1 * sp.cos(psi) + O2 * sp.sin(psi)
    lhs = e1 * (-O1 + sp.cos(psi) * tu) + e2 * (-O2 + sp.sin(psi) * tu)
    kill = Paper.kill(sp.Matrix([O1, O2]), al)
    return lhs - (e1 * A1 + e2 * A2) - (e1 * kill[0] + e2 * kill[1])


def _brackets():
    b1 = (sp.cos(pe) - 1) * sp.cos(al) - sp.sin(pe) * sp.sin(al)
    b2 = (sp.cos(pe) - 1) * sp.sin(al) + sp.sin(pe) * sp.cos(al)
    tu = O1 * sp.cos(al + pe) + O2 * sp.sin(al + pe)
    return b1, b2, tu


def test_eq43_44_as_printed_is_false():
    b1, b2, tu = _brackets()
    printed = _residual_split((tu + O1 * sp.cos(al)) * b1, (tu + O2 * sp.sin(al)) * b2)
    assert exact_counterexample(printed, PT43) != 0
    # what is missing is exactly Omega2 cos(alpha) b2 in A1 and Omega1 sin(alpha) b1 in A2
    assert is_zero(printed - (e1 * O2 * sp.cos(al) * b2 + e2 * O1 * sp.sin(al) * b1))


def test_eq43_44_corrected():
    """(43) holds with A1 = (tau_u* + Omega1 cos a) b1 + Omega2 cos a b2,
    A2 = (tau_u* + Omega2 sin a) b2 + Omega1 sin a b1 (Paper.A), i.e. col(A1, A2) =
    J_l(psi) col(tau_u*, 0) - Omega - (the term (46) kills); it vanishes at psi_e = 0."""
    b1, b2, tu = _brackets()
    A = Paper.A(tu, sp.Matrix([O1, O2]), al, pe)
    assert is_zero(_residual_split(A[0], A[1]))
    assert is_zero(A.subs(pe, 0))
    Jl = Paper.Jl(al + pe)
    assert is_zero(A - (Jl * sp.Matrix([tu, 0]) - sp.Matrix([O1, O2])
                        - Paper.kill(sp.Matrix([O1, O2]), al)))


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
    Om = sp.Matrix([Om1, Om2])
    a = Paper.alpha_psi(Om, psi_d)
    assert is_zero(Paper.kill(Om, a))
    norm = sp.sqrt(Dn**2 + Nn**2)
    assert is_zero(norm * sp.cos(a) - Om1) and is_zero(norm * sp.sin(a) - Om2)


def test_residual_bound():
    """With col(Omega1, Omega2) = rho col(cos a, sin a) (what (46) gives), the residual
    col(A1, A2) of (44) has norm rho |sin psi_e| <= rho |psi_e|, rho = |Omega| <= tau_u^max
    of (41) under (47)."""
    rho = sp.Symbol("rho", positive=True)
    Om = rho * sp.Matrix([sp.cos(al), sp.sin(al)])
    A = Paper.A(Paper.tau_u_star(Om, al + pe), Om, al, pe)
    assert is_zero((A.T * A)[0] - rho**2 * sp.sin(pe)**2)


def test_C1_partials_of_alpha_psi():
    """(C1): d alpha_psi/d. = (-dOmega1/d. Omega2 + dOmega2/d. Omega1)/(Omega1^2 + Omega2^2)
    for . in tau_hat_El, X2e, psi_d, tau_ud. Proof: with Omega held fixed, alpha_psi of (46)
    has d/dOmega1 = -Omega2/|Omega|^2, d/dOmega2 = Omega1/|Omega|^2 and d/dpsi_d = 0, so the
    chain rule through Omega of (39) gives (C1) for every variable. The composite is then
    checked exactly at a rational point with sigma = x/sqrt(1 + x^2)."""
    psi_d = sp.Symbol("psi_d", real=True)
    a = Paper.alpha_psi(sp.Matrix([O1, O2]), psi_d)
    n2 = O1**2 + O2**2
    assert is_zero(sp.diff(a, O1) + O2 / n2)
    assert is_zero(sp.diff(a, O2) - O1 / n2)
    assert is_zero(sp.diff(a, psi_d))
    P = Paper()
    X2e = sp.Matrix(real("X2e1 X2e2"))
    th = sp.Matrix(real("tau_hat_Eu tau_hat_Ev"))
    tau_ud = real("tau_ud")[0]
    Om = P.Omega(sigma, X2e, th, psi_d, tau_ud)
    a = P.alpha_psi(Om, psi_d)
    pt = {X2e[0]: Q(3, 4), X2e[1]: Q(-4, 3), th[0]: 120, th[1]: 70,
          psi_d: sp.atan(Q(3, 4)), tau_ud: 1875, par("k21"): 300, par("k22"): 200}
    for v in (th[0], th[1], X2e[0], X2e[1], psi_d, tau_ud):
        c1 = (-sp.diff(Om[0], v) * Om[1] + sp.diff(Om[1], v) * Om[0]) / (Om[0]**2 + Om[1]**2)
        diff = (sp.diff(a, v) - c1).replace(sigma, ALG).doit()
        assert sp.simplify(sp.expand_trig(diff.xreplace(pt))) == 0


# --------------------------------------------------------------------------- Stage 2
def _alpha_r_paper(P, a_psi, psi_e, psi_d, r_d, tau_ud, dtau_ud):
    return P.alpha_r(a_psi, psi_e, psi_d, r_d, tau_ud, dtau_ud)


def stage2_loop(alpha_r_builder=_alpha_r_paper, tau_r=None, tau_r2_builder=None):
    """Coordinates (X1e, X2e, psi, r, psi_d, r_d, tau_ud, tau_ud', tau_ud'', tau_hat) with
    X1e' by (31), X2e' = F (abstract: (51) is proved above), tau_hat' abstract, the heading
    subsystems of (22), (23), alpha_psi an undefined smooth function of
    (psi_d, tau_ud, tau_hat_El, X2e); alpha_r of (57) and tau_r* of (65) from Paper (or the
    printed variants the refutations pass in)."""
    P = Paper()
    J = P.J
    c = {n: sp.Symbol(n, real=True) for n in (
        "X1e1", "X1e2", "X2e1", "X2e2", "psi", "r", "psi_d", "r_d", "tau_ud", "dtau_ud",
        "ddtau_ud", "tau_hat_Eu", "tau_hat_Ev", "tau_hat_Er", "F1", "F2", "Th_u", "Th_v",
        "Th_r", "dddtau_ud", "PSIE", "tau_Er", "tau_rd")}
    A = sp.Function("alpha_psi")(c["psi_d"], c["tau_ud"], c["tau_hat_Eu"], c["tau_hat_Ev"],
                                 c["X2e1"], c["X2e2"])
    X1e = sp.Matrix([c["X1e1"], c["X1e2"]])
    X2e = sp.Matrix([c["X2e1"], c["X2e2"]])
    K1 = P.K1
    ar_d = alpha_r_builder(P, A, c["PSIE"], c["psi_d"], c["r_d"], c["tau_ud"], c["dtau_ud"])
    build_tr2 = tau_r2_builder or (lambda P, *a: P.tau_r2(*a))
    tr2_d = build_tr2(P, A, ar_d, c["psi_d"], c["r_d"], c["tau_ud"], c["dtau_ud"],
                      c["ddtau_ud"], c["tau_rd"], c["tau_hat_Er"])
    psi_e = c["psi"] - A
    at = {c["PSIE"]: psi_e}
    a_r = ar_d.xreplace(at)
    r_e = c["r"] - a_r
    if tau_r is None:
        tau_r = P.tau_r_star(r_e, tr2_d.xreplace(at))
    rates = {X1e[0]: (-K1 * X1e + X2e)[0], X1e[1]: (-K1 * X1e + X2e)[1],
             X2e[0]: c["F1"], X2e[1]: c["F2"], c["psi"]: c["r"],
             c["r"]: (-P.d_r * c["r"] + c["tau_Er"] + tau_r) / J,
             c["psi_d"]: c["r_d"], c["r_d"]: (-P.d_r * c["r_d"] + c["tau_rd"]) / J,
             c["tau_ud"]: c["dtau_ud"], c["dtau_ud"]: c["ddtau_ud"],
             c["ddtau_ud"]: c["dddtau_ud"], c["tau_hat_Eu"]: c["Th_u"],
             c["tau_hat_Ev"]: c["Th_v"], c["tau_hat_Er"]: c["Th_r"]}
    d = sp.diff
    # f3 of (59), written out: -k3 psi_e + r_e - da_psi/dtau_hat_El tau_hat_El' - da_psi/dX2e f2
    f3 = (-P.k3 * psi_e + r_e
          - d(A, c["tau_hat_Eu"]) * c["Th_u"] - d(A, c["tau_hat_Ev"]) * c["Th_v"]
          - d(A, c["X2e1"]) * c["F1"] - d(A, c["X2e2"]) * c["F2"])
    return dict(P=P, c=c, A=A, X1e=X1e, X2e=X2e, K1=K1, ar_d=ar_d, psi_e=psi_e, a_r=a_r,
                r_e=r_e, rates=rates, f3=f3, at=at, tau_r=tau_r)


@pytest.fixture(scope="module")
def L2():
    return stage2_loop()


def _chain53(L):
    c, A, d = L["c"], L["A"], sp.diff
    return (- d(A, c["psi_d"]) * c["r_d"] - d(A, c["tau_ud"]) * c["dtau_ud"]
            - d(A, c["tau_hat_Eu"]) * c["Th_u"] - d(A, c["tau_hat_Ev"]) * c["Th_v"]
            - d(A, c["X2e1"]) * c["F1"] - d(A, c["X2e2"]) * c["F2"])


def test_eq53_and_eq59(L2):
    """(53) is the chain rule for psi_e = psi - alpha_psi(psi_d, tau_ud, tau_hat_El, X2e): it
    reads psi_e' = r - (partials times rates), with r = alpha_r + r_e by (52) whatever alpha_r
    is. (59) is the statement about alpha_r: with (57) (tau_ud', errata 12) psi_e' = f3."""
    dpsi_e = D(L2["psi_e"], L2["rates"])
    assert is_zero(dpsi_e - (L2["c"]["r"] + _chain53(L2)))
    assert is_zero(dpsi_e - L2["f3"])


def _sign_flipped_alpha_r(P, a_psi, psi_e, psi_d, r_d, tau_ud, dtau_ud):
    return P.alpha_r(a_psi, psi_e, psi_d, r_d, tau_ud, dtau_ud) + 2 * P.k3 * psi_e


def _printed_alpha_r(P, a_psi, psi_e, psi_d, r_d, tau_ud, dtau_ud):
    """(57) as printed: d alpha_psi/d tau_ud * tau_ud."""
    return (-P.k3 * psi_e + sp.diff(a_psi, psi_d) * r_d + sp.diff(a_psi, tau_ud) * tau_ud)


def _concrete_alpha_psi(c):
    """A concrete smooth alpha_psi(psi_d, tau_ud, tau_hat_Eu, tau_hat_Ev, X2e1, X2e2) for the
    counterexamples: psi_d + tau_ud/5 + tau_hat_Eu/7 - tau_hat_Ev/11 + X2e1/3 - X2e2^2/2."""
    z = sp.symbols("z1:7", real=True)
    return {sp.Function("alpha_psi"): sp.Lambda(
        z, z[0] + z[1] / 5 + z[2] / 7 - z[3] / 11 + z[4] / 3 - z[5]**2 / 2)}


def _exact_point(expr, c, extra=()):
    pt = {s: Q(1, 2) for s in expr.free_symbols}
    pt.update(dict(extra))
    return pt


def test_eq59_fails_for_a_wrong_alpha_r():
    """(59) pins alpha_r: with the sign of -k3 psi_e flipped, psi_e' - f3 = 2 k3 psi_e, nonzero
    at an exact point with a concrete alpha_psi."""
    L = stage2_loop(_sign_flipped_alpha_r)
    resid = D(L["psi_e"], L["rates"]) - L["f3"]
    c = L["c"]
    pt = _exact_point(resid.replace(sp.Function("alpha_psi"),
                                    _concrete_alpha_psi(c)[sp.Function("alpha_psi")]).doit(),
                      c, {c["psi"]: 3})
    assert exact_counterexample(resid, pt, _concrete_alpha_psi(c)) != 0


def test_eq57_as_printed_fails():
    """(57) prints d alpha_psi/d tau_ud * tau_ud; then (59) fails by
    d alpha_psi/d tau_ud (tau_ud' - tau_ud): proved, and nonzero at an exact point."""
    L = stage2_loop(_printed_alpha_r)
    c = L["c"]
    resid = D(L["psi_e"], L["rates"]) - L["f3"]
    assert is_zero(resid - sp.diff(L["A"], c["tau_ud"]) * (c["tau_ud"] - c["dtau_ud"]))
    fn = _concrete_alpha_psi(c)
    pt = _exact_point(resid.replace(*next(iter(fn.items()))).doit(), c,
                      {c["tau_ud"]: 3, c["dtau_ud"]: 1})
    assert exact_counterexample(resid, pt, fn) != 0


def _V(L):
    P, X1e, X2e = L["P"], L["X1e"], L["X2e"]
    V1, V2, V3, V4 = P.V(X1e, X2e, L["psi_e"], L["r_e"])
    # E2 defined through (49): V2' = -rho1 X1e^T K1 X1e - X2e^T K2 sigma(X2e) + E2
    sKs = (X2e.T * P.K2 * P.sig(sigma, X2e))[0]
    base = -P.rho1 * (X1e.T * P.K1 * X1e)[0] - sKs
    E2 = D(V2, L["rates"]) - base
    return V2, V3, V4, E2, base


def _E3(L, E2):
    c, A, d = L["c"], L["A"], sp.diff
    return E2 + L["P"].rho2 * L["psi_e"] * (
        L["r_e"] - d(A, c["tau_hat_Eu"]) * c["Th_u"] - d(A, c["tau_hat_Ev"]) * c["Th_v"]
        - d(A, c["X2e1"]) * c["F1"] - d(A, c["X2e2"]) * c["F2"])


def _unknown(L):
    c, ar, at, d = L["c"], L["ar_d"], L["at"], sp.diff
    return (d(ar, c["tau_hat_Eu"]) * c["Th_u"] + d(ar, c["tau_hat_Ev"]) * c["Th_v"]
            + d(ar, c["X2e1"]) * c["F1"] + d(ar, c["X2e2"]) * c["F2"]).xreplace(at) \
        + d(ar, c["PSIE"]).xreplace(at) * L["f3"]


def _E4(L, E3):
    P, c = L["P"], L["c"]
    tt_r = c["tau_Er"] - c["tau_hat_Er"]
    return E3 + P.rho3 * P.J * L["r_e"] * (
        (-P.d_r * (L["r_e"] - P.k3 * L["psi_e"]) + tt_r) / P.J - _unknown(L))


def test_eq58(L2):
    """(58) with E3 of (56) (the print's tau_hat_El there is its derivative)."""
    V2, V3, V4, E2, base = _V(L2)
    P = L2["P"]
    rhs = base - P.rho2 * P.k3 * L2["psi_e"]**2 + _E3(L2, E2)
    assert is_zero(D(V3, L2["rates"]) - rhs)


def test_eq62_with_free_tau_r():
    """(62) for any tau_r: it shows what tau_r2 of (64) must cancel."""
    tau_r = sp.Symbol("tau_r_free", real=True)
    L = stage2_loop(tau_r=tau_r)
    P, c, ar, at, A, d = L["P"], L["c"], L["ar_d"], L["at"], L["A"], sp.diff
    J = P.J
    V2, V3, V4, E2, base = _V(L)
    bracket = (-P.d_r * (d(A, c["psi_d"]) * c["r_d"] + d(A, c["tau_ud"]) * c["dtau_ud"])
               + c["tau_hat_Er"] + tau_r
               - (J * d(ar, c["psi_d"]) * c["r_d"]
                  + d(ar, c["r_d"]) * (-P.d_r * c["r_d"] + c["tau_rd"])
                  + J * d(ar, c["tau_ud"]) * c["dtau_ud"]
                  + J * d(ar, c["dtau_ud"]) * c["ddtau_ud"]).xreplace(at))
    rhs = base - P.rho2 * P.k3 * L["psi_e"]**2 + P.rho3 * L["r_e"] * bracket \
        + _E4(L, _E3(L, E2))
    assert is_zero(D(V4, L["rates"]) - rhs)


def test_eq66_and_eq67(L2):
    """With tau_r* = beta_r1 tau_r1 + tau_r2 (65): V4' = ... - rho3 beta_r1 k4 r_e^2 + E4 and
    r_e' = (1/J)[-beta_r1 k4 r_e - d_r(r_e - k3 psi_e) + tau~_Er] - (unknown terms). The print's
    (66), (67) carry k4 alone: they hold for the stabilizing tau_r of (64) (beta_r1 = 1)."""
    P, c = L2["P"], L2["c"]
    J = P.J
    V2, V3, V4, E2, base = _V(L2)
    E4 = _E4(L2, _E3(L2, E2))
    rhs66 = base - P.rho2 * P.k3 * L2["psi_e"]**2 \
        - P.rho3 * P.beta_r1 * P.k4 * L2["r_e"]**2 + E4
    V4_dot = D(V4, L2["rates"])
    assert is_zero(V4_dot - rhs66)
    rhs67 = (-P.beta_r1 * P.k4 * L2["r_e"] - P.d_r * (L2["r_e"] - P.k3 * L2["psi_e"])
             + c["tau_Er"] - c["tau_hat_Er"]) / J - _unknown(L2)
    assert is_zero(D(L2["r_e"], L2["rates"]) - rhs67)
    # the printed (66) (k4 alone) is off by (beta_r1 - 1) rho3 k4 r_e^2 (it follows from the
    # proof above); nonzero at an exact point with a concrete alpha_psi and beta_r1 = 2
    printed66 = base - P.rho2 * P.k3 * L2["psi_e"]**2 - P.rho3 * P.k4 * L2["r_e"]**2 + E4
    resid = (rhs66 - printed66).expand()
    assert is_zero(resid + P.rho3 * (P.beta_r1 - 1) * P.k4 * L2["r_e"]**2)
    fn = _concrete_alpha_psi(c)
    pt = _exact_point(resid.replace(*next(iter(fn.items()))).doit(), c,
                      {P.beta_r1: 2, c["r"]: 3})
    assert exact_counterexample(resid, pt, fn) != 0


def _printed_tau_r2(P, a_psi, a_r, psi_d, r_d, tau_ud, dtau_ud, ddtau_ud, tau_rd, tau_hat_Er):
    """(64) as printed: its last term is J d alpha_r/d tau_ud' * tau_ud' (one dot)."""
    return P.tau_r2(a_psi, a_r, psi_d, r_d, tau_ud, dtau_ud, dtau_ud, tau_rd, tau_hat_Er)


def test_eq64_as_printed_fails():
    """(64) prints J d alpha_r/d tau_ud' * tau_ud' as its last term; (62) and the chain rule in
    (60) need tau_ud''. With the printed term V4' misses (66) by
    rho3 J r_e d alpha_r/d tau_ud' (tau_ud' - tau_ud''): proved, and nonzero at an exact point
    with a concrete alpha_psi."""
    L = stage2_loop(tau_r2_builder=_printed_tau_r2)
    P, c = L["P"], L["c"]
    V2, V3, V4, E2, base = _V(L)
    rhs66 = base - P.rho2 * P.k3 * L["psi_e"]**2 \
        - P.rho3 * P.beta_r1 * P.k4 * L["r_e"]**2 + _E4(L, _E3(L, E2))
    resid = D(V4, L["rates"]) - rhs66
    gap = P.rho3 * P.J * L["r_e"] * sp.diff(L["ar_d"], c["dtau_ud"]).xreplace(L["at"]) \
        * (c["dtau_ud"] - c["ddtau_ud"])
    assert is_zero(resid - gap)
    fn = _concrete_alpha_psi(c)
    pt = _exact_point(gap.replace(*next(iter(fn.items()))).doit(), c,
                      {c["r"]: 3, c["dtau_ud"]: 2, c["ddtau_ud"]: 1})
    assert exact_counterexample(gap, pt, fn) != 0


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
    assert exact_counterexample((printed - tu).subs(pe, 0), PT43) != 0
