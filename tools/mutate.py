"""Mutation run: how many small, plausible mistakes in derive/, odin/ and fmi/ the test suite
catches.

For each mutation of tools/mutations.toml (an exact text replacement that must match the stated
number of times in its file), a throwaway copy of the tree is made (the files git tracks plus
untracked, not ignored ones, as they are in the working tree, so uncommitted work counts), the
mutation is applied there, `make derive` regenerates generated/ when the file is under derive/,
and the suite runs with `pytest -x -p no:cacheprovider`. The developer's tree is never changed.

Outcome of a mutant:
  killed    a test failed (the first failing test is shown)
  timeout   the suite ran past its CPU-time or wall-clock cap (killed by timeout, counted
            as killed)
  survived  every test passed: the suite does not see this mistake
  invalid   the mutation does not apply or `make derive` fails: fix the entry
  error     pytest could not run (collection or internal error, exit code 2-5)
Every child runs under a memory cap (RLIMIT_AS, --mem-gb per process), a CPU-time cap
(RLIMIT_CPU per process, --cpu-timeout) and a wall-clock timeout (--timeout), so a diverging
mutant fails its test instead of exhausting the machine.

Score = (killed + timeout) / (killed + timeout + survived).

Before the mutants the unmutated copy runs once (the baseline): it must pass, and its times set
the default caps (3 x its CPU time + 60 s, 5 x its wall time + 300 s). All copies share one
compiled-library cache (its key is a hash of the C source, so odin/ mutants reuse the
baseline's library and each derive/ mutant compiles its own).

Time: a killed mutant stops at its first failing test; a surviving one runs the whole suite
(about 90 s on an idle 2-core machine, more under load), plus about 15 s of `make derive` for
a derive/ mutant. The 41 mutations took 90 min with -j 1 on 2 cores under a load of 3-12
(far less on an idle machine).

Adding a mutation: append a [[mutation]] block to tools/mutations.toml (id, file, description,
find, replace, optional count), run `python -m pytest -q tests/test_mutations_apply.py` and
then `python tools/mutate.py --only <id>`.

Results go to --out, by default out/mutate/ (results.json and table.md, rewritten after every mutant, so an
interrupted run keeps what it measured). Exit code: 0 done, 1 the baseline failed or a mutant
is invalid/error, 2 bad input, 130 interrupted.
"""
from __future__ import annotations

import argparse
import concurrent.futures
import json
import os
import pathlib
import re
import resource
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import tomllib

ROOT = pathlib.Path(__file__).resolve().parent.parent
LIST = ROOT / "tools" / "mutations.toml"
OUT = ROOT / "out" / "mutate"
PACKAGES = ("derive/", "odin/", "fmi/")
SELF_TEST = "tests/test_mutations_apply.py"
KILLED, TIMEOUT, SURVIVED, INVALID, ERROR = "killed", "timeout", "survived", "invalid", "error"


class MutationError(ValueError):
    """A mutation entry is malformed or does not apply to the current code."""


def load(path=LIST):
    """The mutation list: a list of dicts with id, file, description, find, replace, count."""
    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    items = data.get("mutation", [])
    seen = set()
    for k, m in enumerate(items):
        where = f"{path}: mutation #{k + 1} ({m.get('id', '?')})"
        for key in ("id", "file", "description", "find", "replace"):
            if not isinstance(m.get(key), str) or not m[key]:
                raise MutationError(f"{where}: '{key}' must be a non-empty string")
        extra = set(m) - {"id", "file", "description", "find", "replace", "count"}
        if extra:
            raise MutationError(f"{where}: unknown keys {sorted(extra)}")
        m.setdefault("count", 1)
        if not (isinstance(m["count"], int) and m["count"] >= 1):
            raise MutationError(f"{where}: count must be an integer >= 1, got {m['count']!r}")
        if m["id"] in seen:
            raise MutationError(f"{where}: duplicate id {m['id']!r}")
        seen.add(m["id"])
        if not m["file"].startswith(PACKAGES):
            raise MutationError(f"{where}: file must be under {PACKAGES}, got {m['file']!r}")
        if "\n" in m["description"]:
            raise MutationError(f"{where}: the description must be one line")
        if m["find"] == m["replace"]:
            raise MutationError(f"{where}: find and replace are the same text")
    return items


def apply(text, m):
    """text with m's replacement made; MutationError unless `find` occurs exactly `count` times."""
    n = text.count(m["find"])
    if n != m["count"]:
        raise MutationError(f"mutation {m['id']}: {m['file']} contains the text {n} times, "
                            f"expected {m['count']}: {m['find']!r}")
    return text.replace(m["find"], m["replace"])


