"""The embedded check (`make embedded`): the controller step cross-compiled for Cortex-M, run
under QEMU with semihosting on the scripted input of embedded/script.h, against the host.

Targets (QEMU machine, CPU, floating-point unit, build of the step):
  m4f-float   mps2-an386, Cortex-M4F, FPv4-SP (single precision only), float build
  m7-double   mps2-an500, Cortex-M7,  FPv5-D16 (double precision),     double build
  m7-float    mps2-an500, Cortex-M7,  FPv5-D16,                        float build
Each is compiled with arm-none-eabi-gcc -O2 -std=c99 (so no contraction into fused
multiply-adds, like the host build), the controller source with the strict flags (-Wall -Wextra
-pedantic -Werror, and -Wdouble-promotion for the float build), linked with embedded/startup.c
and embedded/mps2.ld, and run by qemu-system-arm with a timeout.

What the table reports, and how:
  accuracy: the largest difference from the host double build over the 100 steps, relative to
    the largest magnitude of that output over the run: on tau and on the worst of the 20
    outputs (tau, tau_hat, xi, ref and pre next).
  text/data/bss: the bytes of the controller's own sections that the linker keeps
    (--gc-sections; from the link map), without the driver, the startup and newlib.
  stack: the largest number of bytes below the caller's stack pointer that one step wrote
    (the stack painted with a pattern before each step and scanned after it).
  instructions per step: QEMU runs with -icount shift=7 (each guest instruction advances
    virtual time by 2^7 ns), so SysTick, clocked by the processor clock, counts instructions;
    the driver reads it before and after each step and on a loop of 2 x 100,000 instructions
    (subs, bne), which gives instructions per tick; the empty reading is subtracted. The
    median and the largest over the steps are reported.
  time per step: instructions x CPI / clock at a stated clock and CPI range (assumptions about
    a real part, not measurements: QEMU counts instructions, not cycles).
The guidance step (odin/csrc/guidance.c: odin_guidance_switch then odin_guidance_step, as
firmware and the controller FMU run it at each controller sample) is checked the same way on
the scripted transit of embedded/guidance_script.h (embedded/guidance_drive.c), float on the M4F
and the M7, double on the M7 and, for its cost, on the M4F: tau_rd and the tau_ud command
against the host double build (relative to their largest magnitude), the leg at every sample,
sizes, stack and instructions per guidance step, with the budgets of embedded/budget.json.
Run: python embedded/run.py [--out DIR] [--json FILE] [--check] [--naive]; --check exits 1
when an accuracy tolerance or an instruction budget (embedded/budget.json) is exceeded;
--naive adds a row for the naive float build on the Cortex-M4F (the double source compiled
with -Dcasadi_real=float), for comparison.
"""
import argparse
import json
import pathlib
import re
import shutil
import statistics
import struct
import subprocess
import sys

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent
GEN = ROOT / "generated" / "tanh"
STRICT = ["-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror"]
FLOAT_STRICT = ["-Wdouble-promotion"]
QEMU_TIMEOUT = 60   # s per run; a run takes well under 1 s
ICOUNT_SHIFT = 7
APT = "apt-get install -y gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm"
# tolerances against the host double build (issue 25): double 1e-12 relative, float 1e-4 on tau
TOL = {"double": {"tau": 1e-12, "worst": 1e-12}, "float": {"tau": 1e-4}}
TARGETS = {
    "m4f-float": dict(machine="mps2-an386", cpu="cortex-m4", real="float",
                      flags=["-mcpu=cortex-m4", "-mfpu=fpv4-sp-d16"], clock_mhz=168,
                      cpi=(1.0, 1.5)),
    "m7-double": dict(machine="mps2-an500", cpu="cortex-m7", real="double",
                      flags=["-mcpu=cortex-m7", "-mfpu=fpv5-d16"], clock_mhz=400,
                      cpi=(0.7, 1.2)),
    "m7-float": dict(machine="mps2-an500", cpu="cortex-m7", real="float",
                     flags=["-mcpu=cortex-m7", "-mfpu=fpv5-d16"], clock_mhz=400,
                     cpi=(0.7, 1.2)),
}
# The guidance step (odin/csrc/guidance.c: odin_guidance_switch then odin_guidance_step, what
# firmware runs at each controller sample) on the same boards: float (-DODIN_GUIDANCE_FLOAT) on
# the M4F and the M7, double on the M7, and double on the M4F (its FPU is single precision:
# every double operation and libm call in software) to show what double guidance costs there.
GSRC = ROOT / "odin" / "csrc" / "guidance.c"
GUIDANCE_TARGETS = {
    "m4f-float": TARGETS["m4f-float"],
    "m4f-double": dict(TARGETS["m4f-float"], real="double"),
    "m7-double": TARGETS["m7-double"],
    "m7-float": TARGETS["m7-float"],
}
GUIDANCE_NAMES = ["leg", "tau_ud_cmd", "tau_rd"]
# tolerances against the host double build, relative to the largest |tau_rd| (|tau_ud_cmd|)
# over the script; the leg identical on every sample
GTOL = {"double": 1e-12, "float": 1e-4}
# --naive adds the naive float build for comparison: the double source with -Dcasadi_real=float
# (every state in float, the double libm functions called), not checked against a tolerance
NAIVE = dict(machine="mps2-an386", cpu="cortex-m4", real="naive",
             flags=["-mcpu=cortex-m4", "-mfpu=fpv4-sp-d16"], clock_mhz=168, cpi=(1.0, 1.5))
