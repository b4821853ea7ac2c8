"""The controller step on Cortex-M under QEMU (embedded/run.py, `make embedded`): outputs
against the host, the float build's strict flags, the instruction budget, the measurement method
itself, and that a hung guest cannot hang the suite. Skipped when the cross toolchain or QEMU is
absent (.ci/run installs them)."""
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "embedded"))
import run as emb  # noqa: E402

try:
    GCC, QEMU, HOST = emb.tools()
    MISSING = None
except emb.ToolMissing as e:
    MISSING = str(e)
pytestmark = pytest.mark.skipif(MISSING is not None, reason=f"embedded toolchain: {MISSING}")


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    return emb.measure(tmp_path_factory.mktemp("embedded"))


def test_double_on_cortex_m7_matches_host(results):
    """Double on the Cortex-M7's double-precision FPU: within 1e-12 relative of the host on
    every output (IEEE double both; only the libm differs, newlib against the host's)."""
    r = results["m7-double"]
    assert r["tau_rel"] <= 1e-12 and r["worst_rel"] <= 1e-12, r


@pytest.mark.parametrize("target", ["m4f-float", "m7-float"])
def test_float_matches_host_double_on_tau(results, target):
    """The float build within 1e-4 relative of the host double build on tau, and not the double
    build in disguise (it does differ)."""
    r = results[target]
    assert 0 < r["tau_rel"] <= 1e-4, r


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


@pytest.mark.parametrize("target", list(emb.TARGETS))
def test_instructions_per_step_under_budget(results, target):
    """A regression guard against embedded/budget.json, not a timing test."""
    r = results[target]
    assert 1000 < r["instructions_max"] <= r["budget"], r


def test_icount_calibration_is_what_the_method_says(results):
    """With -icount shift=7 a guest instruction takes 2^7 = 128 ns of virtual time and SysTick
    runs at the MPS2 boards' 25 MHz processor clock (40 ns a tick), so one tick is 40/128 =
    0.3125 instructions: the calibration loop must find that (1 %), on both boards."""
    for name in emb.TARGETS:
        assert abs(results[name]["instructions_per_tick"] - 40 / 128) < 0.01 * 40 / 128


def test_stack_and_sizes_are_measured(results):
    """The painted stack shows a use within the window (0 or the whole 4 KiB window would mean
    the measurement failed), the controller's code is kept by the linker and it has no static
    data (reentrant, as on the host)."""
    for name in emb.TARGETS:
        r = results[name]
        assert 64 < r["stack"] < 4096 and 2000 < r["text"] and r["data"] == r["bss"] == 0, r


def test_table_and_check(results):
    text = emb.table(results)
    assert all(f"| {n} (" in text for n in emb.TARGETS)
    assert emb.failures(results) == []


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
