"""odin.certificate: the Hessian H(rho, phi) of V4' at the reference, the SDP over the weights
rho and its dual certificate.

Expected values come from elsewhere than the code under test: entries of H worked by hand from
(31), (35) and (67) with (65); V4' evaluated by the sampling tool odin.lyapunov (its own
placement of the state, the compiled cost_sf) at small errors; eigenvalues computed here by
numpy at rho the SDP never saw; the exact rational check of the dual certificate."""
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from conftest import needs_extra

from odin import certificate as C
from odin.commands import certificate as C_cmd
from odin import lyapunov, params

SDP = needs_extra("sdp", "cvxpy", "clarabel")   # the tests that solve the SDP
ROOT = Path(__file__).resolve().parent.parent
RTOL_HESSIAN = 1e-9      # AD Hessian entries against the hand-derived ones
RTOL_QUADRATIC = 2e-3    # V4'(eps e) / (eps^2 e^T H e / 2) at eps = 1e-4 (cubic terms)
EPS = 1e-4               # size of the errors at which the sampling tool is evaluated
# asymmetric gains: every per-axis index and every gain shows in H
ASYM = dict(k11=0.4, k12=0.7, k21=3.0, k22=5.0, k3=2.5, k4=13.0, beta_r1=2.5)
IX = {n: i for i, n in enumerate(C.ERRORS)}


def _hand_line_entries(s):
    """H0, H1, H2, H3 entries on the straight line at psi_d = 0, by hand.

    V4' = rho1 X1e.X1e' + m X2e.X2e' + rho2 psi_e psi_e' + rho3 J r_e r_e', and at e = 0:
    X1e' = -K1 X1e + X2e (31); per axis m X2ie' = (d_l k1i - m k1i^2) X1ie - (d_l - m k1i + k2i)
    X2ie + (psi_e terms) (35) with (39) (sigma'(0) = 1); psi_e' = -k3 psi_e + r_e + ... (59);
    d r_e'/d r_e = -(d_r + beta_r1 k4)/J + k3 (67) with (65), because alpha_r contains -k3 psi_e
    and psi_e' contains r_e. The Hessian is twice the quadratic form's matrix."""
    v, g = s.vehicle, s.gains
    m, J = v.m, v.J
    E = {}
    for i, (k1, k2) in enumerate(((g.k11, g.k21), (g.k12, g.k22))):
        a, b = IX[f"X1e{i + 1}"], IX[f"X2e{i + 1}"]
        E[(1, a, a)] = -2 * k1
        E[(1, a, b)] = 1.0
        E[(1, b, b)] = 0.0
        E[(0, a, a)] = 0.0
        E[(0, a, b)] = v.d_l * k1 - m * k1 ** 2
        E[(0, b, b)] = -2 * (v.d_l - m * k1 + k2)
    r, p = IX["r_e"], IX["psi_e"]
    E[(2, p, r)] = 1.0
    for i in (0, 1, 2):
        E[(i, r, r)] = 0.0
    E[(3, r, r)] = 2 * (J * g.k3 - v.d_r - g.beta_r1 * g.k4)
    return E


@pytest.mark.parametrize("mode", C.MODES)
def test_line_hessian_matches_hand_derivation(mode):
    case = C.Case("paper", mode, "line")
    fam = C.family(case, gains=ASYM)
    s = C.scenario_of("paper", mode, ASYM)
    for (i, a, b), want in _hand_line_entries(s).items():
        got = fam.H[0, i, a, b]
        scale = max(1.0, abs(want))
        assert abs(got - want) <= RTOL_HESSIAN * scale, (i, C.ERRORS[a], C.ERRORS[b], got, want)
    # the two axes do not couple at the origin of the X1e/X2e blocks
    for a in ("X1e1", "X2e1"):
        for b in ("X1e2", "X2e2"):
            assert np.all(np.abs(fam.H[0, :, IX[a], IX[b]]) <= 1e-9)


