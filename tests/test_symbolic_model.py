"""Model reduction, Section 2: (4) and (6), and (7) from the full model (1) under Assumption 2.1
with the current-induced load that (5) should define; the cascade forms (22), (23). The reduced
model (7), the reference (9) and J_l are written from the paper (tests/symbolic.py); derive's
full model (1) and cascade form (22) are checked against them (derive's (7) and (9) are pinned
to the same expressions in tests/test_symbolic_pinned.py)."""
import pytest
import sympy as sp

from derive import full_model, model
from derive.symbols import Symbols
from symbolic import D, Paper, exact_counterexample, is_zero, rational_point

pytestmark = pytest.mark.symbolic


def _setup():
    S = Symbols()
    psi, u, v, r = (S.plant[n] for n in ("psi", "u", "v", "r"))
    nu = sp.Matrix([u, v, r])
    vE = sp.Matrix(sp.symbols("v_Ecx v_Ecy", real=True)) .col_join(sp.Matrix([0]))
    return S, psi, nu, vE


def test_eq4_current_terms_cancel():
    """(4): M_A nu_c' + C_A(nu_c) nu + C_A(nu) nu_c = 0 for nu_c = J^-1(psi) v_Ec, v_Ec constant,
    where nu_c' = d/dt J^-1(psi) v_Ec with psi' = r."""
    S, psi, nu, vE = _setup()
    p = S.p
    nu_c = model.rotation(psi).T * vE
    nu_c_dot = sp.diff(nu_c, psi) * nu[2]
    M_A = sp.diag(p["m_A"], p["m_A"], p["J_A"])
    lhs = M_A * nu_c_dot + model.coriolis(p["m_A"], nu_c) * nu + model.coriolis(p["m_A"], nu) * nu_c
    assert is_zero(lhs)


def test_eq6_relative_velocity_split():
    """(6): C_A(nu_r) nu_r = C_A(nu) nu - C_A(nu_c) nu - C_A(nu) nu_c, using C_A(nu_c) nu_c = 0."""
    S, psi, nu, vE = _setup()
    mA = S.p["m_A"]
    nu_c = model.rotation(psi).T * vE
    C = model.coriolis
    assert is_zero(C(mA, nu_c) * nu_c)
    assert is_zero(C(mA, nu - nu_c) * (nu - nu_c)
                   - (C(mA, nu) * nu - C(mA, nu_c) * nu - C(mA, nu) * nu_c))


def test_eq7_from_eq1_with_current_load():
    """(1) with nu_r = nu - nu_c, Assumption 2.1 (3), equals (7) with
    tau_E = tau_Ecurrent + tau_Ewind + tau_Ewave and tau_Ecurrent = D v_Ec (earth-fixed,
    constant because surge and sway damping are equal). (5) as printed, -D J^-1(psi) nu_c =
    J^-1(psi) tau_Ecurrent, has the wrong sign and rotates nu_c twice: it is refuted below."""
    S, psi, nu, vE = _setup()
    tau = sp.Matrix(sp.symbols("tau_u tau_r", real=True))
    wind = sp.Matrix(sp.symbols("tau_Ewind1:4", real=True))
    wave = sp.Matrix(sp.symbols("tau_Ewave1:4", real=True))
    full = full_model.plant_rhs(S, sp.Matrix(sp.symbols("x y", real=True)).col_join(
        sp.Matrix([psi])), nu, tau[0], tau[1], vE, wind, wave)
    M, Dm = model.matrices(S)
    tau_E = Dm * vE + wind + wave
    # the reduced model (7) as written from the paper (tests/symbolic.py), not derive's
    reduced = Paper().plant(psi, *nu, tau[0], tau[1], list(tau_E))
    assert is_zero(full - reduced)
    # tau_Ecurrent = D v_Ec is the J-conjugate of D: J(psi) D J^-1(psi) v_Ec = D v_Ec
    Jm = model.rotation(psi)
    assert is_zero(Jm * Dm * Jm.T * vE - Dm * vE)
    # (5) as printed: J(psi) (-D J^-1(psi) nu_c) is not constant in psi, so no constant
    # earth-fixed tau_Ecurrent satisfies it
    printed = Jm * (-Dm * Jm.T * (Jm.T * vE))
    dprinted = sp.diff(printed, psi)[0]
    pt = rational_point(dprinted.free_symbols, {psi: sp.atan(sp.Rational(3, 4))})
    assert exact_counterexample(dprinted, pt) != 0


def test_eq22_cascade_form():
    """(22): with X2 = J_l(psi) col(u, v), (7) gives m X2' = -d_l X2 + tau_El + J_l(psi) tau_l
    and J r' = -d_r r + tau_Er + tau_r ('r' = ...', not 'r' - ...')."""
    S, psi, nu, _ = _setup()
    tau_u, tau_r = sp.symbols("tau_u tau_r", real=True)
    tE = sp.Matrix([S.env[n] for n in ("tau_Eu", "tau_Ev", "tau_Er")])
    eta = sp.Matrix([S.plant["x"], S.plant["y"], psi])
    f = Paper().plant(psi, *nu, tau_u, tau_r, list(tE))     # (7) written from the paper
    rates = dict(zip(list(eta) + list(nu), f))
    X2 = Paper.Jl(psi) * sp.Matrix([nu[0], nu[1]])
    X2_dot, r_dot = model.cascade_rhs(S, X2, nu[2], psi, tau_u, tau_r,
                                      sp.Matrix([tE[0], tE[1]]), tE[2])
    assert is_zero(D(X2, rates) - X2_dot)
    assert is_zero(D(nu[2], rates) - r_dot)
    assert is_zero(D(sp.Matrix([eta[0], eta[1]]), rates) - X2)


def test_eq23_reference_cascade():
    """(23) from (9): m X2d' = -d_l X2d + J_l(psi_d) tau_dl, and (34)'s identity
    D_l X2d + M_l X2d' = J_l(psi_d) tau_dl."""
    S = Symbols()
    ref = S.ref
    eta_d = sp.Matrix([ref["x_d"], ref["y_d"], ref["psi_d"]])
    nu_d = sp.Matrix([ref["u_d"], ref["v_d"], ref["r_d"]])
    tau_ud, tau_rd = S.tauref["tau_ud"], S.tauref["tau_rd"]
    f = Paper().plant(eta_d[2], *nu_d, tau_ud, tau_rd, [0, 0, 0])   # (9) from the paper
    rates = dict(zip(list(eta_d) + list(nu_d), f))
    X2d = Paper.Jl(eta_d[2]) * sp.Matrix([nu_d[0], nu_d[1]])
    tau_dl = Paper.Jl(eta_d[2]) * sp.Matrix([tau_ud, 0])
    assert is_zero(S.m * D(X2d, rates) - (-S.p["d_l"] * X2d + tau_dl))
    assert is_zero(S.J * D(nu_d[2], rates) - (-S.p["d_r"] * nu_d[2] + tau_rd))
