"""The standalone controller and plant C (generated/<sigma>/odin_controller_<sigma>.c,
generated/odin_plant.c): strict compilation, libm only, the header documents what the manifest
says, and the C example reproduces the Python sampled-data simulation."""
import pathlib
import re
import shutil
import subprocess

import numpy as np
import pytest

from odin import loader, params, sampled

ROOT = pathlib.Path(__file__).resolve().parent.parent
GEN = ROOT / "generated"
STRICT = ["-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror"]
# what the standalone objects may need from outside: libm
LIBM = {"sin", "cos", "tan", "atan", "atan2", "tanh", "sqrt", "exp", "log", "pow", "fabs",
        "sinh", "cosh", "asinh", "floor", "sinf", "cosf", "tanf", "atanf", "atan2f", "tanhf",
        "sqrtf", "expf", "logf", "powf", "fabsf", "sinhf", "coshf", "floorf"}
ATOL_C_VS_PYTHON = 1e-6
CC = shutil.which("cc") or shutil.which("gcc")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler")

SOURCES = [GEN / s / f"odin_controller_{s}.c" for s in ("tanh", "algebraic")] + \
    [GEN / "odin_plant.c"]


@pytest.mark.parametrize("real", ["double", "float"])
@pytest.mark.parametrize("src", SOURCES, ids=lambda p: p.name)
def test_compiles_strictly_and_needs_only_libm(tmp_path, src, real):
    obj = tmp_path / "x.o"
    flags = STRICT + (["-Dcasadi_real=float"] if real == "float" else [])
    proc = subprocess.run([CC, *flags, "-c", str(src), "-o", str(obj)], capture_output=True,
                          text=True)
    assert proc.returncode == 0 and not proc.stderr, proc.stderr
    nm = subprocess.run(["nm", "-u", str(obj)], capture_output=True, text=True, check=True)
    undefined = {l.split()[-1] for l in nm.stdout.splitlines() if l.strip()}
    assert undefined <= LIBM, undefined - LIBM   # no malloc, no printf, no CasADi runtime
    nm = subprocess.run(["nm", str(obj)], capture_output=True, text=True, check=True)
    writable = [l for l in nm.stdout.splitlines() if re.search(r" [bBdD] ", l)]
    assert not writable, writable   # no static mutable data: reentrant


def _header_doc(path):
    """{function: {"inputs"/"outputs": [(arg, [(element, unit)])]}} parsed from the comment."""
    doc, fn, io = {}, None, None
    for line in path.read_text().splitlines():
        m = re.match(r" \* (\w+): ", line)
        if m and not line.startswith(" *   "):
            fn = m.group(1)
            doc[fn] = {"inputs": [], "outputs": []}
            continue
        m = re.match(r" \*   (inputs|outputs):$", line)
        if m:
            io = m.group(1)
            continue
        m = re.match(r" \*     (?:arg|res)\[\d+\] (\w+) \(", line)
        if m:
            doc[fn][io].append((m.group(1), []))
            continue
        m = re.match(r" \*       \[(\d+)\] (\w+) \[([^\]]*)\]: ", line)
        if m:
            doc[fn][io][-1][1].append((m.group(2), m.group(3)))
    return doc


@pytest.mark.parametrize("build", ["", "_float"])
@pytest.mark.parametrize("sigma", ["tanh", "algebraic"])
def test_header_documents_manifest_elements_and_units(sigma, build):
    m = loader.manifest()["saturations"][sigma]["functions"]
    doc = _header_doc(GEN / sigma / f"odin_controller_{sigma}{build}.h")
    base = f"odin_controller_{sigma}{build}_"
    kinds = ("observer_centre", "controller", "substep", "step")
    expected = {base + f"{k}_{mode}" for k in kinds for mode in ("of", "sf")}
    if build:   # the float build's sub-steps by increments: the substep's inputs, z+ - z out
        inc = {base + f"increment_{mode}" for mode in ("of", "sf")}
        init = {base + f"observer_init_{mode}" for mode in ("of", "sf")}
        assert set(doc) == expected | inc | init
        for cname in init:   # observer_centre's arguments and the reference
            cen = m["observer_centre_" + cname[-2:]]
            assert [a for a, _ in doc[cname]["inputs"]] == ["meas", "xi_init", "ref", "p"]
            assert doc[cname]["outputs"] == [(a, list(zip(els, dict(cen["output_units"])[a])))
                                             for a, els in cen["outputs"]]
            del doc[cname]
        for cname in inc:
            sub = m["substep_" + cname[-2:]]
            assert doc[cname]["inputs"] == [(a, list(zip(els, dict(sub["input_units"])[a])))
                                            for a, els in sub["inputs"]]
            assert [a for a, _ in doc[cname]["outputs"]] == ["xi_inc", "ref_inc", "pre_inc"]
            del doc[cname]
    assert set(doc) == expected
    for cname, d in doc.items():
        entry = m[cname[len(base):]]
        for io in ("inputs", "outputs"):
            units = dict(entry[f"{io[:-1]}_units"])
            want = [(arg, list(zip(els, units[arg]))) for arg, els in entry[io]]
            assert d[io] == want, (cname, io)