def test_r_e_diagonal_of_the_presets_is_positive():
    """Section 6 gains (shared by the fast preset): 2 (J k3 - d_r - beta_r1 k4) = 2 (48 - 46)."""
    for preset in params.PRESETS:
        fam = C.family(C.Case(preset, "state", "circle"), n_phases=8)
        np.testing.assert_allclose(fam.H[:, 3, 5, 5], 4.0, rtol=RTOL_HESSIAN)
        np.testing.assert_allclose(fam.H[:, :3, 5, 5], 0.0, atol=1e-9)


def test_affine_in_rho_and_loop_free_of_rho(lib_serialized, rng):
    """H at four rho reconstructs H at a fifth; the reason: ode_sf does not depend on rho."""
    case = C.Case("fast", "state", "circle")
    rhos = rng.uniform(0.5, 500.0, (5, 3))
    H = [C.hessian_at(case, r, 0.7) for r in rhos]
    # H(r4) = sum_j c_j H(r_j) with sum c_j = 1, sum c_j r_j = r4 (affine combination)
    A = np.vstack([np.ones(4), rhos[:4].T])
    c = np.linalg.solve(A, np.concatenate([[1.0], rhos[4]]))
    rec = sum(cj * Hj for cj, Hj in zip(c, H[:4]))
    assert np.abs(rec - H[4]).max() <= 1e-9 * np.abs(H[4]).max()
    f = lib_serialized.function("ode_sf")
    pn = lib_serialized.names("ode_sf", "inputs", "p")
    s = params.fast(feedback="state")
    from odin import core
    p = core.parameter_vector(lib_serialized, "ode_sf", s, s.reference.tau_ud0, 16.0)
    x = rng.normal(size=18)
    base = np.array(f(0.0, x, [], p, [])[0])
    for n in C.RHO:
        q = p.copy()
        q[pn.index(n)] *= 37.0
        assert np.array_equal(np.array(f(0.0, x, [], q, [])[0]), base), n


def test_state_map_hits_the_errors(lib_serialized, rng):
    """The closed-loop state placed at errors e gives back e, tau~ = 0 and zero state-estimate
    errors through diagnostics_<mode>."""
    import casadi as ca
    from odin import core
    for mode in C.MODES:
        s = C.scenario_of("fast", mode, ASYM)
        u_d, v_d, r_d, tau_rd = C.steady_reference(s, "circle")
        p = core.parameter_vector(lib_serialized, f"ode_{params.SUFFIX[mode]}", s,
                                  s.reference.tau_ud0, tau_rd)
        e = ca.SX.sym("e", 6)
        x = C.state_at_errors(lib_serialized, mode, e, 0.9, [u_d, v_d, r_d], ca.DM(p))
        fx = ca.Function("x", [e], [x])
        diag = lib_serialized.function(f"diagnostics_{params.SUFFIX[mode]}")
        names = [n for n, _ in
                 lib_serialized.entry["functions"][f"diagnostics_{params.SUFFIX[mode]}"]["outputs"]]
        for _ in range(5):
            ev = rng.normal(0, [3, 3, 1, 1, 0.5, 0.3])
            out = dict(zip(names, (np.array(o).ravel() for o in diag(fx(ev), p))))
            np.testing.assert_allclose(out["errors"], ev, atol=1e-10)
            np.testing.assert_allclose(out["tau_tilde"], 0.0, atol=1e-9)
            np.testing.assert_allclose(out["state_tilde"], 0.0, atol=1e-12)


