"""The generated functions against the independent reference of tests/reference/ (written from
the paper's equations with the errata, sharing no code with derive/), elementwise, at seeded
points with asymmetric parameters, for both saturation functions.

Every element is held to its own relative tolerance: |generated - reference| <= RTOL * |reference|
for that element alone (no scaling by the largest output); an element the reference gives as
exactly zero must be at most ZERO_ATOL in magnitude.
"""
import numpy as np
import pytest
from mpmath import mp

from conftest import RTOL_REFERENCE
from odin import loader
from reference import control, lyapunov, model, mpf, observers, workdps
from reference import points as pts

# RTOL_REFERENCE (conftest.py): the generated double-precision code against the 40-digit
# reference, per element. Measured worst case over these points 2.0e-15; where an element is
# itself ill-conditioned in its inputs it is larger (a sigma argument near 0 that cancels terms
# of 1e3, V_Sigma' along a run: 1.2e-12, tests/test_plumbing.py).
ZERO_ATOL = 1e-12
# The hand-derived partials of alpha_psi, alpha_r against mpmath's numerical differentiation
# at 40 digits.
RTOL_PARTIALS = 1e-25
SIGMAS = ("tanh", "algebraic")
N_POINTS = 4


def _mp(d):
    return {k: mpf(float(v)) for k, v in d.items()}


def _check(name, got, want, labels):
    got = np.asarray(got, dtype=float).ravel()
    want = np.array([float(v) for v in want])
    assert got.shape == want.shape, (name, got.shape, want.shape)
    bad = []
    for g, w, lab in zip(got, want, labels):
        ok = abs(g) <= ZERO_ATOL if w == 0 else abs(g - w) <= RTOL_REFERENCE * abs(w)
        if not ok:
            bad.append(f"{lab}: generated {g!r}, reference {w!r}")
    assert not bad, f"{name}: " + "; ".join(bad)


def _call(lib, fname, values):
    """Call a generated function with each input filled by element name from ``values``."""
    f = lib.function(fname)
    args = [[float(values[n]) for n in names]
            for _, names in lib.entry["functions"][fname]["inputs"]]
    outs = f.call(args)
    return {n: np.array(o).ravel()
            for (n, _), o in zip(lib.entry["functions"][fname]["outputs"], outs)}


def _labels(lib, fname, out):
    return lib.names(fname, "outputs", out)


@pytest.fixture(scope="module", params=SIGMAS)
def sigma(request):
    return request.param


@pytest.fixture(scope="module")
def glib(sigma):
    return loader.library(sigma, "compiled")


