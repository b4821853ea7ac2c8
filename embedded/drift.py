"""Long-mission accuracy of the float controller: a host closed loop (embedded/closed_loop.c,
the plant (7) in double) run with the double step, the float build and, with --naive, the naive
float build (every state in float: the double source compiled with -Dcasadi_real=float),
compared with the double run.

Reported for each float build against the double build, over the run and at its end: the
reference drift |p_d - p_d,double| (the reference model integrated by the controller), the
heading reference drift |psi_d - psi_d,double|, the vehicle path difference |p - p_double|,
and the tracking error |p - p_d| of each run (its largest value after the first minute).

The reference is any the scenario format expresses (tau_ud and tau_rd schedules, eta_d0):
--scenario FILE.toml (default: the fast preset, whose reference turns on a circle from 12 s),
--straight (tau_rd = 0 throughout: a straight line, positions growing to kilometres), or
--commands FILE.csv with rows "t, tau_ud_cmd, omega_ud, tau_rd" (piecewise constant, from t
on; a mission's command schedule) replacing the scenario's.
A scenario with a [mission] (scenarios/survey.toml) is flown as `odin sim` flies it: the
guidance of odin.mission, evaluated at every controller sample (T_g = --ts), gives the tau_ud
and tau_rd schedules (odin.mission.apply), and the double run's reference is checked against
the plan's. After the last waypoint the loiter goes on to the end of the run; --extend instead
lengthens the lines of a lawnmower pattern (its spacing, width and every other setting kept)
until the reference reaches the last waypoint no earlier than --hours (and its legs' deadline
factor to 2, within the guidance's sample limit): the shipped survey's
6 lines of 200 m last 336 s, and repeating its box would take 12 waypoints a pass, 120 for an
hour, more than the guidance's 64. The closed loop has no sensor noise and no thrust limits:
it compares arithmetic, not robustness.
Run: python embedded/drift.py [--hours 1] [--ts 0.01] [--substeps 2] [--plant-steps 2] ...
(--ts and --substeps default to the scenario's sampled controller when it has one)
"""
import argparse
import math
import pathlib
import shutil
import subprocess
import sys
import tempfile

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent
GEN = ROOT / "generated"
BUILDS = {"double": ([], "odin_controller_tanh.c"),
          "float": (["-DODIN_FLOAT"], "odin_controller_tanh_float.c"),
          "naive float": (["-Dcasadi_real=float"], "odin_controller_tanh.c")}
TIMEOUT = 600   # s per closed-loop run (one hour of mission takes about a second)
LATE = 60.0     # s: the tracking error is compared after the first minute
# the command of every period is evaluated in memory (32 bytes each): 27.8 h at Ts = 10 ms
MAX_PERIODS = 10_000_000


def build(cc, out, naive=True):
    """The closed-loop executables (double, float and, with ``naive``, the naive float build);
    the plant always in double."""
    plant = []
    for src in (HERE / "plant_period.c", GEN / "odin_plant.c"):
        obj = out / (src.stem + ".o")
        subprocess.run([cc, "-std=c99", "-O2", f"-I{GEN}", f"-I{HERE}", "-c", str(src), "-o",
                        str(obj)], check=True)
        plant.append(str(obj))
    exes = {}
    for name, (defs, src) in BUILDS.items():
        if name == "naive float" and not naive:
            continue
        exe = out / ("closed_loop_" + name.replace(" ", "_"))
        subprocess.run([cc, "-std=c99", "-O2", *defs, f"-I{GEN}", f"-I{GEN / 'tanh'}",
                        f"-I{HERE}", str(HERE / "closed_loop.c"), str(GEN / "tanh" / src),
                        *plant, "-lm", "-o", str(exe)], check=True)
        exes[name] = exe
    return exes