def test_weight_matrix_is_V4(lib, rng):
    """e^T P e / 2 with P = weight_matrix equals V4 of diagnostics_sf at states the sampling
    tool places at errors e (rho asymmetric)."""
    rho = np.array([3.0, 5.0, 7.0])
    s = params.paper(feedback="state").replace(weights=dict(zip(C.RHO, rho)))
    fam = C.family(C.Case("paper", "state", "line"))
    P = C.weight_matrix(fam, rho)
    E = rng.normal(size=(6, 6))
    L = s.loads
    X, Pv = lyapunov.error_states(lib, s, E, np.tile([L.tau_Eu, L.tau_Ev, L.tau_Er], (6, 1)),
                                  "line")
    V4 = np.array(lib.function("diagnostics_sf").map(6)(X.T, Pv.T)[2])[3]
    np.testing.assert_allclose(V4, 0.5 * np.einsum("ni,ij,nj->n", E, P, E), rtol=1e-12)


@pytest.mark.parametrize("segment,psi_d", [("line", 0.0), ("circle", 1.0)])
def test_hessian_agrees_with_the_sampling_tool(lib, rng, segment, psi_d):
    """V4' of odin.lyapunov (error_states + compiled cost_sf) at errors EPS d equals
    EPS^2 d^T H d / 2 to second order, H in earth-frame coordinates; the tool's circle heading
    is psi_d = 1. Along r_e alone V4' > 0 for every rho3 > 0 (the preset's gains)."""
    rho = np.array([150.0, 900.0, 7.0])
    s = params.paper(feedback="state").replace(weights=dict(zip(C.RHO, rho)))
    H = C.hessian_at(C.Case("paper", "state", segment), rho, psi_d, frame="earth")
    D = np.vstack([np.eye(6)[5], np.linalg.eigh(H)[1][:, -1], rng.normal(size=(6, 6))])
    L = s.loads
    true = np.array([L.tau_Eu, L.tau_Ev, L.tau_Er])
    X, P = lyapunov.error_states(lib, s, EPS * D, np.tile(true, (len(D), 1)), segment)
    k = lib.names("cost_sf", "outputs", "cost").index("V4_dot")
    vdot = np.array(lib.function("cost_sf").map(len(D))(X.T, P.T))[k]
    pred = 0.5 * EPS ** 2 * np.einsum("ni,ij,nj->n", D, H, D)
    np.testing.assert_allclose(vdot, pred, rtol=RTOL_QUADRATIC)
    v = s.vehicle
    assert vdot[0] > 0
    np.testing.assert_allclose(vdot[0] / EPS ** 2, rho[2] * (v.J * 4.0 - v.d_r - 2 * 8.0),
                               rtol=RTOL_QUADRATIC)


def _lambda_max_grid(fam, rho):
    return max(np.linalg.eigvalsh(h).max() for h in fam.at(rho))


@pytest.mark.parametrize("preset,segment", [("paper", "line"), ("paper", "circle"),
                                            ("fast", "circle")])
@SDP
def test_no_rho_works_for_the_presets(preset, segment, rng):
    fam = C.family(C.Case(preset, "state", segment), n_phases=16)
    ans = C.solve(fam)
    assert ans.t < 0
    # the optimum: eigenvalues at its rho by numpy and mpmath, and no other rho does better
    npv, mpv = C.lambda_max(fam, ans.rho)
    assert abs(npv + ans.t) <= 1e-6 * abs(ans.t) and abs(mpv - npv) <= 1e-9 * abs(npv)
    others = np.exp(rng.uniform(np.log(1e-3), np.log(1e7), (200, 3)))
    lm = np.array([_lambda_max_grid(fam, r) for r in others])
    assert np.all(lm >= -ans.t * (1 - 1e-6))
    # the dual certificate, exactly, and what it promises, by eigenvalues at unseen rho
    Z = C.dual_certificate(fam)
    s0, *si = C.verify_certificate(fam, Z)
    assert isinstance(s0, Fraction) and s0 > 0 and all(x >= 0 for x in si)
    assert np.all(lm >= float(s0) * (1 - 1e-12))
    assert float(s0) >= 0.99 * -ans.t