# Clock and CPI: a Cortex-M4F at 168 MHz (an STM32F4-class part; single-cycle FPU operations,
# two-cycle loads, flash wait states hidden by its prefetch) and a Cortex-M7 at 400 MHz
# (dual issue, caches on; dependent floating-point chains keep it near one instruction a cycle).


class ToolMissing(RuntimeError):
    pass


def tools():
    """(cross compiler, qemu, host compiler) or ToolMissing naming what to install."""
    gcc, qemu = shutil.which("arm-none-eabi-gcc"), shutil.which("qemu-system-arm")
    host = shutil.which("cc") or shutil.which("gcc")
    missing = [n for n, t in (("arm-none-eabi-gcc", gcc), ("qemu-system-arm", qemu),
                              ("a host C compiler (cc)", host)) if t is None]
    if missing:
        raise ToolMissing(f"{', '.join(missing)} not found: install with `{APT}`")
    # newlib's semihosting library comes with libnewlib-arm-none-eabi
    probe = subprocess.run([gcc, "--specs=rdimon.specs", "-print-file-name=librdimon.a"],
                           capture_output=True, text=True)
    if not pathlib.Path(probe.stdout.strip()).is_file():
        raise ToolMissing(f"newlib for arm-none-eabi (librdimon.a) not found: install with "
                          f"`{APT}`")
    return gcc, qemu, host


def output_names():
    m = json.loads((ROOT / "generated" / "manifest.json").read_text())
    return [e for _, els in m["saturations"]["tanh"]["functions"]["step_of"]["outputs"]
            for e in els]


def _run(cmd, timeout=None, **kw):
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, **kw)
    except subprocess.TimeoutExpired as e:
        raise RuntimeError(f"{cmd[0]} did not finish within {timeout} s (a hung guest?): "
                           f"{' '.join(map(str, cmd))}") from e
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))} failed with exit status "
                           f"{proc.returncode}:\n{proc.stderr.strip()[-2000:]}")
    return proc


def parse(text):
    """{'S': array (steps x 20), 'codes', 'T': [(ticks, stack)], 'C': (n, per, loop, empty)}."""
    rows, codes, timing, cal, end = [], [], [], None, False
    for line in text.splitlines():
        f = line.split()
        if not f:
            continue
        if f[0] == "S":
            codes.append(int(f[2]))
            rows.append([struct.unpack(">d", bytes.fromhex(h))[0] for h in f[3:]])
        elif f[0] == "T":
            timing.append((int(f[2]), int(f[3])))
        elif f[0] == "C":
            cal = tuple(int(v) for v in f[1:5])
        elif f[0] == "END":
            end = True
    if not end:
        raise RuntimeError("the driver's output ends before END:\n" + text[-500:])
    return {"S": rows, "codes": codes, "T": timing, "C": cal}