def test_reference_imports_nothing_of_the_implementation():
    """The reference shares no code with derive/ or odin/: no module of it imports them."""
    import ast
    import pathlib
    import reference
    for path in pathlib.Path(reference.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            for n in names:
                assert n.split(".")[0] not in ("derive", "odin", "sympy"), (path.name, n)


def test_points_are_asymmetric():
    a = pts.ASYMMETRIC
    for x, y in (("k11", "k12"), ("k21", "k22"), ("kEl1", "kEl2"), ("k1El1", "k1El2"),
                 ("k2El1", "k2El2"), ("k1El1", "k2El1"), ("k1El2", "k2El2"), ("k1Er", "k2Er"),
                 ("rho1", "rho2"), ("rho2", "rho3"), ("rho1", "rho3"), ("beta_u1", "beta_r1")):
        assert a[x] != a[y], (x, y)
    assert a["omega_ud"] != 1


def test_plant_and_reference(glib, sigma, rng):
    for _ in range(N_POINTS):
        p, s = pts.parameters(rng), pts.state(rng)
        tau = {"tau_u": rng.normal(0, 1000), "tau_r": rng.normal(0, 50)}
        got = _call(glib, "plant", {**p, **s, **tau})["x_dot"]
        with workdps():
            P, S = _mp(p), _mp(s)
            want = model.plant(P, [S[n] for n in lyapunov.PLANT], mpf(tau["tau_u"]),
                               mpf(tau["tau_r"]), (P["tau_Eu"], P["tau_Ev"], P["tau_Er"]))
        _check("plant", got, want, lyapunov.PLANT)
        got = _call(glib, "reference", {**p, **s})["ref_dot"]
        with workdps():
            want = model.reference(P, [S[n] for n in lyapunov.REF], S["tau_ud"], P["tau_rd"])
        _check("reference", got, want, lyapunov.REF)


@pytest.mark.parametrize("mode", ["sf", "of"])
def test_controller(glib, sigma, mode, rng):
    sig = model.sigma(sigma)
    fname = f"controller_{mode}"
    for _ in range(N_POINTS):
        p, s = pts.parameters(rng), pts.state(rng)
        got = _call(glib, fname, {**p, **s})
        with workdps():
            c = lyapunov.controller(mode, _mp(p), sig, _mp(s))
        for out, key in (("tau", "tau"), ("xi_dot", "xi_dot"), ("tau_hat", "tau_hat")):
            _check(f"{fname}.{out}", got[out], c[key], _labels(glib, fname, out))


@pytest.mark.parametrize("mode", ["sf", "of"])
def test_observer_centre(glib, sigma, mode, rng):
    fname = f"observer_centre_{mode}"
    for _ in range(N_POINTS):
        p, s = pts.parameters(rng), pts.state(rng)
        got = _call(glib, fname, {**p, **s})["xi0"]
        with workdps():
            P, S = _mp(p), _mp(s)
            if mode == "sf":
                want = observers.centre_sf(P, [S[n] for n in lyapunov.PLANT])
            else:
                want = observers.centre_of(P, [S[n] for n in lyapunov.PLANT[:3]],
                                           [S[n] for n in lyapunov.OBS["of"]])
        _check(fname, got, want, _labels(glib, fname, "xi0"))


@pytest.mark.parametrize("mode", ["sf", "of"])
def test_closed_loop_rhs(glib, sigma, mode, rng):
    """ode_<mode>: plant, reference, prefilter (with omega_ud != 1 and the command), observers."""
    sig = model.sigma(sigma)
    fname = f"ode_{mode}"
    for _ in range(N_POINTS):
        p, s = pts.parameters(rng), pts.state(rng)
        got = _call(glib, fname, {**p, **s, "t": 0.0})["ode"]
        with workdps():
            f = lyapunov.closed_loop(mode, _mp(p), sig, _mp(s))
        names = lyapunov.state_names(mode)
        assert list(names) == glib.names(fname, "inputs", "x")
        _check(fname, got, [f[n] for n in names], names)


@pytest.mark.parametrize("mode", ["sf", "of"])
def test_diagnostics(glib, sigma, mode, rng):
    sig = model.sigma(sigma)
    fname = f"diagnostics_{mode}"
    for _ in range(N_POINTS):
        p, s = pts.parameters(rng), pts.state(rng)
        got = _call(glib, fname, {**p, **s})
        with workdps():
            d = lyapunov.diagnostics(mode, _mp(p), sig, _mp(s))
        for out in got:
            _check(f"{fname}.{out}", got[out], d[out], _labels(glib, fname, out))


@pytest.mark.parametrize("mode", ["sf", "of"])
def test_cost(glib, sigma, mode, rng):
    """V_Sigma (C6), its rate along the loop, l (20), u*^T R u*, W (72), V4 and its rate; with
    beta_u1 != beta_r1 (the general formula) and with beta_u1 = beta_r1 (72)."""
    sig = model.sigma(sigma)
    fname = f"cost_{mode}"
    for k in range(N_POINTS):
        p, s = pts.parameters(rng), pts.state(rng)
        if k % 2:
            p["beta_r1"] = p["beta_u1"]
        got = _call(glib, fname, {**p, **s})["cost"]
        with workdps():
            c = lyapunov.cost(mode, _mp(p), sig, _mp(s))
        labels = _labels(glib, fname, "cost")
        _check(fname, got, [c[n] for n in labels], labels)


def test_W_is_minus_2beta_Vdot_in_the_reference(rng):
    """A property of the reference itself (docs/cost.md): with beta_u1 = beta_r1 = beta,
    W = -2 beta V_Sigma'."""
    sig = model.sigma("tanh")
    p, s = pts.parameters(rng), pts.state(rng)
    p["beta_r1"] = p["beta_u1"]
    with workdps():
        c = lyapunov.cost("of", _mp(p), sig, _mp(s))
        assert abs(c["W"] + 2 * p["beta_u1"] * c["V_Sigma_dot"]) <= mpf(10)**-30 * abs(c["W"])


def test_partials_against_numerical_differentiation(rng):
    """The hand-derived partials of alpha_psi (46) and alpha_r (57) (control.py) against
    mpmath.diff of alpha_psi, alpha_r as functions of psi_d, tau_ud, r_d, tau_ud' at fixed X2e,
    tau_hat_El, psi_e."""
    sig = model.sigma("tanh")
    for _ in range(N_POINTS):
        p, s = _mp(pts.parameters(rng)), pts.state(rng)
        with workdps():
            X2e = [mpf(rng.normal(0, 2)), mpf(rng.normal(0, 2))]
            th = [mpf(rng.uniform(100, 250)), mpf(rng.uniform(0, 140))]
            psi_e, r_d, dt = mpf(rng.normal()), mpf(s["r_d"]), mpf(s["dtau_ud"])
            pd0, t0 = mpf(s["psi_d"]), mpf(s["tau_ud"])

            def a_psi(pd, t):
                return control.alpha_psi_and_partials(
                    control.omega(p, sig, X2e, th, pd, t), pd, t)

            def a_r(pd, rd, t, dtt):
                return control.alpha_r_and_partials(p, a_psi(pd, t), psi_e, rd, dtt)["alpha_r"]

            a = a_psi(pd0, t0)
            ar = control.alpha_r_and_partials(p, a, psi_e, r_d, dt)
            num = {
                "A_p": mp.diff(lambda x: a_psi(x, t0)["alpha_psi"], pd0),
                "A_t": mp.diff(lambda x: a_psi(pd0, x)["alpha_psi"], t0),
                "A_pp": mp.diff(lambda x: a_psi(x, t0)["alpha_psi"], pd0, 2),
                "A_tt": mp.diff(lambda x: a_psi(pd0, x)["alpha_psi"], t0, 2),
                "A_pt": mp.diff(lambda x, y: a_psi(x, y)["alpha_psi"], (pd0, t0), (1, 1)),
                "R_p": mp.diff(lambda x: a_r(x, r_d, t0, dt), pd0),
                "R_r": mp.diff(lambda x: a_r(pd0, x, t0, dt), r_d),
                "R_t": mp.diff(lambda x: a_r(pd0, r_d, x, dt), t0),
                "R_dt": mp.diff(lambda x: a_r(pd0, r_d, t0, x), dt),
            }
            have = {**a, **ar}
            for k, v in num.items():
                assert abs(have[k] - v) <= RTOL_PARTIALS * abs(v), (k, have[k], v)


def test_prefilter_step_solves_the_prefilter():
    """The closed-form step response of model.prefilter_step satisfies the prefilter ODE:
    its derivatives (numerical, 40 digits) are the returned dtau, ddtau, and the third equals
    the prefilter's right side."""
    tau0, cmd, w = mpf(1875), mpf(2100), mpf("1.7")
    with workdps():
        for t in (mpf("0.3"), mpf(1), mpf("4.2")):
            tau, d1, d2 = model.prefilter_step(t, tau0, cmd, w)
            f = lambda z: model.prefilter_step(z, tau0, cmd, w)[0]
            assert abs(mp.diff(f, t) - d1) < mpf(10)**-25 * abs(d1)
            assert abs(mp.diff(f, t, 2) - d2) < mpf(10)**-25 * abs(d2)
            d3 = model.prefilter(tau, d1, d2, cmd, w)[2]
            assert abs(mp.diff(f, t, 3) - d3) < mpf(10)**-20 * abs(d3)
        # at rest before the step and continuous at it: tau, tau', tau'' -> (tau0, 0, 0)
        z = model.prefilter_step(mpf(10)**-20, tau0, cmd, w)
        assert abs(z[0] - tau0) < 1e-30 and abs(z[1]) < 1e-30 and abs(z[2]) < 1e-15