def test_exact_check_rejects_a_wrong_certificate():
    """Z = e_X1e1 e_X1e1^T at one phase: tr(Z H1) = -2 k11 < 0, so it proves nothing."""
    fam = C.family(C.Case("paper", "state", "line"))
    Z = np.zeros((1, 6, 6))
    Z[0, 0, 0] = 1.0
    s = C.verify_certificate(fam, Z)
    assert s[1] < 0 and abs(float(s[1]) + 1.0) <= 1e-9    # -2 k11 with k11 = 1/2
    # e_r e_r^T: tr(Z H_i) = H_i[r_e, r_e] = (0, 0, 0, 4) -- no strict certificate (s0 = 0)
    Z = np.zeros((1, 6, 6))
    Z[0, 5, 5] = 1.0
    s = C.verify_certificate(fam, Z)
    assert abs(float(s[0])) <= 1e-9 and abs(float(s[3]) - 4.0) <= 1e-9


def test_exact_check_is_on_the_psd_part():
    """verify_certificate checks V V^T with the negative eigenvalues of Z dropped (so what it
    checks is PSD exactly): -e_1 e_1^T + e_r e_r^T is checked as e_r e_r^T."""
    fam = C.family(C.Case("paper", "state", "line"))
    Z = np.zeros((1, 6, 6))
    Z[0, 5, 5] = 1.0
    want = C.verify_certificate(fam, Z)
    Z[0, 0, 0] = -1.0
    assert C.verify_certificate(fam, Z) == want


@SDP
def test_decay_rate_against_the_sampling_tool(lib, rng):
    """gamma of every_phase is the decay rate of V4: V4'/V4 from the tool (cost_sf V4_dot over
    diagnostics_sf V4) at small errors is <= -gamma, and = -gamma along the worst direction
    P^-1/2 v (v the top eigenvector of P^-1/2 H P^-1/2)."""
    gains = {"k4": 10.0}
    line = C.family(C.Case("paper", "state", "line"), gains=gains)
    rho = C.solve(line).rho
    g, _, _ = C.every_phase(line, rho)
    assert g > 0
    P = C.weight_matrix(line, rho)
    W = np.diag(1 / np.sqrt(np.diag(P)))
    v = np.linalg.eigh(W @ line.at(rho)[0] @ W)[1][:, -1]
    D = np.vstack([W @ v] + [W @ d for d in rng.normal(size=(8, 6))])
    s = C.scenario_of("paper", "state", gains).replace(weights=dict(zip(C.RHO, rho)))
    L = s.loads
    true = np.array([L.tau_Eu, L.tau_Ev, L.tau_Er])
    E = EPS * D / np.linalg.norm(D, axis=1)[:, None]
    X, Pv = lyapunov.error_states(lib, s, E, np.tile(true, (len(E), 1)), "line")
    k = lib.names("cost_sf", "outputs", "cost").index("V4_dot")
    vdot = np.array(lib.function("cost_sf").map(len(E))(X.T, Pv.T))[k]
    V4 = np.array(lib.function("diagnostics_sf").map(len(E))(X.T, Pv.T)[2])[3]
    ratio = vdot / V4
    assert np.all(ratio <= -g * (1 - RTOL_QUADRATIC))
    assert abs(ratio[0] + g) <= RTOL_QUADRATIC * g


@SDP
def test_decay_rate_within_the_slowest_mode(lib):
    """V4 = e^T P e / 2 decaying at gamma makes every tracking mode decay at least at gamma/2,
    so gamma <= 2 x the slowest rate of the linearised closed loop (odin.gains.local_modes, from
    the Jacobian of ode_sf; its slowest mode on the line is a tracking mode, X1e)."""
    from odin import gains as gains_cmd
    g = {"k4": 10.0}
    line = C.family(C.Case("paper", "state", "line"), gains=g)
    rho = C.solve(line).rho
    gamma = C.every_phase(line, rho)[0]
    s = C.scenario_of("paper", "state", g).replace(reference={"tau_rd_steps": ((0.0, 0.0),)})
    rate = gains_cmd.local_modes(lib, s)["line"]["rate"]
    assert 0 < gamma <= 2 * rate
    assert gamma >= 0.9 * 2 * rate     # and the SDP's weights come close to that limit