def errors(rows, ref, names):
    """Largest difference relative to the largest magnitude of each output over the run:
    (on tau, worst over every output, the name of that output)."""
    rel = []
    for j, name in enumerate(names):
        scale = max(abs(r[j]) for r in ref)
        d = max(abs(a[j] - b[j]) for a, b in zip(rows, ref))
        rel.append((d / scale if scale > 0 else d, name))
    return max(rel[:2])[0], max(rel)[0], max(rel)[1]


def host_run(host, out, real):
    src = GEN / ("odin_controller_tanh_float.c" if real == "float" else "odin_controller_tanh.c")
    exe = out / f"host-{real}"
    _run([host, "-std=c99", "-O2", *(["-DODIN_FLOAT"] if real == "float" else []),
          f"-I{GEN}", f"-I{HERE}", str(HERE / "drive.c"), str(src), "-lm", "-o", str(exe)])
    return parse(_run([str(exe)], timeout=QEMU_TIMEOUT).stdout)


def _controller_sizes(map_text, obj):
    """text (code and read-only data), data, bss bytes of ``obj``'s sections in the link map."""
    text = re.sub(r"\n(\s*\.\S+)\n\s+(0x)", r"\n\1 \2", map_text)   # names on their own line
    start = text.find("Linker script and memory map")
    sizes = {"text": 0, "data": 0, "bss": 0}
    for m in re.finditer(r"^\s*(\.\S+|COMMON)\s+0x[0-9a-f]+\s+0x([0-9a-f]+)\s+(\S+)$",
                         text[start:], re.M):
        sec, size, path = m.group(1), int(m.group(2), 16), m.group(3)
        if not path.endswith(obj):
            continue
        kind = ("bss" if sec.startswith(".bss") or sec == "COMMON" else
                "data" if sec.startswith(".data") else
                "text" if sec.startswith((".text", ".rodata")) else None)
        if kind:
            sizes[kind] += size
    return sizes


def target_run(name, gcc, qemu, out):
    t = TARGETS.get(name, NAIVE)
    real = t["real"]
    arch = ["-mthumb", "-mfloat-abi=hard", *t["flags"], "-O2", "-ffunction-sections",
            "-fdata-sections"] + (["-Dcasadi_real=float"] if real == "naive" else [])
    defs = ["-DODIN_TARGET"] + (["-DODIN_FLOAT"] if real == "float" else [])
    src = GEN / ("odin_controller_tanh_float.c" if real == "float" else "odin_controller_tanh.c")
    obj = out / f"{name}-{src.stem}.o"
    # the controller with the strict flags (double promotion an error in the float build)
    proc = _run([gcc, *arch, *STRICT, *(FLOAT_STRICT if real == "float" else []), "-c",
                 str(src), "-o", str(obj)])
    if proc.stderr.strip():
        raise RuntimeError(f"{src.name} for {name} printed warnings:\n{proc.stderr}")
    elf, mp = out / f"{name}.elf", out / f"{name}.map"
    _run([gcc, *arch, "-std=c99", "-Wall", "-Wextra", *defs, f"-I{GEN}", f"-I{HERE}",
          "--specs=rdimon.specs", "-nostartfiles", "-T", str(HERE / "mps2.ld"),
          "-Wl,--gc-sections", f"-Wl,-Map={mp}", str(HERE / "startup.c"), str(HERE / "drive.c"),
          str(obj), "-lm", "-o", str(elf)])
    res = parse(_qemu(qemu, t, elf))
    res["sizes"] = _controller_sizes(mp.read_text(), obj.name)
    return res


def _qemu(qemu, t, elf):
    return _run([qemu, "-M", t["machine"], "-cpu", t["cpu"], "-nographic", "-monitor", "none",
                 "-serial", "none", "-semihosting-config", "enable=on,target=native",
                 "-icount", f"shift={ICOUNT_SHIFT},align=off,sleep=off", "-kernel", str(elf)],
                timeout=QEMU_TIMEOUT).stdout


def _instructions(r):
    """(instructions of each step, instructions per tick) from the driver's T and C lines."""
    n, per, loop, empty = r["C"]
    ipt = n * per / (loop - empty)
    return [(ticks - empty) * ipt for ticks, _ in r["T"]], ipt