def tree_files(root=ROOT):
    """Files of the tree as the developer sees it: tracked ones that exist, plus untracked ones
    that are not ignored."""
    out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                         cwd=root, capture_output=True, check=True).stdout.decode()
    return sorted({f for f in out.split("\0") if f and (root / f).is_file()})


def make_copy(dest, files, root=ROOT):
    for f in files:
        target = dest / f
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(root / f, target)


def _limits(mem_bytes, cpu_seconds, niceness):
    def set_limits():
        os.setsid()   # own process group: a timeout ends the whole group
        if mem_bytes:   # the soft limit: a diverging mutant's Python fails with MemoryError,
            # while the headless browser of tests/test_app.py may lift its own (as in the suite)
            hard = resource.getrlimit(resource.RLIMIT_AS)[1]
            resource.setrlimit(resource.RLIMIT_AS, (mem_bytes, hard))
        if cpu_seconds:   # SIGXCPU at the soft limit, SIGKILL 5 s later
            c = int(cpu_seconds) + 1
            resource.setrlimit(resource.RLIMIT_CPU, (c, c + 5))
        if niceness:
            os.nice(niceness)
    return set_limits


_CHILDREN = set()
_LOCK = threading.Lock()


def run_limited(cmd, cwd, env, timeout, mem_bytes, niceness, cpu_seconds=0):
    """(returncode, or None past `timeout` wall seconds; output text; wall s; CPU s of the
    process and the children it waited for)."""
    t0 = time.monotonic()
    with tempfile.TemporaryFile() as log:
        proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=log, stderr=subprocess.STDOUT,
                                preexec_fn=_limits(mem_bytes, cpu_seconds, niceness))
        with _LOCK:
            _CHILDREN.add(proc)
        rc, cpu = None, float("nan")
        try:
            while True:
                pid, status, ru = os.wait4(proc.pid, os.WNOHANG)
                if pid:
                    rc = os.waitstatus_to_exitcode(status)
                    proc.returncode = rc
                    cpu = ru.ru_utime + ru.ru_stime
                    break
                if time.monotonic() - t0 > timeout:
                    _kill(proc)
                    break
                time.sleep(0.2)
        finally:
            with _LOCK:
                _CHILDREN.discard(proc)
        log.seek(0)
        text = log.read().decode(errors="replace")
    return rc, text, time.monotonic() - t0, cpu


def _kill(proc):
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()


_FAILED = re.compile(r"^(?:FAILED|ERROR) (\S+)", re.M)


def first_failure(text):
    """The first failing test named in pytest's short summary (-ra), and whether the failure
    mentions MemoryError (the memory cap stopped it)."""
    hit = _FAILED.search(text)
    name = hit.group(1) if hit else "?"
    if "MemoryError" in text or "std::bad_alloc" in text:
        name += " (memory cap)"
    return name


def run_one(m, files, work, cache, args, timeout):
    """Outcome dict of one mutant (m None: the unmutated baseline)."""
    ident = m["id"] if m else "baseline"
    res = {"id": ident, "file": m["file"] if m else "", "description":
           m["description"] if m else "the unmutated tree", "first_failure": "", "detail": "",
           "cpu_seconds": float("nan")}
    t0 = time.monotonic()
    copy = pathlib.Path(tempfile.mkdtemp(prefix=f"{ident}-", dir=work))
    try:
        make_copy(copy, files)
        env = {**os.environ, "PYTHONPATH": str(copy), "ODIN_CACHE": str(cache),
               "PYTHONDONTWRITEBYTECODE": "1"}
        env.pop("ODIN_GENERATED", None)
        if m:
            path = copy / m["file"]
            try:
                path.write_text(apply(path.read_text(), m))
            except MutationError as e:
                return {**res, "status": INVALID, "detail": str(e),
                        "seconds": time.monotonic() - t0}
        if m and m["file"].startswith("derive/"):
            rc, out, _, _ = run_limited(["make", "derive", f"PYTHON={sys.executable}"], copy,
                                        env, args.derive_timeout, args.mem, args.nice)
            if rc != 0:
                tail = "\n".join(out.strip().splitlines()[-5:])
                why = "timed out" if rc is None else f"exit {rc}"
                return {**res, "status": INVALID, "detail": f"make derive {why}: {tail}",
                        "seconds": time.monotonic() - t0}
        # the list's own check fails in every mutant by design (its text is replaced): skip it
        cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
               f"--ignore={SELF_TEST}", *args.tests]
        wall, cpu = timeout
        rc, out, _, res["cpu_seconds"] = run_limited(cmd, copy, env, wall, args.mem, args.nice,
                                                     cpu)
        if rc is None:
            status, ff = TIMEOUT, f"(past {wall:.0f} s wall)"
        elif cpu and (rc == -signal.SIGXCPU
                      or (rc == -signal.SIGKILL and res["cpu_seconds"] >= cpu)):
            status, ff = TIMEOUT, f"(past {cpu:.0f} s CPU)"
        elif rc == 0:
            status, ff = SURVIVED, ""
        elif rc == 1:
            status, ff = KILLED, first_failure(out)
        else:
            status, ff = ERROR, f"pytest exit {rc}"
            res["detail"] = "\n".join(out.strip().splitlines()[-15:])
        if args.keep_logs:
            (args.out / "logs").mkdir(parents=True, exist_ok=True)
            (args.out / "logs" / f"{ident}.log").write_text(out)
        if m is None and rc != 0:
            res["detail"] = "\n".join(out.strip().splitlines()[-30:])
        return {**res, "status": status, "first_failure": ff, "seconds": time.monotonic() - t0}
    finally:
        shutil.rmtree(copy, ignore_errors=True)