def lawnmower_extended(path, base, m, hours):
    """The [mission] of ``path``, a lawnmower pattern, with its lines lengthened until the
    reference reaches the last waypoint no earlier than ``hours``: (mission, line length m)."""
    import tomllib

    from odin import mission
    with open(path, "rb") as fh:
        table = dict(tomllib.load(fh)["mission"])
    pattern = dict(table.get("pattern") or {})
    if pattern.get("type") != "lawnmower":
        raise mission.MissionError(f"--extend: {path} [mission] is not a lawnmower pattern "
                                   f"(pattern type {pattern.get('type')!r})")
    length = float(pattern.get("length", 200.0))
    target = hours * 3600.0
    # the legs' deadlines (leg_deadline_factor x the leg's time, default 3) bound the guidance
    # samples to odin.params.MAX_SAMPLES: 2 x keeps an hour's lines within it at T_g = 10 ms
    # (a leg is flown in about 1 x its time; the factor only sets when a stuck leg is refused)
    table["leg_deadline_factor"] = min(float(table.get("leg_deadline_factor", 3.0)), 2.0)
    m = mission.from_table(table, f"{path}: [mission]")
    for _ in range(8):
        _, p = mission.apply(base, m)
        reach = p.t_reach[-1]
        if reach >= target:
            return m, float(pattern.get("length", 200.0)), length
        # each line is flown once: add the missing time at the leg speed, spread over the lines
        n_lines = (len(m.waypoints) + 1) // 2
        length += math.ceil((target - reach) * min(p.settings["speeds"]) / n_lines / 10.0) * 10.0
        table["pattern"] = dict(pattern, length=length)
        m = mission.from_table(table, f"{path}: [mission]")
    raise mission.MissionError(f"--extend: no line length reached {hours:g} h")


def scenario_input(args):
    """The closed loop's input text."""
    return reference_input(args)[0]


def reference_input(args):
    """The closed loop's input text, the description of the reference, and the mission plan
    (None without a mission)."""
    from odin import loader, mission, params, sampled
    t_final = args.hours * 3600.0
    m = None
    if args.scenario:
        s, m = mission.load_scenario(args.scenario)
    else:
        s = params.fast()
    ts = args.ts or (s.controller.sample_time if s.controller.sample_time else 0.01)
    sub = args.substeps or (s.controller.substeps if s.controller.sample_time else 2)
    s = s.replace(controller={"sample_time": ts, "substeps": sub})
    args.ts, args.substeps = ts, sub
    plan, what = None, "the fast preset" if not args.scenario else args.scenario
    if m is not None:
        if getattr(args, "extend", False):
            m, was, length = lawnmower_extended(args.scenario, s, m, args.hours)
            what += f" with its lines lengthened from {was:g} m to {length:g} m"
        s, plan = mission.apply(s, m)
        what += (f": {len(m.waypoints)} waypoints, the last reached at "
                 f"{plan.t_reach[-1]:.0f} s" + ("" if getattr(args, "extend", False) else
                                                 ", then the loiter to the end of the run"))
    elif getattr(args, "extend", False):
        raise mission.MissionError("--extend needs a --scenario with a [mission]")
    s = s.replace(solver={"t_final": t_final})
    if args.straight:
        s = s.replace(reference={"tau_rd_steps": ((0.0, 0.0),)})
    lib = loader.library("tanh")
    z0, order = sampled.initial_z(lib, s)
    val = dict(zip(order, z0))
    values = s.named_values()
    p = [values[n] for n in lib.names("step_of", "inputs", "p")]
    env = [values[n] for n in lib.names("plant", "inputs", "env")]
    x0 = sampled_x0(lib, s)
    n = int(math.floor(t_final / args.ts * (1 + 1e-12)))
    if args.commands:
        rows = command_rows(args.commands)
        ks = np.ceil(rows[:, 0] / args.ts - 1e-9).astype(int)
        sched = [(int(k), *r[1:4]) for k, r in zip(ks, rows)]
    else:
        t = np.arange(n + 1) * args.ts
        cmd = sampled.commands(s, t)
        change = np.flatnonzero(np.any(np.diff(cmd, axis=0) != 0, axis=1)) + 1
        sched = [(int(k), *cmd[k]) for k in np.concatenate([[0], change])]
    every = max(1, int(round(args.every / args.ts)))
    nums = [args.ts, args.substeps, args.plant_steps, n, every, *p, *env, *x0,
            *[val[k] for k in lib.names("step_of", "inputs", "xi")],
            *[val[k] for k in lib.names("step_of", "inputs", "ref")],
            *[val[k] for k in lib.names("step_of", "inputs", "pre")], len(sched)]
    text = " ".join(float(v).hex() if isinstance(v, float) else str(v) for v in nums) + "\n"
    text += "".join(f"{k} {float(a).hex()} {float(b).hex()} {float(c).hex()}\n"
                    for k, a, b, c in sched)
    return text, what, plan