def _example(tmp_path):
    exe = tmp_path / "step_example"
    cmd = [CC, *STRICT, f"-I{GEN}", f"-I{GEN / 'tanh'}", str(ROOT / "examples/c/step_example.c"),
           str(GEN / "tanh/odin_controller_tanh.c"), str(GEN / "odin_plant.c"), "-lm",
           "-o", str(exe)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0 and not proc.stderr, proc.stderr
    return exe


def test_c_example_matches_python_sampled_simulation(tmp_path):
    """The C example (C step loop, plant by RK4 with 50 steps per period) against odin.sampled
    (CasADi step, plant by CVODES) at Ts = 50 ms, 5 sub-steps, over 20 s through the tau_rd
    switch: every printed sample agrees to 1e-6 relative (measured 6e-9; at CVODES'
    default 1e-10 the difference is 6e-7, CVODES' own error, the plant RK4's being smaller)."""
    exe = _example(tmp_path)
    out = subprocess.run([str(exe), "0.05", "5", "50", "20", "1"], capture_output=True,
                         text=True, check=True).stdout.splitlines()
    cols = out[0].split()
    c = np.array([[float(v) for v in l.split()] for l in out[1:]])
    assert c.shape == (21, 12)
    s = params.fast(t_final=20.0, dt=1.0, rtol=1e-12, atol=1e-12).replace(controller={"sample_time": 0.05,
                                                             "substeps": 5})
    r = sampled.simulate(s)
    assert np.allclose(r.t, c[:, 0])
    py = np.column_stack([r.x[:, :6], r.diag["tau"], r.diag["tau_hat"]])
    err = np.abs(py - c[:, 1:]) / np.maximum(1.0, np.abs(py))
    assert err.max() < ATOL_C_VS_PYTHON, (cols[1 + err.max(axis=0).argmax()], err.max())
    # and it moved: the run is not a trivial fixed point
    assert np.ptp(c[:, 1]) > 50


def test_c_example_rejects_bad_period(tmp_path):
    exe = _example(tmp_path)
    proc = subprocess.run([str(exe), "0", "5"], capture_output=True, text=True)
    assert proc.returncode == 2 and "usage" in proc.stderr


# --- the step's bounds and return codes (both builds), the float build -------------------------

FLOAT_SOURCES = [GEN / s / f"odin_controller_{s}_float.c" for s in ("tanh", "algebraic")]


@pytest.mark.parametrize("src", FLOAT_SOURCES, ids=lambda p: p.name)
def test_float_build_is_float_throughout(tmp_path, src):
    """Strict with double promotion and implicit float conversion as errors, and it calls the
    float libm functions only (floor, for the heading's whole turns, is the one double call)."""
    obj = tmp_path / "x.o"
    proc = subprocess.run([CC, *STRICT, "-Wdouble-promotion", "-Wconversion", "-c", str(src),
                           "-o", str(obj)], capture_output=True, text=True)
    assert proc.returncode == 0 and not proc.stderr, proc.stderr
    nm = subprocess.run(["nm", "-u", str(obj)], capture_output=True, text=True, check=True)
    undefined = {l.split()[-1] for l in nm.stdout.splitlines() if l.strip()}
    assert undefined and all(u.endswith("f") for u in undefined - {"floor"}), undefined
    assert undefined <= LIBM, undefined - LIBM
    nm = subprocess.run(["nm", str(obj)], capture_output=True, text=True, check=True)
    assert not [l for l in nm.stdout.splitlines() if re.search(r" [bBdD] ", l)]


def test_double_source_as_float_promotes():
    """The check above can fail: the double source built with -Dcasadi_real=float (the naive
    float build) is rejected by -Wdouble-promotion."""
    proc = subprocess.run([CC, *STRICT, "-Wdouble-promotion", "-Dcasadi_real=float",
                           "-fsyntax-only", str(GEN / "tanh/odin_controller_tanh.c")],
                          capture_output=True, text=True)
    assert proc.returncode != 0 and "double-promotion" in proc.stderr


_HARNESS = r"""
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include "HEADER"
/* argv: Ts substeps [array index value]...; arrays: 0 meas 1 xi 2 ref 3 pre 4 cmd 5 p.
 * Prints the return code and whether every output kept its sentinel. */
int main(int argc, char** argv) {
  HI meas[6] = {-5, 5, 0.5, 0, 0, 0}, xi[6] = {0}, ref[6] = {0}, xi1[6], ref1[6];
  LO pre[3] = {1875, 0, 0}, cmd[3] = {1875, 1, 0}, tau[2], th[3], pre1[3];
  LO p[32] = {125, 62.5, 8, 4, 468, 30, 93.75, 281.25, 37.5, 150, 6, 18, 2, 2, 0.5, 0.5,
              600, 600, 4, 8, 5, 5, 5, 5, 5, 5, 5, 5, 5, 1, 1, 1};
  int i, code, untouched = 1;
  for (i = 3; i + 2 < argc; i += 3) {
    int a = atoi(argv[i]), k = atoi(argv[i + 1]);
    double v = strtod(argv[i + 2], 0);
    if (a == 0) meas[k] = (HI)v; else if (a == 1) xi[k] = (HI)v; else if (a == 2) ref[k] = (HI)v;
    else if (a == 3) pre[k] = (LO)v; else if (a == 4) cmd[k] = (LO)v; else p[k] = (LO)v;
  }
  for (i = 0; i < 6; ++i) { xi1[i] = 7; ref1[i] = 7; }
  for (i = 0; i < 3; ++i) { th[i] = 7; pre1[i] = 7; }
  tau[0] = tau[1] = 7;
  code = STEPFN((LO)strtod(argv[1], 0), atoi(argv[2]), meas, xi, ref, pre, cmd, p, tau, th, xi1,
              ref1, pre1);
  for (i = 0; i < 6; ++i) untouched &= xi1[i] == 7 && ref1[i] == 7;
  for (i = 0; i < 3; ++i) untouched &= th[i] == 7 && pre1[i] == 7;
  untouched &= tau[0] == 7 && tau[1] == 7;
  printf("%d %d %d\n", code, untouched, ODIN_SUBSTEPS_MAX);
  return 0;
}
"""


@pytest.fixture(scope="module", params=[("double", "of"), ("float", "of"), ("double", "sf"),
                                        ("float", "sf")], ids="-".join)
def harness(request, tmp_path_factory):
    real, mode = request.param
    d = tmp_path_factory.mktemp(f"harness_{real}_{mode}")
    base = "odin_controller_tanh" + ("_float" if real == "float" else "")
    src = _HARNESS.replace("HEADER", f"{base}.h").replace("STEPFN", f"{base}_step_{mode}")
    src = src.replace("HI ", "double ").replace("(HI)", "(double)").replace(
        "LO ", "float " if real == "float" else "double ").replace(
        "(LO)", "(float)" if real == "float" else "(double)")
    (d / "h.c").write_text(src)
    exe = d / "h"
    subprocess.run([CC, *STRICT, f"-I{GEN / 'tanh'}", str(d / "h.c"), str(GEN / "tanh" /
                    f"{base}.c"), "-lm", "-o", str(exe)], check=True)

    def call(Ts, substeps, *sets, timeout=10):
        args = [str(exe), repr(Ts), str(substeps)] + [str(v) for s in sets for v in s]
        out = subprocess.run(args, capture_output=True, text=True, check=True,
                             timeout=timeout).stdout.split()
        return int(out[0]), out[1] == "1", int(out[2])
    call.real, call.mode = real, mode
    return call


def test_step_substeps_bound_is_the_manifests(harness):
    """ODIN_SUBSTEPS_MAX is defined and is the CasADi step's N_MAX (the manifest's)."""
    n_max = loader.manifest()["saturations"]["tanh"]["substeps_max"]
    assert harness(0.01, 2)[2] == n_max == 256


@pytest.mark.parametrize("Ts, substeps", [(0.01, 0), (0.01, -3), (0.01, 257),
                                          (0.01, 2 ** 31 - 1), (0.0, 2), (-0.01, 2),
                                          ("inf", 2), ("nan", 2), (5e-324, 2)])
def test_step_rejects_bad_period_untouched(harness, Ts, substeps):
    """Code 1 (ODIN_STEP_BAD_PERIOD) and no output written; substeps = 2^31-1 returns at once
    (the timeout of the call would fail it) instead of running for hours. 5e-324 / 2 rounds to
    0 in double: no sub-step length (in float 5e-324 is 0 itself)."""
    if Ts == 5e-324 and harness.real == "float":
        Ts = 0.0
    code, untouched, _ = harness(float(Ts), substeps, timeout=5)
    assert (code, untouched) == (1, True)


def test_step_accepts_the_bounds(harness):
    """substeps = 1 and = ODIN_SUBSTEPS_MAX run and write the outputs."""
    assert harness(0.01, 1)[:2] == (0, False)
    assert harness(0.01, 256)[:2] == (0, False)


@pytest.mark.parametrize("array, n", [(0, 3), (1, 6), (2, 6), (3, 3), (4, 3), (5, 32)],
                         ids=["meas", "xi", "ref", "pre", "cmd", "p"])
@pytest.mark.parametrize("bad", ["nan", "inf", "-inf"])
def test_step_nonfinite_input_is_code_2_untouched(harness, array, n, bad):
    """The first and the last element of each input array (state feedback: meas has 6, xi 3)."""
    n = {0: 6, 1: 3}.get(array, n) if harness.mode == "sf" else n
    for k in (0, n - 1):
        assert harness(0.01, 2, (array, k, bad))[:2] == (2, True), (array, k, bad)


def test_step_nonfinite_result_is_code_3_untouched(harness):
    """Zero mass and inertia (finite inputs): the observers' 1/m and 1/J are infinite, so the
    estimates and the next states are not finite."""
    assert harness(0.01, 2, (5, 0, 0), (5, 1, 0), (5, 2, 0), (5, 3, 0))[:2] == (3, True)


def test_float_step_refuses_what_float_cannot_hold(harness):
    """Float build: a measurement 1e39 m from the reference is beyond float (code 2); the double
    build takes it (a finite, if absurd, input). 1e30 m is within both."""
    want = 2 if harness.real == "float" else 0
    assert harness(0.01, 2, (0, 0, "1e39"))[0] == want
    assert harness(0.01, 2, (0, 0, "1e30"))[0] == 0


def _ctl(lib, mode):
    return lib.function(f"controller_{mode}"), lib.function(f"ctlrhs_{mode}")


@pytest.mark.parametrize("mode", ["of", "sf"])
def test_relative_coordinates_leave_the_controller_unchanged(mode):
    """What the float step relies on (derive/standalone.py XI_SHIFT): moving the measured and the
    reference positions by d (and both headings by whole turns), with xi shifted by k1 d,
    changes no control, estimate or derivative. Checked on the double CasADi functions at
    random states, a shift of 3 km and 40 turns."""
    from derive import standalone
    lib = loader.library("tanh")
    ctl, rhs = _ctl(lib, mode)
    names = {a: lib.names(f"controller_{mode}", "inputs", a) for a in ("meas", "xi", "ref", "p")}
    s = params.fast()
    vals = s.named_values()
    p = np.array([vals[n] for n in names["p"]])
    rng = np.random.default_rng(1)
    d = np.array([2000.0, -3000.0, 2 * np.pi * 40])
    for _ in range(5):
        meas = rng.normal(size=len(names["meas"]))
        xi = rng.normal(size=len(names["xi"]))
        ref = rng.normal(size=6)
        tauref = np.array([1875.0, 10.0, -3.0, 5.0])
        tau, pre, cmd = rng.normal(size=2) * 100, np.array([1875.0, 10.0, -3.0]), \
            np.array([1875.0, 1.0, 5.0])
        meas2, ref2, xi2 = meas.copy(), ref.copy(), xi.copy()
        meas2[:3] += d
        ref2[:3] += d
        for x, (k, j) in standalone.XI_SHIFT[mode].items():
            xi2[names["xi"].index(x)] -= vals[k] * d[j]
        a = [np.array(v).ravel() for v in ctl(meas, xi, ref, tauref, p)]
        b = [np.array(v).ravel() for v in ctl(meas2, xi2, ref2, tauref, p)]
        for u, v in zip(a, b):
            assert np.allclose(u, v, rtol=1e-9, atol=1e-7), (u, v)
        a = [np.array(v).ravel() for v in rhs(meas, tau, xi, ref, pre, cmd, p)]
        b = [np.array(v).ravel() for v in rhs(meas2, tau, xi2, ref2, pre, cmd, p)]
        for u, v in zip(a, b):
            assert np.allclose(u, v, rtol=1e-9, atol=1e-7), (u, v)


@pytest.mark.parametrize("mode", ["of", "sf"])
def test_increment_is_the_substep_without_its_addition(mode):
    """The float build's increment function: z + dz equals the RK4 sub-step of derive/sampled.py
    (1e-13) at random states."""
    from derive import standalone
    lib = loader.library("tanh", "serialized")
    inc = standalone.increment(lib.function(f"ctlrhs_{mode}"), "inc")
    sub = lib.function(f"substep_{mode}")
    rng = np.random.default_rng(2)
    vals = params.fast().named_values()
    p = np.array([vals[n] for n in lib.names(f"controller_{mode}", "inputs", "p")])
    for _ in range(3):
        args = [0.005, rng.normal(size=sub.size1_in(1)), rng.normal(size=2) * 100,
                rng.normal(size=sub.size1_in(3)), rng.normal(size=6),
                np.array([1875.0, 10.0, -3.0]), np.array([1875.0, 1.0, 5.0]), p]
        nxt = [np.array(v).ravel() for v in sub(*args)]
        dz = [np.array(v).ravel() for v in inc(*args)]
        for z, zn, dd in zip(args[3:6], nxt, dz):
            assert np.allclose(z + dd, zn, rtol=1e-13, atol=1e-13)
        assert max(np.abs(dd).max() for dd in dz) > 1e-3   # it moved


def test_float_step_tracks_the_double_step_on_the_script():
    """The float build against the double build on the host, on the embedded check's scripted
    input (100 steps, Ts = 10 ms, 2 sub-steps): tau within 1e-4 relative (measured 1.6e-5)."""
    import sys
    sys.path.insert(0, str(ROOT / "embedded"))
    import run as emb
    import tempfile
    with tempfile.TemporaryDirectory() as w:
        d = emb.host_run(CC, pathlib.Path(w), "double")
        f = emb.host_run(CC, pathlib.Path(w), "float")
    assert not any(d["codes"]) and not any(f["codes"]) and len(d["S"]) == 100
    tau_rel, worst, _ = emb.errors(f["S"], d["S"], emb.output_names())
    assert 0 < tau_rel < 1e-4 and worst < 1e-2


@pytest.mark.slow
def test_float_reference_does_not_drift_on_a_long_turn():
    """Ten minutes of the fast preset's reference (a circle from 12 s: the heading reference
    reaches 320 rad) in the host closed loop: the float build's reference stays within 1 mm and
    1e-4 rad of the double build's (measured 2.3e-4 m, 2.7e-5 rad); the naive float build (every
    state in float, measured 2.1 m, 0.29 rad) drifts at least ten times as far."""
    import sys
    sys.path.insert(0, str(ROOT / "embedded"))
    import drift
    import argparse
    import tempfile
    a = argparse.Namespace(scenario=None, straight=False, commands=None, hours=1 / 6, ts=0.01,
                           substeps=2, plant_steps=2, every=10.0)
    text = drift.scenario_input(a)
    with tempfile.TemporaryDirectory() as w:
        exes = drift.build(CC, pathlib.Path(w))
        runs = {n: drift.run(e, text) for n, e in exes.items()}
    res = drift.compare(runs, a.ts)
    ref_f = res["float"]["reference drift |p_d - p_d,double| (m)"][0]
    psi_f = res["float"]["heading reference drift (rad)"][0]
    assert ref_f < 1e-3 and psi_f < 1e-4, (ref_f, psi_f)
    assert res["naive float"]["reference drift |p_d - p_d,double| (m)"][0] > 10 * ref_f
    assert res["naive float"]["heading reference drift (rad)"][0] > 10 * psi_f


_INIT = r"""
#include <stdio.h>
#include <stdlib.h>
#include "odin_controller_tanh_float.h"
/* argv: meas[3] ref[6] p[32]; prints the code and xi (xi_init 0) */
int main(int argc, char** argv) {
  double meas[3], ref[6], xi0[6] = {0, 0, 0, 0, 0, 0}, xi[6];
  float p[32];
  int i, code;
  if (argc != 42) return 2;
  for (i = 0; i < 3; ++i) meas[i] = strtod(argv[1 + i], 0);
  for (i = 0; i < 6; ++i) ref[i] = strtod(argv[4 + i], 0);
  for (i = 0; i < 32; ++i) p[i] = (float)strtod(argv[10 + i], 0);
  code = odin_controller_tanh_float_observer_init_of(meas, xi0, ref, p, xi);
  printf("%d", code);
  for (i = 0; i < 6; ++i) printf(" %.17g", xi[i]);
  printf("\n");
  return 0;
}
"""


def test_float_observer_init_starts_at_the_centre_far_from_the_origin(tmp_path):
    """The float build's observer_init for a vehicle 5-10 km from the origin with a heading of
    30 turns (5 random cases): the double controller at the xi it returns puts every estimate at
    the centre of its bounds (what observer_centre means) to 1e-3 N (measured 1.9e-5 N);
    observer_centre run in float on the absolute measurement, xi kept in float, misses by more
    than 0.01 N (measured 0.23 N: 24 bits of k1El x = 5e4)."""
    (tmp_path / "i.c").write_text(_INIT)
    exe = tmp_path / "i"
    subprocess.run([CC, *STRICT, f"-I{GEN / 'tanh'}", str(tmp_path / "i.c"),
                    str(GEN / "tanh/odin_controller_tanh_float.c"), "-lm", "-o", str(exe)],
                   check=True)
    lib = loader.library("tanh")
    vals = params.fast().named_values()
    p = np.array([vals[n] for n in lib.names("controller_of", "inputs", "p")])
    p32 = p.astype(np.float32).astype(float)   # what the float build sees
    ctl = lib.function("controller_of")
    centre_f = lib.function("observer_centre_of")
    centre = np.array([(vals[f"tau_E{a}_min"] + vals[f"tau_E{a}_max"]) / 2 for a in "uvr"])
    rng = np.random.default_rng(3)
    worst, worst_naive = 0.0, 0.0
    for _ in range(5):
        ref = np.array([*rng.uniform(5000, 10000, 2) * rng.choice([-1, 1], 2),
                        2 * np.pi * 30 + rng.uniform(-3, 3), 4.0, 0.0, 0.5])
        meas = ref[:3] + rng.normal(size=3)
        out = subprocess.run([str(exe), *(repr(float(v)) for v in (*meas, *ref, *p32))],
                             capture_output=True, text=True, check=True).stdout.split()
        assert out[0] == "0"
        xi = np.array([float(v) for v in out[1:]])
        tau_hat = np.array(ctl(meas, xi, ref, [1875.0, 0, 0, 0], p32)[2]).ravel()
        worst = max(worst, np.abs(tau_hat - centre).max())
        # the naive float build: observer_centre on the float measurement, xi stored in float
        naive = np.array(centre_f(meas.astype(np.float32), np.zeros(6), p32)).ravel()
        naive = naive.astype(np.float32).astype(float)
        tau_naive = np.array(ctl(meas, naive, ref, [1875.0, 0, 0, 0], p32)[2]).ravel()
        worst_naive = max(worst_naive, np.abs(tau_naive - centre).max())
    assert worst < 1e-3 and worst_naive > 1e-2, (worst, worst_naive)


@pytest.mark.parametrize("first, second", [
    ("tanh/odin_controller_tanh.h", "tanh/odin_controller_tanh_float.h"),
    ("tanh/odin_controller_tanh_float.h", "odin_plant.h"),
    ("algebraic/odin_controller_algebraic_float.h", "tanh/odin_controller_tanh.h")])
def test_headers_of_both_builds_in_one_unit_are_refused(tmp_path, first, second):
    """Each header defines casadi_real only where it is not defined yet: the double header and
    then the float one compiled with no warning, and the float observer_centre called through
    double prototypes returned -1e-314 for 25 m. Now the second header stops the compiler."""
    src = tmp_path / "both.c"
    src.write_text(f'#include "{first}"\n#include "{second}"\nint main(void) {{ return 0; }}\n')
    proc = subprocess.run([CC, *STRICT, f"-I{GEN}", "-c", str(src), "-o", str(tmp_path / "o")],
                          capture_output=True, text=True)
    assert proc.returncode != 0
    assert "a header of odin's" in proc.stderr and "build is already included" in proc.stderr
    ok = tmp_path / "one.c"     # one build with the plant (both double) is fine
    ok.write_text('#include "tanh/odin_controller_tanh.h"\n#include "odin_plant.h"\n'
                  "int main(void) { return 0; }\n")
    proc = subprocess.run([CC, *STRICT, f"-I{GEN}", "-c", str(ok), "-o", str(tmp_path / "o")],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