def score(results):
    n = {s: sum(r["status"] == s for r in results) for s in (KILLED, TIMEOUT, SURVIVED,
                                                            INVALID, ERROR)}
    valid = n[KILLED] + n[TIMEOUT] + n[SURVIVED]
    frac = (n[KILLED] + n[TIMEOUT]) / valid if valid else float("nan")
    text = (f"score {n[KILLED] + n[TIMEOUT]}/{valid} = {frac:.0%} "
            f"(killed {n[KILLED]}, timeout {n[TIMEOUT]}, survived {n[SURVIVED]}"
            f"; invalid {n[INVALID]}, error {n[ERROR]})")
    return n, text


def table(results):
    rows = ["| id | file | description | outcome | first failing test | s |",
            "|---|---|---|---|---|---|"]
    for r in results:
        ff = r["first_failure"].replace("|", "\\|")
        desc = r["description"].replace("|", "\\|")
        rows.append(f"| {r['id']} | {r['file']} | {desc} | {r['status']} | {ff} | "
                    f"{r['seconds']:.0f} |")
    return "\n".join(rows)


def _write(results, header, out):
    out.mkdir(parents=True, exist_ok=True)
    for name, body in (("results.json", json.dumps({"header": header, "results": results},
                                                   indent=1) + "\n"),
                       ("table.md", f"{header}\n\n{table(results)}\n\n{score(results)[1]}\n")):
        tmp = out / f".{name}.tmp"
        tmp.write_text(body)
        os.replace(tmp, out / name)


def report(paths):
    """One table from several results.json files, in the order of the mutation list."""
    by_id, headers = {}, []
    for path in paths:
        data = json.loads(pathlib.Path(path).read_text())
        headers.append(data["header"])
        by_id.update((r["id"], r) for r in data["results"])
    order = {m["id"]: k for k, m in enumerate(load())}
    results = sorted(by_id.values(), key=lambda r: order.get(r["id"], len(order)))
    missing = [i for i in order if i not in by_id]
    print("\n".join(headers) + f"\n\n{table(results)}\n\n{score(results)[1]}")
    if missing:
        print(f"not run ({len(missing)}): {','.join(missing)}")
    return 0