def guidance_host_run(host, out, real, offset=0.0):
    """The host build of the guidance driver; ``offset`` (m) shifts the waypoints and the
    reference positions by (offset, offset)."""
    exe = out / f"host-guidance-{real}-{offset:g}"
    _run([host, "-std=c99", "-O2", *(["-DODIN_GUIDANCE_FLOAT"] if real == "float" else []),
          f"-DGSCRIPT_OFFSET={float(offset)!r}",
          f"-I{GSRC.parent}", f"-I{HERE}", str(HERE / "guidance_drive.c"), str(GSRC), "-lm",
          "-o", str(exe)])
    return parse(_run([str(exe)], timeout=QEMU_TIMEOUT).stdout)


def guidance_target_run(name, gcc, qemu, out):
    """guidance.c compiled on its own with the strict flags (-Wdouble-promotion in the float
    build), linked with embedded/guidance_drive.c, run under QEMU."""
    t = GUIDANCE_TARGETS[name]
    real = t["real"]
    arch = ["-mthumb", "-mfloat-abi=hard", *t["flags"], "-O2", "-ffunction-sections",
            "-fdata-sections"]
    defs = ["-DODIN_GUIDANCE_FLOAT"] if real == "float" else []
    obj = out / f"guidance-{name}.o"
    proc = _run([gcc, *arch, *STRICT, *(FLOAT_STRICT if real == "float" else []), *defs, "-c",
                 str(GSRC), "-o", str(obj)])
    if proc.stderr.strip():
        raise RuntimeError(f"guidance.c for {name} printed warnings:\n{proc.stderr}")
    elf, mp = out / f"guidance-{name}.elf", out / f"guidance-{name}.map"
    _run([gcc, *arch, "-std=c99", "-Wall", "-Wextra", "-DODIN_TARGET", *defs,
          f"-I{GSRC.parent}", f"-I{HERE}", "--specs=rdimon.specs", "-nostartfiles", "-T",
          str(HERE / "mps2.ld"), "-Wl,--gc-sections", f"-Wl,-Map={mp}",
          str(HERE / "startup.c"), str(HERE / "guidance_drive.c"), str(obj), "-lm", "-o",
          str(elf)])
    res = parse(_qemu(qemu, t, elf))
    res["sizes"] = _controller_sizes(mp.read_text(), obj.name)
    return res


def guidance_errors(rows, ref):
    """(tau_rd, tau_ud_cmd differences relative to their largest magnitude over the script,
    whether the leg is the same at every sample)."""
    a, b = np.asarray(rows), np.asarray(ref)
    rel = [np.abs(a[:, j] - b[:, j]).max() / np.abs(b[:, j]).max() for j in (2, 1)]
    return rel[0], rel[1], bool(np.array_equal(a[:, 0], b[:, 0]))


def measure_guidance(out, gcc, qemu, host):
    """Every guidance target and the host builds; a dict per target."""
    gd = guidance_host_run(host, out, "double")
    gf = guidance_host_run(host, out, "float")
    budget = json.loads((HERE / "budget.json").read_text())["guidance_instructions_per_step"]
    hf = guidance_errors(gf["S"], gd["S"])
    # the float build 10 km from the origin (positions rounded to float's 1 mm there)
    far = guidance_errors(guidance_host_run(host, out, "float", 1e4)["S"], gd["S"])
    results = {"host-float": dict(tau_rd_rel=hf[0], cmd_rel=hf[1], same_legs=hf[2]),
               "host-float-10km": dict(tau_rd_rel=far[0], cmd_rel=far[1], same_legs=far[2]),
               "host-double-rows": gd["S"]}
    for name, t in GUIDANCE_TARGETS.items():
        r = guidance_target_run(name, gcc, qemu, out)
        if len(r["S"]) != len(gd["S"]):
            raise RuntimeError(f"guidance {name}: {len(r['S'])} samples, the script has "
                               f"{len(gd['S'])}")
        instr, ipt = _instructions(r)
        tau_rd, cmd, legs = guidance_errors(r["S"], gd["S"])
        same = guidance_errors(r["S"], (gd if t["real"] == "double" else gf)["S"])
        med = statistics.median(instr)
        results[name] = dict(
            machine=t["machine"], cpu=t["cpu"], real=t["real"], tau_rd_rel=tau_rd,
            cmd_rel=cmd, same_legs=legs, vs_host_same_build=max(same[:2]), **r["sizes"],
            stack=max(s for _, s in r["T"]), instructions_median=med,
            instructions_max=max(instr), instructions_per_tick=ipt, budget=budget.get(name),
            clock_mhz=t["clock_mhz"], cpi=list(t["cpi"]),
            time_us=[med * c / t["clock_mhz"] for c in t["cpi"]])
    return results


