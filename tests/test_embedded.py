"""The controller step and the guidance step on Cortex-M under QEMU (embedded/run.py, `make
embedded`): outputs against the host, the float builds' strict flags, the instruction budgets,
the measurement method itself, and that a hung guest cannot hang the suite, skipped when the
cross toolchain or QEMU is absent (.ci/run installs them); and the float controller on the
shipped survey mission in the host closed loop of embedded/drift.py (a host compiler only)."""
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "embedded"))
import run as emb  # noqa: E402

try:
    GCC, QEMU, HOST = emb.tools()
    MISSING = None
except emb.ToolMissing as e:
    MISSING = str(e)
toolchain = pytest.mark.skipif(MISSING is not None,
                               reason=f"embedded toolchain: {MISSING}")


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    return emb.measure(tmp_path_factory.mktemp("embedded"))


@toolchain
def test_double_on_cortex_m7_matches_host(results):
    """Double on the Cortex-M7's double-precision FPU: within 1e-12 relative of the host on
    every output (IEEE double both; only the libm differs, newlib against the host's)."""
    r = results["m7-double"]
    assert r["tau_rel"] <= 1e-12 and r["worst_rel"] <= 1e-12, r


@toolchain
@pytest.mark.parametrize("target", ["m4f-float", "m7-float"])
def test_float_matches_host_double_on_tau(results, target):
    """The float build within 1e-4 relative of the host double build on tau, and not the double
    build in disguise (it does differ)."""
    r = results[target]
    assert 0 < r["tau_rel"] <= 1e-4, r