def command_rows(path):
    """The rows (t, tau_ud_cmd, omega_ud, tau_rd) of a --commands CSV, checked: errors.InputError
    naming the file for one that cannot be read, a row that is not four finite numbers, or
    times that do not increase from 0 or later."""
    from odin import errors
    try:
        rows = np.atleast_2d(np.loadtxt(path, delimiter=",", comments="#", ndmin=2))
    except OSError as e:
        raise errors.InputError(f"--commands {path}: cannot be read: "
                                f"{e.strerror or e}") from None
    except ValueError as e:
        raise errors.InputError(f"--commands {path}: every row must be four numbers "
                                f"t, tau_ud_cmd, omega_ud, tau_rd (a header line starts with "
                                f"#): {e}") from None
    if rows.size == 0 or rows.shape[1] != 4:
        raise errors.InputError(f"--commands {path}: every row must be four numbers t, "
                                f"tau_ud_cmd, omega_ud, tau_rd: got "
                                f"{rows.shape[1] if rows.size else 0} columns")
    bad = np.flatnonzero(~np.isfinite(rows).all(axis=1))
    if bad.size:
        raise errors.InputError(f"--commands {path}: row {int(bad[0]) + 1} holds a value that "
                                f"is not finite: {', '.join(f'{v:g}' for v in rows[bad[0]])}")
    if rows[0, 0] < 0 or np.any(np.diff(rows[:, 0]) <= 0):
        raise errors.InputError(f"--commands {path}: the times must start at 0 or later and "
                                f"increase: got {', '.join(f'{v:g}' for v in rows[:6, 0])}")
    return rows


def sampled_x0(lib, s):
    """The plant's initial state (x, y, psi, u, v, r) of the scenario."""
    from odin import core
    x0 = core.initial_state(lib, s)
    names = lib.names("ode_of", "inputs", "x")
    val = dict(zip(names, x0))
    return [val[n] for n in lib.names("plant", "inputs", "x")]


def run(exe, text):
    proc = subprocess.run([str(exe)], input=text, capture_output=True, text=True,
                          timeout=TIMEOUT)
    if proc.returncode != 0:
        raise RuntimeError(f"{exe.name}: {proc.stderr.strip()}")
    return np.loadtxt(proc.stdout.splitlines())


def compare(runs, ts):
    """{build: {quantity: (largest over the run, at the end)}} against the double run."""
    d = runs["double"]
    t = d[:, 0] * ts
    late = t >= 60.0

    def track(r):
        return np.hypot(r[:, 1] - r[:, 4], r[:, 2] - r[:, 5])

    start = np.hypot(d[:, 4] - d[0, 4], d[:, 5] - d[0, 5])
    out = {"double": {"tracking error after 1 min (m)": (track(d)[late].max(), track(d)[-1]),
                      "distance from the start (m)": (start.max(), start[-1]),
                      "heading reference psi_d (rad)": (np.abs(d[:, 6]).max(), d[-1, 6])}}
    for name, r in runs.items():
        if name == "double":
            continue
        q = {"reference drift |p_d - p_d,double| (m)": np.hypot(r[:, 4] - d[:, 4],
                                                                r[:, 5] - d[:, 5]),
             "heading reference drift (rad)": np.abs(r[:, 6] - d[:, 6]),
             "path difference |p - p_double| (m)": np.hypot(r[:, 1] - d[:, 1], r[:, 2] - d[:, 2]),
             "tracking error difference (m)": np.abs(track(r) - track(d))}
        out[name] = {k: (v.max(), v[-1]) for k, v in q.items()}
        out[name]["tracking error after 1 min (m)"] = (track(r)[late].max(), track(r)[-1])
    return out