def build_parser():
    p = argparse.ArgumentParser(
        prog="python tools/mutate.py", description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--list", default=str(LIST), help="mutation list (default tools/mutations.toml)")
    p.add_argument("-j", "--jobs", type=int, default=1,
                   help="mutants run in parallel (default 1; each runs the whole suite)")
    p.add_argument("--only", action="append", default=[], metavar="ID",
                   help="run only these ids (repeat or comma-separate); in the order given")
    p.add_argument("--tests", default="",
                   help="pytest selection passed to every run, e.g. \"tests/test_cost.py -m "
                        "'not slow'\" (default: the whole suite)")
    p.add_argument("--timeout", type=float, default=None,
                   help="wall-clock seconds per mutant's suite (default 5 x baseline + 300)")
    p.add_argument("--cpu-timeout", type=float, default=None,
                   help="CPU seconds per process of a mutant's suite (default 3 x baseline's "
                        "+ 60): unlike wall time it does not grow when the machine is busy")
    p.add_argument("--derive-timeout", type=float, default=600.0,
                   help="seconds for `make derive` of a derive/ mutant (default 600)")
    p.add_argument("--mem-gb", type=float, default=6.0,
                   help="address-space cap of every child process, GB (default 6; 0: none)")
    p.add_argument("--nice", type=int, default=10, help="niceness of the children (default 10)")
    p.add_argument("--no-baseline", action="store_true",
                   help="skip the unmutated run (then --timeout is required)")
    p.add_argument("--out", type=pathlib.Path, default=OUT,
                   help="folder of results.json, table.md and logs (default out/mutate)")
    p.add_argument("--keep-logs", action="store_true", help="keep every pytest log in out/mutate/logs")
    p.add_argument("--report", nargs="+", type=pathlib.Path, metavar="RESULTS_JSON",
                   help="run nothing: print one table and score from the results.json of "
                        "earlier runs (a later file's entry replaces an earlier one's)")
    p.add_argument("--dry-run", action="store_true",
                   help="only check that every selected mutation applies, run nothing")
    return p


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv=None):
    args = build_parser().parse_args(argv)
    signal.signal(signal.SIGTERM, _interrupt)   # `kill PID` stops it as cleanly as Ctrl-C
    signal.signal(signal.SIGINT, signal.default_int_handler)   # also when started with &
    if args.report:
        return report(args.report)
    try:
        items = load(args.list)
    except (OSError, tomllib.TOMLDecodeError, MutationError) as e:
        print(f"mutate: {e}", file=sys.stderr)
        return 2
    if args.only:
        want = [i for o in args.only for i in o.split(",") if i]
        by_id = {m["id"]: m for m in items}
        unknown = [i for i in want if i not in by_id]
        if unknown:
            print(f"mutate: unknown ids {unknown}; known: {sorted(by_id)}", file=sys.stderr)
            return 2
        items = [by_id[i] for i in want]
    if args.jobs < 1 or (args.no_baseline and None in (args.timeout, args.cpu_timeout)):
        print("mutate: -j must be >= 1, and --no-baseline needs --timeout and --cpu-timeout",
              file=sys.stderr)
        return 2
    args.tests = shlex.split(args.tests)
    args.mem = int(args.mem_gb * 2**30) if args.mem_gb > 0 else 0
    bad = []
    for m in items:
        try:
            apply((ROOT / m["file"]).read_text(), m)
        except (OSError, MutationError) as e:
            bad.append(str(e))
    if args.dry_run or bad:
        print("\n".join(bad) or f"all {len(items)} mutations apply")
        return 1 if bad else 0

    files = tree_files()
    args.out.mkdir(parents=True, exist_ok=True)
    work = pathlib.Path(tempfile.mkdtemp(prefix="odin-mutate-"))
    cache = work / "cache"
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                          text=True).stdout.strip()
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                           capture_output=True, text=True).stdout.strip()
    header = (f"Mutation run of {head}{' plus uncommitted changes' if dirty else ''}, "
              f"tests: {' '.join(args.tests) or 'the whole suite'}, -j {args.jobs}, "
              f"started {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
    print(header, flush=True)
    results = []
    pool = None
    t_start = time.monotonic()
    try:
        timeout = (args.timeout, args.cpu_timeout)
        if not args.no_baseline:
            b = run_one(None, files, work, cache, args, (args.timeout or 3600.0, 0))
            print(f"baseline: {b['status']} in {b['seconds']:.0f} s", flush=True)
            if b["status"] != SURVIVED:
                print(f"mutate: the unmutated suite does not pass ({b['status']} "
                      f"{b['first_failure']}); fix it first.\n{b['detail']}", file=sys.stderr)
                return 1
            timeout = (args.timeout or 5 * b["seconds"] + 300,
                       args.cpu_timeout or 3 * b["cpu_seconds"] + 60)
            header += (f"; baseline {b['seconds']:.0f} s wall, {b['cpu_seconds']:.0f} s CPU")
        header += f"; caps per mutant {timeout[0]:.0f} s wall, {timeout[1]:.0f} s CPU"
        print(f"{len(items)} mutants, {header.split('; ')[-1]}", flush=True)
        pool = concurrent.futures.ThreadPoolExecutor(max_workers=args.jobs)
        futures = [pool.submit(run_one, m, files, work, cache, args, timeout) for m in items]
        order = {m["id"]: k for k, m in enumerate(items)}
        for fut in concurrent.futures.as_completed(futures):
            r = fut.result()
            results.append(r)
            results.sort(key=lambda r: order[r["id"]])
            print(f"[{len(results)}/{len(items)}] {r['id']}: {r['status']} "
                  f"{r['first_failure']} ({r['seconds']:.0f} s)"
                  + (f"\n    {r['detail']}" if r["detail"] else ""), flush=True)
            _write(results, header, args.out)
        pool.shutdown()
    except KeyboardInterrupt:
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)
        with _LOCK:
            for proc in list(_CHILDREN):
                _kill(proc)
        _write(results, header + " (interrupted)", args.out)
        print(f"\ninterrupted; {len(results)} results kept in {args.out}", file=sys.stderr)
        return 130
    finally:
        shutil.rmtree(work, ignore_errors=True)
    n, text = score(results)
    print(f"\n{table(results)}\n\n{text}\ntotal {time.monotonic() - t_start:.0f} s; "
          f"table in {args.out / 'table.md'}")
    return 1 if n[INVALID] or n[ERROR] else 0


if __name__ == "__main__":
    sys.exit(main())
