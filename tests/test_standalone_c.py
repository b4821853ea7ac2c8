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


@pytest.mark.parametrize("sigma", ["tanh", "algebraic"])
def test_header_documents_manifest_elements_and_units(sigma):
    m = loader.manifest()["saturations"][sigma]["functions"]
    doc = _header_doc(GEN / sigma / f"odin_controller_{sigma}.h")
    base = f"odin_controller_{sigma}_"
    expected = {base + f"{k}_{mode}" for k in ("observer_centre", "controller", "substep",
                                                "step") for mode in ("of", "sf")}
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