def measure(out, naive=False):
    """Every target and the host builds; returns the results (a dict per target)."""
    gcc, qemu, host = tools()
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    names = output_names()
    hd = host_run(host, out, "double")
    hf = host_run(host, out, "float")
    if any(hd["codes"]) or any(hf["codes"]):
        raise RuntimeError(f"the host step returned an error: {hd['codes']} {hf['codes']}")
    budget = json.loads((HERE / "budget.json").read_text())["instructions_per_step"]
    results = {"host-float": dict(zip(("tau_rel", "worst_rel", "worst_output"),
                                      errors(hf["S"], hd["S"], names)))}
    for name, t in {**TARGETS, **({"m4f-naive": NAIVE} if naive else {})}.items():
        r = target_run(name, gcc, qemu, out)
        if any(r["codes"]) or len(r["S"]) != len(hd["S"]):
            raise RuntimeError(f"{name}: the step returned {r['codes']}")
        instr, ipt = _instructions(r)
        tau_rel, worst_rel, worst = errors(r["S"], hd["S"], names)
        same = errors(r["S"], (hd if t["real"] == "double" else hf)["S"], names)
        med = statistics.median(instr)
        results[name] = dict(
            machine=t["machine"], cpu=t["cpu"], real=t["real"], tau_rel=tau_rel,
            worst_rel=worst_rel, worst_output=worst, vs_host_same_build=same[1],
            bit_identical_to_host_same_build=same[1] == 0, **r["sizes"],
            stack=max(s for _, s in r["T"]), instructions_median=med,
            instructions_max=max(instr), instructions_per_tick=ipt,
            budget=budget.get(name), clock_mhz=t["clock_mhz"], cpi=list(t["cpi"]),
            time_us=[med * c / t["clock_mhz"] for c in t["cpi"]])
    results["guidance"] = measure_guidance(out, gcc, qemu, host)
    return results


def failures(results):
    """Every exceeded tolerance or budget, one line each."""
    bad = []
    for name, r in results.items():
        if name not in TARGETS:
            continue
        tol = TOL[r["real"]]
        if r["tau_rel"] > tol["tau"]:
            bad.append(f"{name}: tau differs from the host double build by {r['tau_rel']:.2e} "
                       f"relative, above {tol['tau']:.0e}")
        if "worst" in tol and r["worst_rel"] > tol["worst"]:
            bad.append(f"{name}: {r['worst_output']} differs from the host double build by "
                       f"{r['worst_rel']:.2e} relative, above {tol['worst']:.0e}")
        if r["instructions_max"] > r["budget"]:
            bad.append(f"{name}: {r['instructions_max']:.0f} instructions in a step, above the "
                       f"budget of {r['budget']} (embedded/budget.json)")
    for name, r in results.get("guidance", {}).items():
        if name not in GUIDANCE_TARGETS:
            continue
        tol = GTOL[r["real"]]
        for q in ("tau_rd", "cmd"):
            if r[f"{q}_rel"] > tol:
                bad.append(f"guidance {name}: {q} differs from the host double build by "
                           f"{r[f'{q}_rel']:.2e} relative, above {tol:.0e}")
        if not r["same_legs"]:
            bad.append(f"guidance {name}: the leg differs from the host double build's")
        if r["instructions_max"] > r["budget"]:
            bad.append(f"guidance {name}: {r['instructions_max']:.0f} instructions in a step, "
                       f"above the budget of {r['budget']} (embedded/budget.json)")
    return bad