@SDP
def test_feasible_when_k4_exceeds_the_bound(rng):
    """beta_r1 k4 + d_r > J k3 needs k4 > 9 with the other Section 6 gains; k4 = 10 works on the
    line and, over every phase, on the circle; rho1 outside (168, 208) fails ((35) per axis)."""
    gains = {"k4": 10.0}
    line = C.family(C.Case("paper", "state", "line"), gains=gains)
    ans = C.solve(line)
    assert ans.t > 0
    npv, mpv = C.lambda_max(line, ans.rho)
    assert npv <= -ans.t * (1 - 1e-6) and mpv <= -ans.t * (1 - 1e-6)
    bad = ans.rho.copy()
    bad[0] = 100.0
    assert _lambda_max_grid(line, bad) > 0
    circle = C.family(C.Case("paper", "state", "circle"), gains=gains, n_phases=32)
    ans_c = C.solve(circle)
    assert ans_c.t > 0
    g_s, g_all, h = C.every_phase(circle, ans_c.rho, 256)
    assert 0 < g_all <= g_s
    # the bound between phases, checked at phases off the grid
    P = C.weight_matrix(circle, ans_c.rho)
    W = np.diag(1 / np.sqrt(np.diag(P)))
    case = C.Case("paper", "state", "circle")
    for phi in rng.uniform(0, 2 * np.pi, 40):
        S = W @ C.hessian_at(case, ans_c.rho, phi, gains=gains) @ W
        assert np.linalg.eigvalsh(S).max() <= -g_all


@pytest.mark.parametrize("n", [8, 16])
def test_phase_bound_covers_the_phases_between_samples(n, rng):
    """On a coarse grid the bound between phases must still cover the largest eigenvalue at
    phases off the grid (a bound that only restated the samples would not)."""
    case = C.Case("paper", "state", "circle")
    fam = C.family(case, n_phases=4)
    rho = np.array([150.0, 900.0, 7.0])
    g_s, g_all, h = C.every_phase(fam, rho, n)
    W = np.diag(1 / np.sqrt(np.diag(C.weight_matrix(fam, rho))))
    off = [np.linalg.eigvalsh(W @ C.hessian_at(case, rho, phi) @ W).max()
           for phi in rng.uniform(0, 2 * np.pi, 60)]
    assert max(off) > -g_s          # the samples alone miss the largest eigenvalue
    assert max(off) <= -g_all       # the bound covers it


@SDP
def test_outside_the_feasible_ranges_no_rho_works(rng):
    """feasible_ranges bounds each rho_i over the feasible set: any rho with one component
    outside its range (the others anywhere in theirs) has a positive eigenvalue; the set is
    empty (None) for the preset's own k4."""
    fam = C.family(C.Case("fast", "state", "line"), gains={"k4": 80.0})
    R = C.feasible_ranges(fam)
    assert np.all(R[:, 0] > 0) and np.all(R[:, 1] > R[:, 0]) and np.all(R[:, 1] < C.RHO_CAP)
    for i in range(3):
        for factor in (0.97, 1.03):
            for _ in range(10):
                rho = rng.uniform(R[:, 0], R[:, 1])
                rho[i] = R[i, 0] * factor if factor < 1 else R[i, 1] * factor
                assert _lambda_max_grid(fam, rho) > 0, (i, rho)
    assert C.feasible_ranges(C.family(C.Case("fast", "state", "line"))) is None