@toolchain
def test_float_build_passes_strict_flags_with_double_promotion_an_error(tmp_path):
    """The float controller for the Cortex-M4F (single-precision FPU) compiles with -Werror
    -Wdouble-promotion silently, and the object calls no double libm function; the naive float
    build (double source, -Dcasadi_real=float) is rejected by the same flags."""
    arch = ["-mthumb", "-mcpu=cortex-m4", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard", "-O2"]
    src = emb.GEN / "odin_controller_tanh_float.c"
    obj = tmp_path / "f.o"
    proc = subprocess.run([GCC, *arch, *emb.STRICT, *emb.FLOAT_STRICT, "-c", str(src), "-o",
                           str(obj)], capture_output=True, text=True)
    assert proc.returncode == 0 and not proc.stderr, proc.stderr
    nm = subprocess.run([GCC.replace("gcc", "nm"), "-u", str(obj)], capture_output=True,
                        text=True, check=True).stdout.split()
    double_libm = {"sin", "cos", "tanh", "atan", "sqrt", "exp", "pow"}
    assert "tanhf" in nm and not double_libm & set(nm), nm
    proc = subprocess.run([GCC, *arch, *emb.STRICT, *emb.FLOAT_STRICT, "-Dcasadi_real=float",
                           "-fsyntax-only", str(emb.GEN / "odin_controller_tanh.c")],
                          capture_output=True, text=True)
    assert proc.returncode != 0 and "double-promotion" in proc.stderr


@toolchain
@pytest.mark.parametrize("target", list(emb.TARGETS))
def test_instructions_per_step_under_budget(results, target):
    """A regression guard against embedded/budget.json, not a timing test."""
    r = results[target]
    assert 1000 < r["instructions_max"] <= r["budget"], r


@toolchain
def test_icount_calibration_is_what_the_method_says(results):
    """With -icount shift=7 a guest instruction takes 2^7 = 128 ns of virtual time and SysTick
    runs at the MPS2 boards' 25 MHz processor clock (40 ns a tick), so one tick is 40/128 =
    0.3125 instructions: the calibration loop must find that (1 %), on both boards."""
    for name in emb.TARGETS:
        assert abs(results[name]["instructions_per_tick"] - 40 / 128) < 0.01 * 40 / 128


@toolchain
def test_stack_and_sizes_are_measured(results):
    """The painted stack shows a use within the window (0 or the whole 4 KiB window would mean
    the measurement failed), the controller's code is kept by the linker and it has no static
    data (reentrant, as on the host)."""
    for name in emb.TARGETS:
        r = results[name]
        assert 64 < r["stack"] < 4096 and 2000 < r["text"] and r["data"] == r["bss"] == 0, r


@toolchain
def test_table_and_check(results):
    text = emb.table(results)
    assert all(f"| {n} (" in text for n in emb.TARGETS)
    guidance = text[text.index("Guidance step"):]
    assert all(f"| {n} (" in guidance for n in emb.GUIDANCE_TARGETS)
    assert emb.failures(results) == []


@toolchain
def test_check_fails_on_a_guidance_budget_tolerance_or_leg(results):
    """--check can fail on the guidance rows: a budget below the count, a float error above
    its tolerance, a differing leg each give a line naming the target."""
    import copy
    bad = copy.deepcopy(results)
    g = bad["guidance"]
    g["m4f-float"]["budget"] = g["m4f-float"]["instructions_max"] - 1
    g["m7-float"]["tau_rd_rel"] = 2e-4
    g["m7-double"]["same_legs"] = False
    lines = emb.failures(bad)
    assert len(lines) == 3 and all(line.startswith("guidance ") for line in lines), lines
    assert "m4f-float" in lines[0] and "m7-double" in lines[1] and "m7-float" in lines[2], lines


@toolchain
def test_hung_guest_is_stopped_by_the_timeout(tmp_path):
    """A guest that never exits: the QEMU run ends at its timeout with a message, not a hang."""
    src = tmp_path / "hang.c"
    src.write_text("int main(void) { for (;;) {} }\n")
    elf = tmp_path / "hang.elf"
    subprocess.run([GCC, "-mthumb", "-mcpu=cortex-m4", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16",
                    "-O2", "--specs=rdimon.specs", "-nostartfiles", "-Wl,--gc-sections", "-T",
                    str(emb.HERE / "mps2.ld"),
                    str(emb.HERE / "startup.c"), str(src), "-o", str(elf)], check=True)
    with pytest.raises(RuntimeError, match="did not finish within 2 s"):
        emb._run([QEMU, "-M", "mps2-an386", "-cpu", "cortex-m4", "-nographic", "-monitor",
                  "none", "-serial", "none", "-semihosting-config", "enable=on,target=native",
                  "-kernel", str(elf)], timeout=2)


# --- the guidance step (odin/csrc/guidance.c) on the same boards --------------------------

@toolchain
@pytest.mark.parametrize("target", ["m4f-double", "m7-double"])
def test_guidance_double_on_target_matches_host(results, target):
    """Double guidance (hardware double on the M7, software double on the M4F): within 1e-12 of
    the host double build on tau_rd and the tau_ud command, the same leg at every sample."""
    r = results["guidance"][target]
    assert r["tau_rd_rel"] <= 1e-12 and r["cmd_rel"] <= 1e-12 and r["same_legs"], r


@toolchain
@pytest.mark.parametrize("target", ["m4f-float", "m7-float"])
def test_guidance_float_matches_host_double(results, target):
    """The float guidance within 1e-4 relative of the host double build on tau_rd (and it is
    float: it does differ), the same leg at every sample of the scripted transit."""
    r = results["guidance"][target]
    assert 0 < r["tau_rd_rel"] <= 1e-4 and r["cmd_rel"] <= 1e-6 and r["same_legs"], r


@toolchain
def test_float_guidance_far_from_the_origin(results):
    """10 km out float spaces positions 1/1024 m apart: y_e off by up to ~1 mm, the LOS angle
    by 1e-3 / Delta (14.7 m) = 7e-5 rad, tau_rd by k_psi (18.75) x 7e-5 = 1.3e-3 N m, 8e-5 of
    tau_rd^max (15.96): the host float build with the script shifted by 10 km stays within
    1e-4 of the host double build, the same legs, and it is worse than at the origin."""
    g = results["guidance"]
    far, near = g["host-float-10km"], g["host-float"]
    assert near["tau_rd_rel"] < far["tau_rd_rel"] <= 1e-4 and far["same_legs"], (far, near)


@toolchain
def test_guidance_host_build_agrees_with_the_python_guidance(results):
    """The reference the targets are compared with is right: the host double build of
    guidance.c, fed the script, gives the leg, tau_ud command and tau_rd of a fresh run of the
    Python guidance (odin.mission, engine 'python') at the scripted samples to 1e-9, and the
    script visits every leg and the loiter."""
    import guidance_script
    _, p = guidance_script.plan()
    ks, expected = guidance_script.samples(p)
    rows = np.asarray(results["guidance"]["host-double-rows"])
    assert rows.shape == expected.shape
    assert np.array_equal(rows[:, 0], expected[:, 0])
    assert set(rows[:, 0]) == set(range(len(p.waypoints)))
    assert np.abs(rows[:, 1:] - expected[:, 1:]).max() <= 1e-9 * np.abs(expected[:, 1:]).max()


@toolchain
def test_float_guidance_passes_strict_flags_and_calls_float_libm_only(tmp_path):
    """guidance.c with -DODIN_GUIDANCE_FLOAT for the Cortex-M4F compiles with -Werror
    -Wdouble-promotion -Wconversion silently and its object calls only float libm functions;
    with float states but the double libm functions (its GF macro made the identity: the naive
    float build) the same flags reject it, i.e. the check can fail."""
    arch = ["-mthumb", "-mcpu=cortex-m4", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard", "-O2"]
    obj = tmp_path / "g.o"
    proc = subprocess.run([GCC, *arch, *emb.STRICT, *emb.FLOAT_STRICT, "-Wconversion",
                           "-DODIN_GUIDANCE_FLOAT", "-c", str(emb.GSRC), "-o", str(obj)],
                          capture_output=True, text=True)
    assert proc.returncode == 0 and not proc.stderr, proc.stderr
    nm = set(subprocess.run([GCC.replace("gcc", "nm"), "-u", str(obj)], capture_output=True,
                            text=True, check=True).stdout.split()) - {"U"}
    assert {"tanhf", "atan2f", "sinf", "cosf"} <= nm
    assert {"tanh", "atan2", "sin", "cos", "atan", "sqrt", "fmod"}.isdisjoint(nm), nm
    assert not any(n.startswith("__aeabi_d") for n in nm), nm   # no software double
    naive = emb.GSRC.read_text().replace("#define GF(fn) fn##f", "#define GF(fn) fn")
    assert naive != emb.GSRC.read_text()
    src = tmp_path / "naive.c"
    src.write_text(naive)
    proc = subprocess.run([GCC, *arch, *emb.STRICT, *emb.FLOAT_STRICT, "-DODIN_GUIDANCE_FLOAT",
                           "-c", str(src), "-o", str(tmp_path / "n.o")], capture_output=True,
                          text=True)
    assert proc.returncode != 0 and "double-promotion" in proc.stderr


@toolchain
@pytest.mark.parametrize("target", list(emb.GUIDANCE_TARGETS))
def test_guidance_instructions_under_budget_and_measured(results, target):
    """The budget guard of embedded/budget.json; the stack and the code are measured (within
    the painted window, kept by the linker), no static data."""
    r = results["guidance"][target]
    assert 100 < r["instructions_max"] <= r["budget"], r
    assert 16 < r["stack"] < 4096 and 200 < r["text"] and r["data"] == r["bss"] == 0, r


@toolchain
def test_double_guidance_costs_the_m4f_software_double(results):
    """On the M4F's single-precision FPU the double guidance runs in software: it takes many
    times the float build's instructions (the reason the float build exists); on the M7 the
    two cost about the same."""
    g = results["guidance"]
    assert g["m4f-double"]["instructions_median"] > 5 * g["m4f-float"]["instructions_median"]
    assert g["m7-double"]["instructions_median"] < 2 * g["m7-float"]["instructions_median"]


# --- the long mission in float (embedded/drift.py; a host C compiler only) -----------------

HOST_CC = shutil.which("cc") or shutil.which("gcc")


@pytest.mark.skipif(HOST_CC is None, reason="no host C compiler (cc or gcc)")
def test_float_controller_flies_the_survey_mission_without_drift(tmp_path):
    """The shipped survey (scenarios/survey.toml: the lawnmower's 11 legs in 336 s, then the
    loiter; 6 min) in the host closed loop of embedded/drift.py: the double controller's
    reference is the mission plan's (the guidance's RK4 of (9) against the generated step's, both
    with 10 sub-steps: 1e-9 m); the float build's reference stays within 1 mm of the double
    build's (float's 24 bits give about 1e-7 of the 1.35 km flown: measured 0.19 mm) and the
    tracking error changes by under 1 mm; the naive float build (every state in float) drifts at
    least 100 times as far (measured 0.22 m)."""
    import argparse

    import drift
    a = argparse.Namespace(scenario=str(ROOT / "scenarios" / "survey.toml"), straight=False,
                           commands=None, extend=False, hours=0.1, ts=None, substeps=None,
                           plant_steps=2, every=1.0)
    text, _, plan = drift.reference_input(a)
    assert (a.ts, a.substeps) == (0.01, 10)        # the scenario's sampled controller
    runs = {n: drift.run(e, text) for n, e in drift.build(HOST_CC, tmp_path).items()}
    dev, upto = drift.plan_check(runs["double"], plan, a.ts)
    assert dev < 1e-9 and upto >= 336, (dev, upto)
    res = drift.compare(runs, a.ts)
    ref = "reference drift |p_d - p_d,double| (m)"
    f, n = res["float"], res["naive float"]
    assert 0 < f[ref][0] < 1e-3 and f["tracking error difference (m)"][0] < 1e-3, f
    assert n[ref][0] > 100 * f[ref][0], (n, f)