def table(results):
    lines = ["| target | build | tau vs host double | worst output vs host double | "
             "text / data / bss (B) | stack (B) | instructions per step (median, max) | "
             "time per step |",
             "|---|---|---|---|---|---|---|---|"]
    for name in [n for n in (*TARGETS, "m4f-naive") if n in results]:
        r = results[name]
        lo, hi = r["time_us"]
        lines.append(
            f"| {name} ({r['machine']}) | {r['real']} | {r['tau_rel']:.1e} | "
            f"{r['worst_rel']:.1e} ({r['worst_output']}) | {r['text']} / {r['data']} / "
            f"{r['bss']} | {r['stack']} | {r['instructions_median']:.0f}, "
            f"{r['instructions_max']:.0f} | {lo:.0f}-{hi:.0f} us at {r['clock_mhz']} MHz, "
            f"CPI {r['cpi'][0]}-{r['cpi'][1]} |")
    hf = results["host-float"]
    lines.append("")
    lines.append(f"Host float build against host double: tau {hf['tau_rel']:.1e}, worst "
                 f"{hf['worst_rel']:.1e} ({hf['worst_output']}). Each target against the host "
                 "build of the same precision: " + ", ".join(
                     f"{n} {results[n]['vs_host_same_build']:.1e}" for n in TARGETS) + ".")
    g = results.get("guidance")
    if g:
        lines += ["", "Guidance step (odin_guidance_switch + odin_guidance_step):", "",
                  "| target | build | tau_rd vs host double | tau_ud_cmd vs host double | "
                  "legs | text / data / bss (B) | stack (B) | instructions per step "
                  "(median, max) | time per step |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for name in GUIDANCE_TARGETS:
            r = g[name]
            lo, hi = r["time_us"]
            lines.append(
                f"| {name} ({r['machine']}) | {r['real']} | {r['tau_rd_rel']:.1e} | "
                f"{r['cmd_rel']:.1e} | {'same' if r['same_legs'] else 'DIFFER'} | "
                f"{r['text']} / {r['data']} / {r['bss']} | {r['stack']} | "
                f"{r['instructions_median']:.0f}, {r['instructions_max']:.0f} | "
                f"{lo:.1f}-{hi:.1f} us at {r['clock_mhz']} MHz, CPI {r['cpi'][0]}-{r['cpi'][1]} |")
        hg = g["host-float"]
        h10 = g["host-float-10km"]
        lines += ["", f"Host float guidance against host double: tau_rd {hg['tau_rd_rel']:.1e}, "
                  f"tau_ud_cmd {hg['cmd_rel']:.1e}, legs "
                  f"{'same' if hg['same_legs'] else 'DIFFER'}; with the mission 10 km from the "
                  f"origin: tau_rd {h10['tau_rd_rel']:.1e}, legs "
                  f"{'same' if h10['same_legs'] else 'DIFFER'}. Each target against the host "
                  "build of the same precision: " + ", ".join(
                      f"{n} {g[n]['vs_host_same_build']:.1e}" for n in GUIDANCE_TARGETS) + "."]
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python embedded/run.py",
                                 description=" ".join(__doc__.split("\n\n")[0].split()))
    ap.add_argument("--out", default=str(ROOT / "out" / "embedded"),
                    help="build folder (default out/embedded)")
    ap.add_argument("--json", help="write the results to this file")
    ap.add_argument("--check", action="store_true",
                    help="exit 1 when a tolerance or an instruction budget is exceeded")
    ap.add_argument("--naive", action="store_true",
                    help="add the naive float build (-Dcasadi_real=float) on the Cortex-M4F, "
                         "for comparison")
    a = ap.parse_args(argv)
    from odin import errors, output
    try:       # before the builds and the runs, not after them
        output.check_writable(a.out)
        if a.json:
            output.check_file_writable(a.json, "--json")
    except errors.InputError as e:
        print(f"embedded: {e}", file=sys.stderr)
        return 2
    try:
        results = measure(a.out, a.naive)
    except ToolMissing as e:
        print(f"embedded: {e}", file=sys.stderr)
        return 2
    except RuntimeError as e:
        print(f"embedded: {e}", file=sys.stderr)
        return 1
    print(table(results))
    if a.json:
        try:
            output.write_text_atomic(a.json, json.dumps(results, indent=1) + "\n")
        except OSError as e:
            print(f"embedded: --json {a.json}: could not be written ({e.strerror or e}); the "
                  "table above is the result", file=sys.stderr)
            return 1
    bad = failures(results)
    for b in bad:
        print(f"embedded: {b}", file=sys.stderr)
    return 1 if bad and a.check else 0


if __name__ == "__main__":
    sys.exit(main())