@SDP
def test_cli_in_a_fresh_interpreter_without_sympy(tmp_path):
    code = ("import sys; from odin.commands import certificate as c; "
            f"rc = c.main(['--preset', 'paper', '--feedback', 'state', '--segment', 'line', "
            f"'--out', {str(tmp_path / 'c')!r}]); "
            "print('sympy' in sys.modules, rc)")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         check=True)
    assert "NO rho >= 0: exact dual certificate" in out.stdout
    assert out.stdout.strip().splitlines()[-1] == "False 0"
    # the table as a file, with the metadata every command writes
    import csv
    import json
    rows = list(csv.DictReader(open(tmp_path / "c" / "certificate.csv")))
    assert [(r["preset"], r["feedback"], r["segment"]) for r in rows] == [
        ("paper", "state", "line")]
    assert float(rows[0]["margin_t"]) < 0 and rows[0]["answer"].startswith("NO rho")
    meta = json.loads((tmp_path / "c" / "metadata.json").read_text())
    assert meta["complete"] and meta["scenario"]["solver"]["feedback"] == "state"
    assert "certificate.csv" in meta["files"] and "certificate.units.csv" in meta["files"]
    units = list(csv.DictReader(open(tmp_path / "c" / "certificate.units.csv")))
    assert [u["name"] for u in units] == list(rows[0])
    assert meta["columns"]["rho1"]["unit"] == "N/m"


@SDP
def test_cli_bad_input(capsys, tmp_path):
    assert C_cmd.main(["--preset", "paper", "--gain", "k4=-1", "--segment", "line",
                   "--out", str(tmp_path / "o")]) == 2
    assert "gains.k4 must be positive" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_cli_usage_errors_are_one_line(capsys):
    # a usage error: one line naming the option and the value, exit 2 (no argparse block)
    for argv, says in ((["--gain", "k9=1"], "--gain takes NAME=VALUE"),
                       (["--phases", "2"], "--phases must be a whole number >= 4: got 2"),
                       (["--feedback", "both"], "'both' is no longer accepted"),
                       (["--no-such-option"], "unrecognized argument '--no-such-option'")):
        assert C_cmd.main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("error: "), err
        assert says in err and "usage:" not in err, err


def test_cli_refuses_too_many_phases_at_once(capsys, tmp_path):
    """--phases 10^8 ran until killed; now refused before any work (exit 2) with its estimate:
    165 kB a phase x 1e8 + 250 MB = 16.5 TB, 25 ms a phase x 1e8 = 2.5e6 s (694 h)."""
    import time
    t0 = time.monotonic()
    assert C_cmd.main(["--phases", "100000000", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert time.monotonic() - t0 < 5 and err.count("\n") == 1
    assert err.startswith("error: --phases 100,000,000 exceeds the cap of 10,000: ")
    assert "about 16.5 TB of memory" in err and "about 2.5e+06 s (694 h" in err
    assert not (tmp_path / "o").exists()
    assert C_cmd.main(["--phases", "10001"]) == 2
    assert "about 1.9 GB of memory" in capsys.readouterr().err


@pytest.mark.filterwarnings("default::odin.params.LoadOutsideBoundsWarning")
def test_cli_refuses_a_load_outside_its_bounds(capsys, tmp_path):
    """H is taken with the estimates at the true loads, which no estimator state gives when a
    load lies outside its bounds: exit 2 naming it (it was an internal error on NaN data)."""
    f = tmp_path / "o8b.toml"
    f.write_text("[loads]\ntau_Eu=400\n")
    assert C_cmd.main(["--scenario", str(f), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "internal error" not in err and "NaN" not in err
    assert ("error: H(rho, phi) at the reference with tau~ = 0 is not defined: loads.tau_Eu = "
            "400 lies outside its bounds [93.75, 281.25]") in err


def test_a_case_reads_briefly_in_messages():
    s = params.paper()
    assert str(C.Case(s, "state", "circle")) == "the scenario, state feedback, circle"
    assert str(C.Case("fast", "output", "line")) == "fast, output feedback, line"