def plan_check(double, plan, ts):
    """Largest |p_d - p_d,plan| (m) of the double run against the mission plan's reference,
    over the samples both have: the closed loop flies the mission."""
    k = double[:, 0].astype(int)
    tp = np.round(np.asarray(plan.t) / ts).astype(int)
    common, ia, ib = np.intersect1d(k, tp, return_indices=True)
    ref = np.asarray(plan.ref)
    return float(np.hypot(double[ia, 4] - ref[ib, 0], double[ia, 5] - ref[ib, 1]).max()), \
        float(common[-1] * ts)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python embedded/drift.py",
                                 description=" ".join(__doc__.split("\n\n")[0].split()))
    ap.add_argument("--scenario", help="scenario TOML whose reference and vehicle to use "
                    "(default: the fast preset)")
    ap.add_argument("--straight", action="store_true", help="tau_rd = 0 throughout")
    ap.add_argument("--commands", help="CSV of t, tau_ud_cmd, omega_ud, tau_rd rows")
    ap.add_argument("--naive", action="store_true",
                    help="add the naive float build (every state in float), for comparison")
    ap.add_argument("--extend", action="store_true",
                    help="lengthen a lawnmower mission's lines to last --hours")
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--ts", type=float, default=None,
                    help="sample period, s (default: the scenario's, else 0.01)")
    ap.add_argument("--substeps", type=int, default=None,
                    help="RK4 sub-steps a period (default: the scenario's, else 2)")
    ap.add_argument("--plant-steps", type=int, default=2, help="plant RK4 steps per period")
    ap.add_argument("--every", type=float, default=1.0, help="output interval, s")
    a = ap.parse_args(argv)
    for name, v, ok in (("--hours", a.hours, math.isfinite(a.hours) and a.hours > 0),
                        ("--ts", a.ts, a.ts is None or (math.isfinite(a.ts) and a.ts > 0)),
                        ("--substeps", a.substeps, a.substeps is None or 1 <= a.substeps <= 256),
                        ("--plant-steps", a.plant_steps, a.plant_steps >= 1),
                        ("--every", a.every, math.isfinite(a.every)
                         and a.every >= (a.ts or 0.01))):
        if not ok:
            print(f"drift: {name} = {v} is out of range", file=sys.stderr)
            return 2
    if a.hours * 3600.0 <= LATE:
        print(f"drift: --hours = {a.hours:g} is out of range: the tracking error is compared "
              f"after the first {LATE:g} s, so the run must be longer (--hours > "
              f"{LATE / 3600.0:.4g})", file=sys.stderr)
        return 2
    periods = a.hours * 3600.0 / (a.ts or 0.01)
    if periods > MAX_PERIODS:
        print(f"drift: --hours = {a.hours:g} at --ts = {a.ts or 0.01:g} s is {periods:.3g} "
              f"controller periods, more than {MAX_PERIODS:,} (the commands of every period "
              f"are held in memory): shorten the run or raise --ts", file=sys.stderr)
        return 2
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        print("drift: no C compiler (cc or gcc) found: install one", file=sys.stderr)
        return 2
    from odin import errors
    try:
        text, what, plan = reference_input(a)
    except errors.InputError as e:
        print(f"drift: {e}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as w:
        exes = build(cc, pathlib.Path(w), a.naive)
        try:
            runs = {n: run(e, text) for n, e in exes.items()}
        except (RuntimeError, subprocess.TimeoutExpired) as e:
            print(f"drift: {e}", file=sys.stderr)
            return 1
    res = compare(runs, a.ts)
    print(f"reference: {what}; Ts = {a.ts:g} s, {a.substeps} sub-steps, {a.plant_steps} plant "
          f"RK4 steps a period")
    if plan is not None:
        dev, upto = plan_check(runs["double"], plan, a.ts)
        print(f"double run's reference against the mission plan's, to {upto:.0f} s: "
              f"{dev:.2e} m")
    print(f"| build | quantity | largest over {a.hours:g} h | at the end |")
    print("|---|---|---|---|")
    for name, q in res.items():
        for k, (mx, end) in q.items():
            print(f"| {name} | {k} | {mx:.3g} | {end:.3g} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
