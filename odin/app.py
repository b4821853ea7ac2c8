"""odin app: a design page in the browser. Tune the gains, the sample time and the
departures, and watch the closed loop respond as you drag.

Starts a Bokeh server on 127.0.0.1 (a free port unless --port), prints the address and serves
until Ctrl-C. Every change re-simulates the run (the same code as `odin sim`, a mission of
odin.mission included) and redraws the path (with the mission's waypoints), the tracking errors, the controls with their limits, the estimates inside their bounds
(8), V_Sigma and W, and the gains check of `odin gains check`. Scenario files are read from,
and exports (scenario TOML, figure PNG) written to, one folder: --out (default out/app).
Needs the extra `app` (pip install -e '.[app]'). See docs/app.md.
"""
from __future__ import annotations

import concurrent.futures
import copy
import dataclasses
import functools
import html
import io
import ipaddress
import json
import logging
import math
import os
import pathlib
import re
import signal
import sys
import threading
import time
import tomllib
import warnings

import numpy as np

from . import cli, core, errors, loader, mission, params, sampled, scenario as scenario_mod

DEFAULT_HOST = "127.0.0.1"
# The page re-simulates on every change: it refuses runs that would keep the server busy for
# long (odin sim has no such cap). A 60-s run at the default dt has 1201 output samples.
MAX_OUTPUT_SAMPLES = 20_001
MAX_CONTROLLER_SAMPLES = 60_001
CHECK_DELAY = 0.3
CHECK_WAITING = "gains check: runs once the settings rest"
STRIP_WAITING = "robustness strip: runs after the gains check"
MAX_TEXT = 64                        # characters of a text field; a number needs far fewer
MAX_MESSAGE_BYTES = 1 << 20          # websocket messages from the browser: a change is < 1 kB
NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")   # an export's or a file's stem

# gain sliders: (start, end, step); a loaded value outside is added to the slider's range
GAIN_RANGES = {
    "beta_u1": (1.0, 10.0, 0.1), "beta_r1": (1.0, 10.0, 0.1),
    "k11": (0.05, 5.0, 0.05), "k12": (0.05, 5.0, 0.05),
    "k21": (0.0, 2000.0, 1.0), "k22": (0.0, 2000.0, 1.0),
    "k3": (0.1, 20.0, 0.1), "k4": (0.5, 50.0, 0.5),
}
OBSERVER_RANGE = (0.5, 50.0, 0.5)
TS_RANGE = (0.001, 0.5, 0.001)      # controller sample time, s
DEFAULT_TS = 0.01                   # the slider's value while the loop is continuous
SUBSTEPS_RANGE = (1, 20, 1)
# departure groups, in the order of the tabs, with the page's names
DEPARTURES = (("sensors", "noise"), ("actuators", "limits"), ("sea", "sea"),
              ("model_error", "model error"))
# the mission box: none, the [mission] table of the scenario's file, or a pattern of
# odin.mission with its parameters and these Mission keys (empty: the default)
MISSION_KINDS = ("none", "the scenario's") + tuple(mission.PATTERNS)
MISSION_KEYS = ("speed", "acceptance_radius", "loiter_radius", "loiter_direction",
                "loiter_time")
FEEDBACK_LABELS = ("output feedback (Section 5)", "state feedback (Section 4)")


class AppError(errors.InputError):
    """A request the page refuses (an unknown source, a bad file name, too much work)."""


# ----------------------------------------------------------------------------- the model
# Everything below up to the page is plain Python (no Bokeh): the tests call it directly.

def sources(folder):
    """The scenarios the page offers: the presets, the scenarios shipped with the package,
    and the *.toml files directly inside ``folder``, as {label: loader}."""
    out = {f"preset {n}": (lambda n=n: params.PRESETS[n]()) for n in sorted(params.PRESETS)}
    shipped = loader.package_data("scenarios")
    for p in sorted(shipped.glob("*.toml")):
        out[f"shipped {p.stem}"] = (lambda p=p: scenario_mod.load(p))
    for p in sorted(pathlib.Path(folder).glob("*.toml")):
        if NAME_RE.fullmatch(p.stem):
            out[f"file {p.name}"] = (lambda p=p: load_from(folder, p.name))
    return out


def source_mission(folder, label):
    """The [mission] table of a source's scenario file (None for a preset, or a file
    without one); read as odin.cli reads it, checked when the page builds its run."""
    if label.startswith("shipped "):
        path = loader.package_data("scenarios") / f"{label[len('shipped '):]}.toml"
    elif label.startswith("file "):
        path = inside(folder, label[len("file "):])
    else:
        return None
    return mission.file_table(path)


def pattern_parameters(kind):
    """{parameter: default} of the pattern generator ``kind`` of odin.mission.PATTERNS."""
    import inspect
    if kind not in mission.PATTERNS:
        raise AppError(f"mission pattern {str(kind)[:40]!r}: not one of "
                       f"{', '.join(mission.PATTERNS)}")
    return {n: p.default for n, p in inspect.signature(mission.PATTERNS[kind]).parameters.items()
            if p.kind is not p.VAR_KEYWORD}


def _field_value(field, text):
    """A mission field's number: an integer, or else a decimal number (inf and nan are
    numbers here: odin.mission refuses them by name); anything else is refused."""
    text = text.strip()
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        raise AppError(f"mission {field}: {text[:40]!r} is not a number") from None


def mission_table(kind, pattern_texts, key_texts, scenario_table=None):
    """The [mission] table of the mission box: None for 'none', the scenario file's table for
    "the scenario's", else {'pattern': {'type': kind, ...}, ...} from the non-empty text
    fields (odin.mission.from_table checks them when the page builds its run)."""
    if kind == "none":
        return None
    if kind == "the scenario's":
        if scenario_table is None:
            raise AppError("mission: this scenario's file has no [mission] table")
        return scenario_table
    allowed = pattern_parameters(kind)
    table = {"pattern": {"type": kind}}
    for key, text in pattern_texts.items():
        if key not in allowed:
            raise AppError(f"mission pattern {kind}: no parameter {str(key)[:40]!r}")
        if isinstance(text, str) and text.strip():
            table["pattern"][key] = _field_value(f"{kind}.{key}", text)
    for key, text in key_texts.items():
        if key not in MISSION_KEYS:
            raise AppError(f"mission: no key {str(key)[:40]!r} on the page")
        if isinstance(text, str) and text.strip():
            table[key] = _field_value(key, text)
    return table


FILE_SUFFIXES = (".toml", ".png")   # what the page reads (scenarios) and writes (exports)


def inside(folder, name):
    """``folder/name`` when ``name`` is a plain file name (no separator, no '..') and the
    resolved path stays in ``folder`` (no symbolic link out of it); else AppError."""
    if not isinstance(name, str) or "/" in name or "\\" in name or "\0" in name \
            or not NAME_RE.fullmatch(pathlib.PurePath(name).stem) \
            or pathlib.PurePath(name).suffix not in FILE_SUFFIXES:
        raise AppError(f"file name {str(name)[:80]!r}: a name of letters, digits and _ . - "
                       f"(at most 64) and {' or '.join(FILE_SUFFIXES)}, in the page's folder")
    root = pathlib.Path(folder).resolve()
    path = (root / name).resolve()
    if path.parent != root:
        raise AppError(f"file {name!r} resolves outside the page's folder {root}")
    return path


def load_from(folder, name):
    """A scenario file of ``folder`` by name (scenario.load: the CLI's reader)."""
    return scenario_mod.load(inside(folder, name))


def tables_of(s):
    """The scenario as the tables of its TOML file (scenario.to_toml read back): the page's
    working settings, turned into a Scenario by scenario.from_dict, the scenario files'
    own reader."""
    return tomllib.loads(scenario_mod.to_toml(s))


def build(tables, departures=()):
    """The Scenario of the page's settings (build_run without the mission's plan): returns
    (scenario, warnings)."""
    s, warns, _, _ = build_run(tables, departures)
    return s, warns


def build_run(tables, departures=(), mission_where="mission"):
    """The Scenario of the page's settings: ``tables`` through scenario.from_dict, then the
    departure fields as --departure GROUP.KEY=VALUE items through cli.departures, then the
    table ``tables['mission']`` (if any) through odin.mission.from_table and apply (all the
    CLI's code, in the CLI's order), then the page's work cap and params.validate. Returns
    (scenario, warnings, the mission's Plan or None, the scenario before the mission); raises
    ParameterError, ScenarioFileError, InputError (MissionError), AppError."""
    for item in departures:
        if len(item) > MAX_TEXT + 40:
            raise AppError(f"departure value {item[:40]!r}...: longer than {MAX_TEXT} "
                           "characters")
    s = scenario_mod.from_dict(tables, "page")
    s = cli.departures(s, list(departures), label="departure")
    base, plan = s, None
    if tables.get("mission") is not None:
        m = mission.from_table(tables["mission"], mission_where)
        mission_cap(s, m)           # before the planner integrates the reference
        s, plan = mission.apply(s, m)
    # the page's own cap first: it is tighter than the project's (params.validate refuses
    # only runs too large for any machine), and names what the page can do instead
    work_cap(s)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", params.LoadOutsideBoundsWarning)
        params.validate(s)
    return s, [str(w.message) for w in caught], plan, base


def mission_cap(s, m):
    """AppError, before planning, when mission ``m`` would last longer than the page runs:
    its legs at their speeds and the loiter (odin.mission.duration_estimate) against the
    page's caps on output and controller samples (the run's own duration is checked again
    once planned, by work_cap)."""
    T = mission.duration_estimate(s, m)
    Ts, dt = s.controller.sample_time, s.solver.dt
    what = (f"mission {m.name!r}: {len(m.waypoints) - 1} legs at their speeds and the loiter "
            f"({m.loiter_time:g} s) take about {T:.6g} s")
    if isinstance(dt, (int, float)) and dt > 0 and T / dt > MAX_OUTPUT_SAMPLES:
        raise AppError(f"{what}: {params.format_count(T / dt)} output samples at solver.dt = "
                       f"{dt:g} s, more than the page runs ({MAX_OUTPUT_SAMPLES}); run it with "
                       "odin sim")
    if Ts is not None and isinstance(Ts, (int, float)) and Ts > 0 \
            and T / Ts > MAX_CONTROLLER_SAMPLES:
        raise AppError(f"{what}: {params.format_count(T / Ts)} controller samples at Ts = "
                       f"{Ts:g} s, more than the page runs ({MAX_CONTROLLER_SAMPLES}); raise the "
                       "sample time, or run it with odin sim")


def work_cap(s):
    """AppError when the run is too long for a page that re-simulates on every change.
    Durations and periods that are not positive and finite are left to params.validate."""
    so, Ts = s.solver, s.controller.sample_time
    if not all(isinstance(v, (int, float)) and math.isfinite(v) and v > 0
               for v in (so.t_final, so.dt) + (() if Ts is None else (Ts,))):
        return
    n = params.output_samples(s.solver)
    if n > MAX_OUTPUT_SAMPLES:
        raise AppError(f"solver.t_final / solver.dt = {s.solver.t_final:g} / {s.solver.dt:g} "
                       f"gives {params.format_count(n)} output samples; the page runs at most "
                       f"{MAX_OUTPUT_SAMPLES} (raise dt, or run it with odin sim)")
    Ts = s.controller.sample_time
    if Ts is not None and s.solver.t_final / Ts > MAX_CONTROLLER_SAMPLES:
        raise AppError(f"controller.sample_time = {Ts:g} s over t_final = "
                       f"{s.solver.t_final:g} s gives "
                       f"{params.format_count(s.solver.t_final / Ts)} controller samples; the "
                       f"page runs at most {MAX_CONTROLLER_SAMPLES} (raise the sample time, or "
                       "run it with odin sim)")


def gain_conditions(s):
    """What each gain must satisfy, evaluated by the project's validation code:
    {gain: [(holds, text), ...]}. (47) for k21, k22 from params.condition_47 (its margin in
    N); every single-gain condition (positive and finite; beta >= 2 of Lemma 3.3) from
    params.validate on the fast preset with only this gain changed (the message of the
    first condition it fails; the fast preset satisfies every condition itself)."""
    out = {}
    refused = [g for g in ("k21", "k22") if not _single_gain(g, getattr(s.gains, g))[0]]
    for name in (f.name for f in dataclasses.fields(params.Gains)):
        val = getattr(s.gains, name)
        rows = [_single_gain(name, val)]
        if name in ("k21", "k22") and refused:    # a NaN or 1e20 gain: (47) would be noise
            rows.append((False, f"(47): not evaluated while {' and '.join(refused)} "
                                f"{'is' if len(refused) == 1 else 'are'} refused"))
        elif name in ("k21", "k22"):
            try:
                lhs, rhs, margin = params.condition_47(s)
                eu, ev = s.bounds.tau_El_max()
                text = (f"(47): ||(k21 + {eu:.6g}, k22 + {ev:.6g})|| = {lhs:.6g} N < "
                        f"|tau_ud| - varpi0 = {rhs:.6g} N - varpi0: ")
                text += (f"holds, margin {margin:.6g} N" if margin > 0 else
                         f"FAILS by {-margin:.6g} N")
                rows.append((margin > 0, text))
            except (ValueError, ArithmeticError) as e:   # e.g. an empty tau_ud schedule
                rows.append((False, f"(47) cannot be evaluated: {e}"))
        out[name] = rows
    return out


@functools.lru_cache(maxsize=4096)
def _single_gain(name, val):
    """(holds, text) of the conditions on one gain alone (see gain_conditions)."""
    try:
        params.validate(params.fast().replace(gains={name: val}))
        return True, "positive" + (", >= 2 (Lemma 3.3)" if name.startswith("beta") else "")
    except params.ParameterError as e:
        msg = str(e)
        if "condition (47)" in msg and name in ("k21", "k22"):
            return True, "positive"     # (47) is judged on the run's own gains, below
        return False, msg


def condition_10_text(s):
    t, n, margin = params.condition_10(s)
    return (f"condition (10): |tau_ud| = {t:.6g} N > ||tau_El^max|| = {n:.6g} N: "
            + (f"holds, varpi0 = {margin:.6g} N" if margin > 0 else
               f"FAILS by {-margin:.6g} N"))


def simulate(s, lib):
    """The run of ``s``, the code of odin sim: (result, error message or None). A run that
    fails keeps the samples computed before the failure (core.SimulationError.result)."""
    try:
        return sampled.run(s, lib, validate=False), None
    except core.SimulationError as e:
        return e.result, str(e)


def columns(result):
    """The plotted columns of a run, as float arrays of one length: the estimates as
    fractions of their bounds (8), frac_Eu = (tau_hat_Eu - tau_Eu_min) / (tau_Eu_max -
    tau_Eu_min) (inside the bounds: between 0 and 1)."""
    r = result
    d = {"t": r.t, "x": r.state("x"), "y": r.state("y"), "x_d": r.state("x_d"),
         "y_d": r.state("y_d")}
    for group in ("errors", "tau"):
        for i, n in enumerate(r.diag_names[group]):
            d[n] = r.diag[group][:, i]
    b = r.scenario.bounds
    for comp in ("Eu", "Ev", "Er"):
        lo, hi = getattr(b, f"tau_{comp}_min"), getattr(b, f"tau_{comp}_max")
        d[f"frac_{comp}"] = (r.series("tau_hat", f"tau_hat_{comp}") - lo) / (hi - lo)
    for n in ("V_Sigma", "W"):
        d[n] = r.series("cost", n)
    return {k: np.ascontiguousarray(v, dtype=float) for k, v in d.items()}


RUN_COLUMNS = ("t", "x", "y", "x_d", "y_d", "X1e1", "X1e2", "X2e1", "X2e2", "psi_e", "r_e",
               "tau_u", "tau_r", "frac_Eu", "frac_Ev", "frac_Er", "V_Sigma", "W")
JS_UNPACK = """
const v = packed.data.v;
const keys = %s;
const n = v.length / keys.length;
const d = {};
for (let i = 0; i < keys.length; i++) {
    d[keys[i]] = new Float64Array(v.buffer, v.byteOffset + 8 * i * n, n);
}
src.setv({data: d}, {sync: false});
""" % json.dumps(list(RUN_COLUMNS))


def packed_columns(result):
    """columns(result) in the order of RUN_COLUMNS, one after the other in one float64 array
    (JS_UNPACK cuts it into the plotted source in the browser)."""
    d = columns(result)
    assert tuple(d) == RUN_COLUMNS, (tuple(d), RUN_COLUMNS)
    return np.concatenate([d[k] for k in RUN_COLUMNS])


def gains_check(s, lib):
    """`odin gains check` of ``s``: (its printed text, the eigenvalues of the line's
    Jacobian or None)."""
    from . import gains
    buf = io.StringIO()
    ok, report = gains.check(s, lib, file=buf)
    eig = None
    if report.get("modes", {}).get("line"):
        eig = report["modes"]["line"].get("eigenvalues")
    return buf.getvalue(), eig


def strip_html(s, cancelled=lambda: False):
    """The robustness strip of ``s`` (odin.robustness.strip: one departure of the maps each,
    on the sampled-data loop) as one row of HTML cells, or its reason not to run; None when
    ``cancelled()`` turned true (newer settings: their own strip follows)."""
    from . import robustness
    try:
        rows = robustness.strip(s, cancelled)
    except robustness.StripError as e:
        return html.escape(f"robustness strip: not run: {e}")
    except Exception as e:   # noqa: BLE001 - shown on the page
        return html.escape(f"robustness strip failed: {type(e).__name__}: {e}")
    if rows is None:
        return None
    Ts = s.controller.sample_time if s.controller.sample_time is not None else robustness.TS
    cells = []
    for label, pos, hdg, lost in rows:
        colour = "#c00" if lost else "#060"
        mark = ' <b style="color: #c00">LOST</b>' if lost else ""
        cells.append(f'<td style="padding: 2px 8px; border-left: 3px solid {colour}">'
                     f"{html.escape(label)}<br><b>{pos:.3g} m</b>, {hdg:.2g} rad{mark}</td>")
    head = (f"<b>robustness strip</b>: RMS position and heading errors over the second half, "
            f"each departure alone on these settings (sampled-data loop, Ts = {Ts:g} s); "
            f"LOST: above {robustness.LOST_POSITION:g} m or {robustness.LOST_HEADING:g} rad "
            f"(the rule of the robustness maps)")
    return f"{head}<table><tr>{''.join(cells)}</tr></table>"


# --- the slow work of a page, in a process of its own ------------------------------------
_GENS = None        # in the worker process: the newest generation of every page's slot
_LIBS = {}          # in the worker process: the loaded libraries by saturation


def _background_init(gens, backend):
    """The worker process: lowest CPU priority, Ctrl-C left to the server (which stops the
    worker), the library loaded once."""
    global _GENS
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # the strip's runs may fail on purpose (settings the integrator cannot finish): CVODES and
    # CasADi then print to the terminal the server shares; the page shows the outcome, so the
    # worker's own output goes nowhere (its errors come back through the jobs' results)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.dup2(devnull, 2)
    os.close(devnull)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        os.nice(19)
    except OSError:      # not allowed: the worker then shares the CPU as any process
        pass
    _GENS = gens
    _LIBS["backend"] = backend
    threading.Thread(target=_watch_parent, args=(os.getppid(),), daemon=True,
                     name="odin-app-parent").start()


def _watch_parent(ppid):
    """End the worker when the server is gone (killed, so it could not stop it): a process
    pool's worker would otherwise wait for its next job forever."""
    while True:
        time.sleep(0.5)
        if os.getppid() != ppid:
            os._exit(0)


def _worker_lib(saturation):
    if saturation not in _LIBS:
        _LIBS[saturation] = loader.library(saturation, _LIBS.get("backend", "auto"))
    return _LIBS[saturation]


def _stale(slot, gen):
    return _GENS is not None and _GENS[slot] != gen


def background_warm(saturation):
    """Load the library in the worker (the first page's check then starts at once)."""
    _worker_lib(saturation)
    return os.getpid()


def background_check(slot, gen, s):
    """(text, eigenvalues) of gains_check in the worker, or None when the page's settings
    changed since (slot, gen)."""
    if _stale(slot, gen):
        return None
    try:
        return gains_check(s, _worker_lib(s.solver.saturation))
    except Exception as e:   # noqa: BLE001 - shown on the page
        return f"gains check failed: {type(e).__name__}: {e}", None


def background_strip(slot, gen, s):
    """(html,) of strip_html in the worker, None when the settings changed (it stops between
    two runs of the strip)."""
    if _stale(slot, gen):
        return None
    h = strip_html(s, lambda: _stale(slot, gen))
    return None if h is None else (h,)


QUIET_TRACKER = "ignore:resource_tracker:UserWarning"


class Background:
    """The slow work of the pages (the gains check, the robustness strip: about 0.5 s once
    the settings rest) in one worker process at the lowest CPU priority (nice 19), so that
    it takes neither the server's interpreter lock nor CPU time the redraws of a change need
    (docs/app.md, Latency). Jobs run one after the other; each page has a slot holding the
    generation of its newest settings, and a job of older settings returns None. A worker
    that dies is started again for the next job; its jobs report the failure."""

    SLOTS = 4096

    def __init__(self, backend="auto", saturation=None):
        import multiprocessing
        self._ctx = multiprocessing.get_context("spawn")
        self.gens = self._ctx.Array("q", self.SLOTS, lock=False)
        self.backend = backend
        self._lock = threading.Lock()
        self._slots = iter(range(1 << 62))
        self._free = []
        self.pool = None
        self.pid = None
        self._start(saturation or params.Solver().saturation)

    def _start(self, saturation):
        # the worker is spawned inside submit(), in this thread: with SIGINT and SIGTERM
        # blocked here it starts with them blocked, so a Ctrl-C while it imports cannot
        # print its traceback; _background_init ignores SIGINT, then unblocks
        # multiprocessing's resource tracker (a process of its own, started with this
        # interpreter's -W options) warns in two lines on the terminal about the queues'
        # semaphores when the server was killed outright; it cleans them up either way
        if QUIET_TRACKER not in sys.warnoptions:
            sys.warnoptions.append(QUIET_TRACKER)
        old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        try:
            self.pool = concurrent.futures.ProcessPoolExecutor(
                1, mp_context=self._ctx, initializer=_background_init,
                initargs=(self.gens, self.backend))
            first = self.pool.submit(background_warm, saturation)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
        first.add_done_callback(self._started)

    def _started(self, fut):
        if fut.exception() is None:
            self.pid = fut.result()

    def slot(self):
        """A slot no open page holds (pages beyond SLOTS at once share slots: their checks
        may then be skipped as stale, never shown for other settings)."""
        with self._lock:
            return self._free.pop() if self._free else next(self._slots) % self.SLOTS

    def release(self, slot):
        with self._lock:
            self._free.append(slot)

    def current(self, slot, gen):
        self.gens[slot] = gen

    def submit(self, fn, slot, gen, *args, done):
        """Run fn(slot, gen, *args) in the worker; done(result, error) afterwards, in another
        thread (error: a one-line text, or None)."""
        def finished(fut):
            if fut.cancelled():
                return
            e = fut.exception()
            if e is None:
                done(fut.result(), None)
            else:
                what = ("the worker process stopped" if isinstance(
                    e, concurrent.futures.process.BrokenProcessPool) else type(e).__name__)
                done(None, f"{what}: {e}")
        with self._lock:
            try:
                fut = self.pool.submit(fn, slot, gen, *args)
            except concurrent.futures.process.BrokenProcessPool:
                self.pool.shutdown(wait=False, cancel_futures=True)
                self._start(args[0].solver.saturation if args else None)
                fut = self.pool.submit(fn, slot, gen, *args)
        fut.add_done_callback(finished)

    def close(self):
        """Stop the worker now, whatever it is doing (the server is stopping)."""
        pool, self.pool = self.pool, None
        if pool is None:
            return
        procs = list(getattr(pool, "_processes", None) or {})   # pids; private, so guarded
        pool.shutdown(wait=False, cancel_futures=True)
        for pid in procs:
            try:
                os.kill(pid, signal.SIGKILL)
            except (OSError, TypeError):
                pass


def export_toml(folder, name, s, mission_tbl=None):
    """Write ``s`` as folder/name.toml (scenario.to_toml, what odin sim --scenario reads),
    with ``mission_tbl`` as its [mission] table (``s`` then the settings before the mission:
    odin sim applies it); return the path."""
    from . import output
    path = inside(folder, f"{name}.toml")
    text = scenario_mod.to_toml(s)
    if mission_tbl is not None:
        text += "\n" + scenario_mod.toml_table("mission", mission_tbl)
    output.write_text_atomic(path, text)
    return path


def export_png(folder, name, result, title):
    """Draw Fig. 2 of ``result`` (odin.plots, as odin sim does) into folder/name.png."""
    from . import plots
    path = inside(folder, f"{name}.png")
    fig = plots.fig2(result, title)
    tmp = path.with_name(f".{path.name}.tmp.png")
    try:
        plots.save(fig, str(tmp)[:-len(".png")])
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def check_host(host):
    """--host: an IP address or 'localhost'; returns (host, is_loopback)."""
    if host == "localhost":
        return host, True
    try:
        ip = ipaddress.ip_address(host)
    except ValueError:
        raise errors.InputError(f"--host {host!r}: not an IP address (e.g. 127.0.0.1, ::1, "
                                "0.0.0.0) or 'localhost'") from None
    return host, ip.is_loopback


# ----------------------------------------------------------------------------- the page

# JavaScript of the latency hook: the time from a control's change in the browser to the
# frame after the plots' data changed (two animation frames: the one Bokeh paints in, and the
# next), kept in window.odin_latency.samples (ms). Read by bench/app_latency.py and the tests.
JS_INPUT = """
const L = window.odin_latency || (window.odin_latency = {t0: null, samples: [], runs: 0});
if (L.t0 === null) { L.t0 = performance.now(); }
"""
JS_RENDERED = """
const L = window.odin_latency || (window.odin_latency = {t0: null, samples: [], runs: 0});
L.runs += 1;
const t0 = L.t0;
L.t0 = null;
if (t0 !== null) { (L.arrive || (L.arrive = [])).push(performance.now() - t0); }
requestAnimationFrame(() => requestAnimationFrame(() => {
    if (t0 !== null) { L.samples.push(performance.now() - t0); }
    L.rendered = L.runs;
}));
"""


JS_SET_TEXT = """
// a Div's new text written into its view's element, the model's text set without a change
// event: Bokeh would render the view again and lay out its whole root (a root of 17 gain
// rows for a changed condition), about 14 ms of the browser's time per change; the browser
// lays the element out itself, as DivView.render writes it (innerHTML, no TeX: every text
// Div of the page has disable_math). Otherwise, or with no view yet: Bokeh's own way.
// A Div's view is kept from one change to the next while its element is on the page (a walk
// of the page's views to find it costs about 1.4 ms); the views not kept are found in one
// walk.
const odin_text_views = window.odin_text_views || (window.odin_text_views = new Map());
function odin_set_texts(pairs) {
    const changed = pairs.filter(([div, text]) => div.text !== text);
    if (changed.length === 0) { return; }
    const kept = (div) => {
        const v = odin_text_views.get(div);
        return v != null && v.model === div && v.markup_el != null && v.markup_el.isConnected;
    };
    const wanted = new Set(changed.map(([div]) => div).filter(div => !kept(div)));
    if (wanted.size > 0) {
        for (const div of wanted) { odin_text_views.delete(div); }
        for (const v of Bokeh.index.query(v => wanted.has(v.model))) {
            if (!odin_text_views.has(v.model)) { odin_text_views.set(v.model, v); }
        }
    }
    for (const [div, text] of changed) {
        const plain = div.type === "Div" && !div.render_as_text && div.disable_math;
        const view = plain && kept(div) ? odin_text_views.get(div) : null;
        if (view != null) {
            div.setv({text: text}, {silent: true});
            view.markup_el.innerHTML = text;
        } else {
            div.setv({text: text}, {sync: false});
        }
    }
}
"""


def js_texts(names):
    """CustomJS code that copies the one-row columns of the texts source into the Divs of the
    same names (given as args), in the one browser task of the message that changed it; not
    sent back to the server (JS_SET_TEXT)."""
    return JS_SET_TEXT + "odin_set_texts([" + ", ".join(
        f"[{n}, texts.data[{n!r}][0]]" for n in names) + "]);"


# Costs of Bokeh 3's paint that this page does not need, measured in Chrome's profiler and
# its trace (docs/app.md, Latency):
# - every visual property (a line's colour, a tick label's font, ...) is first looked up as a
#   CSS variable (--bk-*) in the element's computed style, thousands of style reads per
#   redraw; the page styles nothing through --bk-* variables, so the lookup answers "none";
# - every text asks for its plot's font size through getComputedStyle again; the page never
#   changes a plot's font size, so it is read once per plot;
# - every paint writes each renderer's stylesheets again (its CSS variables, its element's
#   position), almost always the same text; Chrome parses a written stylesheet again and
#   marks the style dirty, and the next tick label's font (ctx.font needs the canvas's style)
#   recomputed the style in the middle of the paint, a dozen times per change. A stylesheet
#   is now written only when its text changes, and the position of a renderer's element is
#   written after the paint instead of inside it, from the geometry Bokeh has then, for the
#   renderers of this page that draw on the canvas only (DEFERRED_PLACING: their elements
#   are empty); any other (a legend, an HTML label, which place their elements in the
#   paint themselves) is left to Bokeh.
# Bokeh's own names (core/visuals/visual, models/plots/plot, core/dom,
# models/renderers/renderer); if a version of Bokeh has other ones, nothing is changed and
# the page is only slower (window.odin_fast_paint false). window.odin_paint_patches(false)
# puts Bokeh's own functions back (window.odin_bokeh_paint), (true) the page's
# (window.odin_page_paint); tests/test_app.py draws the same run both ways and compares.
# the renderers of the page whose elements are placed after the paint (JS_FAST_PAINT): they
# draw on the canvas and leave their elements empty
DEFERRED_PLACING = ("GlyphRenderer", "LinearAxis", "Grid", "Span", "Title", "BoxAnnotation")
JS_FAST_PAINT = """
(function () {
  try {
    const V = Bokeh.require("core/visuals/visual").VisualProperties.prototype;
    const P = Bokeh.require("models/plots/plot").PlotView.prototype;
    const S = Bokeh.require("core/dom").InlineStyleSheet.prototype;
    const R = Bokeh.require("models/renderers/renderer").RendererView.prototype;
    const font = Object.getOwnPropertyDescriptor(P, "base_font_size");
    const own = {css_value: V._get_css_value, font_size: font, sheet: S._update,
                 position: R.update_position, paint: P._actual_paint};
    if (typeof own.css_value !== "function" || font == null || font.get == null
        || typeof own.sheet !== "function" || typeof own.position !== "function"
        || typeof own.paint !== "function") {
      window.odin_fast_paint = false;
      return;
    }
    const deferred = new Set(%s);
    let painting = 0;
    const moved = new Set();
    const place = () => {
      const views = [...moved];
      moved.clear();
      for (const v of views) {
        try { own.position.call(v); } catch (e) { console.error(e); }
      }
    };
    const fast = {
      css_value() { return ""; },
      font_size: {
        configurable: true,
        get() {
          if (this.odin_font_size == null) { this.odin_font_size = font.get.call(this); }
          return this.odin_font_size;
        },
      },
      sheet(text) {
        if (this.el.textContent !== text) { own.sheet.call(this, text); }
      },
      position() {
        if (painting === 0 || this.update_position !== fast.position
            || !deferred.has(this.model.type)) {
          return own.position.call(this);
        }
        if (moved.size === 0) { setTimeout(place, 0); }
        moved.add(this);
      },
      paint(...args) {
        painting += 1;
        try { return own.paint.apply(this, args); } finally { painting -= 1; }
      },
    };
    window.odin_bokeh_paint = own;
    window.odin_page_paint = fast;
    window.odin_paint_patches = function (on) {
      const f = on ? fast : own;
      if (!on) { place(); }
      V._get_css_value = f.css_value;
      Object.defineProperty(P, "base_font_size", f.font_size);
      S._update = f.sheet;
      R.update_position = f.position;
      P._actual_paint = f.paint;
      window.odin_fast_paint = on;
    };
    window.odin_paint_patches(true);
  } catch (e) {
    window.odin_fast_paint = false;
  }
})();
""" % json.dumps(DEFERRED_PLACING)

PAGE_TEMPLATE = """
{% block contents %}
<script>""" + JS_FAST_PAINT + """</script>
<div style="display: flex; gap: 12px; align-items: flex-start">
  <div>{{ embed(roots.root_head) }}{{ embed(roots.root_gains) }}
       {{ embed(roots.root_settings) }}</div>
  <div>{{ embed(roots.root_status) }}{{ embed(roots.root_views) }}
       {{ embed(roots.root_check) }}</div>
</div>
{% endblock %}
"""


class Page:
    """One browser session: its widgets, its settings and its last run."""

    def __init__(self, doc, folder, initial, lib_for, executor):
        from bokeh import models as bm
        self.bm, self.doc, self.folder = bm, doc, pathlib.Path(folder)
        self.lib_for, self.executor = lib_for, executor
        self.slot = executor.slot()           # this page's generation in the worker
        self.closed = False
        doc.on_session_destroyed(lambda ctx: self._close())
        self.pending = False
        self.loading = False
        self.generation = 0
        self.scenario = self.result = None
        self.source_label = None
        self.tables = {}
        self.dep_text = {}
        self.base = self.plan = None          # the settings before the mission, its Plan
        self.mission_shown = None             # the [mission] table of the run shown
        self.source_missions = {}             # label -> the [mission] table of its file
        self.waypoints = None
        self._build(initial)

    # --- widgets ------------------------------------------------------------------------
    def _build(self, initial):
        bm = self.bm
        from bokeh.layouts import column, gridplot, row
        from bokeh.plotting import figure
        self.sources = sources(self.folder)
        if initial is not None:
            self.sources = {initial[0]: initial[1], **self.sources}
            if len(initial) > 2:
                self.source_missions[initial[0]] = initial[2]   # read when the page started
        first = (next(iter(self.sources)) if initial is not None
                 else f"preset {cli.BASE_PRESET}")
        self.w_source = bm.Select(title="scenario", options=list(self.sources), value=first,
                                  name="source", width=300)
        self.w_source.on_change("value", self._on_source)
        self.w_rescan = bm.Button(label="rescan folder", name="rescan", width=100)
        self.w_rescan.on_event("button_click", self._on_rescan)
        self.w_feedback = bm.RadioButtonGroup(labels=list(FEEDBACK_LABELS), active=0,
                                              name="feedback")
        self.w_feedback.on_change("active", self._on_feedback)
        self.w_gains, self.w_cond, gain_rows = {}, {}, []
        for f in dataclasses.fields(params.Gains):
            lo, hi, step = GAIN_RANGES.get(f.name, OBSERVER_RANGE)
            sl = bm.Slider(title=f.name, start=lo, end=hi, step=step, value=lo, width=260,
                           name=f"gain_{f.name}", format="0[.]0000",
                           css_classes=[f"odin-gain-{f.name}"])
            sl.on_change("value", self._gain_cb(f.name))
            # fixed sizes: a text change then lays out nothing but itself
            div = bm.Div(text="", width=380, height=44 if f.name in ("k21", "k22") else 30,
                         name=f"cond_{f.name}",
                         styles={"font-size": "11px"})
            self.w_gains[f.name], self.w_cond[f.name] = sl, div
            gain_rows.append(row(sl, div))
        self.w_cond10 = bm.Div(text="", width=640, height=20, name="cond_10",
                               styles={"font-size": "11px"})
        self.w_sampled = bm.Checkbox(label="sampled-data controller (sample time, sub-steps)",
                                     active=False, name="sampled")
        self.w_sampled.on_change("active", lambda a, o, n: self._controller_changed())
        self.w_Ts = bm.Slider(title="sample time Ts (s)", start=TS_RANGE[0], end=TS_RANGE[1],
                              step=TS_RANGE[2], value=DEFAULT_TS, width=300, name="sample_time",
                              format="0[.]000")
        self.w_Ts.on_change("value", lambda a, o, n: self._controller_changed())
        self.w_sub = bm.Slider(title="RK4 sub-steps per period", start=SUBSTEPS_RANGE[0],
                               end=SUBSTEPS_RANGE[1], step=SUBSTEPS_RANGE[2], value=1,
                               width=300, name="substeps")
        self.w_sub.on_change("value", lambda a, o, n: self._controller_changed())
        self.w_plant = bm.Select(title="plant (the sea needs the full model (1))",
                                 options=list(params.PLANTS), value="reduced", name="plant",
                                 width=300)
        self.w_plant.on_change("value", self._on_plant)
        tabs, self.w_dep = [], {}
        for group, label in DEPARTURES:
            cls = type(getattr(params.Scenario(), group))
            fields = []
            for f in dataclasses.fields(cls):
                ti = bm.TextInput(title=f"{group}.{f.name}", value="", width=150,
                                  max_length=MAX_TEXT, name=f"dep_{group}.{f.name}")
                ti.on_change("value", self._dep_cb(group, f.name))
                self.w_dep[(group, f.name)] = ti
                fields.append(ti)
            grid = [row(*fields[i:i + 4]) for i in range(0, len(fields), 4)]
            tabs.append(bm.TabPanel(child=column(*grid), title=label))
        self.w_tabs = bm.Tabs(tabs=tabs, width=660)
        self.w_mission = column(*self._mission_widgets(), name="mission")
        self.w_export_name = bm.TextInput(title="export name (in the page's folder)",
                                          value="design", max_length=64, width=200,
                                          name="export_name")
        self.w_export_toml = bm.Button(label="export scenario TOML", name="export_toml",
                                       button_type="primary", width=170)
        self.w_export_toml.on_event("button_click", self._on_export_toml)
        self.w_export_png = bm.Button(label="export figure PNG", name="export_png", width=150)
        self.w_export_png.on_event("button_click", self._on_export_png)
        self.w_status = bm.Div(text="", width=860, height=60, name="status",
                               styles={"overflow": "auto"})
        self.w_export_status = bm.Div(text="", width=640, height=40, name="export_status")
        self.w_check = bm.PreText(text="", width=640, height=150, name="gains_check")
        self.w_strip = bm.Div(text=STRIP_WAITING, width=860, name="robustness_strip",
                              styles={"font-size": "12px"})
        # no Div of the page typesets TeX: a typed or file-given "$$...$$" is shown as typed
        for d in (*self.w_cond.values(), self.w_cond10, self.w_status, self.w_export_status,
                  self.w_strip, self.w_mission_note):
            d.disable_math = True
        # the texts an update changes travel in one message (one source, copied into the
        # Divs by CustomJS in the browser): each Div's own message would be laid out and
        # painted on its own, a few ms each (docs/app.md, Latency)
        self.text_divs = {"status": self.w_status, "cond_10": self.w_cond10,
                          "mission_note": self.w_mission_note, "gains_check": self.w_check,
                          "robustness_strip": self.w_strip,
                          **{f"cond_{n}": d for n, d in self.w_cond.items()}}
        self.text_now = {k: d.text for k, d in self.text_divs.items()}
        self.text_next, self.batching = {}, False
        self.texts = bm.ColumnDataSource(data={k: [v] for k, v in self.text_now.items()},
                                         name="texts")
        copy = bm.CustomJS(args={"texts": self.texts, **self.text_divs},
                           code=js_texts(self.text_divs))
        self.texts.js_on_change("data", copy)
        self.doc.js_on_event("document_ready", copy)    # the texts of the first run
        for w in [*self.w_gains.values(), self.w_Ts, self.w_sub, *self.w_dep.values()]:
            w.js_on_change("value", bm.CustomJS(code=JS_INPUT))
        for w in (self.w_sampled, self.w_feedback):
            w.js_on_change("active", bm.CustomJS(code=JS_INPUT))

        # views
        # the run's columns travel as one array (odin.app.RUN_COLUMNS one after the other) and
        # are cut into the plotted source in the browser: one websocket frame for the data of
        # a run instead of two per column, each of which wakes the browser on this 2-core
        # machine (docs/app.md, Latency)
        self.src = bm.ColumnDataSource(data={k: [] for k in RUN_COLUMNS}, name="run")
        self.src.js_on_change("data", bm.CustomJS(code=JS_RENDERED))
        self.packed = bm.ColumnDataSource(data={"v": np.zeros(0)}, name="run_packed")
        unpack = bm.CustomJS(args={"packed": self.packed, "src": self.src}, code=JS_UNPACK)
        self.packed.js_on_change("data", unpack)
        self.doc.js_on_event("document_ready", unpack)
        kw = dict(width=420, height=230, tools="pan,wheel_zoom,box_zoom,reset,save",
                  output_backend="canvas")
        pal = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b")
        self.f_path = figure(title="path: vehicle and reference", x_axis_label="x (m)",
                             y_axis_label="y (m)", match_aspect=True, name="fig_path",
                             **{**kw, "height": 360})
        self.f_path.line("x", "y", source=self.src, line_width=2,
                         name="path_line")
        self.f_path.line("x_d", "y_d", source=self.src,
                         line_dash="dashed", color="black")
        self.wp = bm.ColumnDataSource(data={"wx": [], "wy": []}, name="waypoints")
        self.f_path.scatter("wx", "wy", source=self.wp, size=7, color="#d62728",
                            marker="circle")
        self.f_err = figure(title="tracking errors", x_axis_label="t (s)", name="fig_errors",
                            **{**kw, "height": 360})
        for c, n in zip(pal, ("X1e1", "X1e2", "X2e1", "X2e2", "psi_e", "r_e")):
            self.f_err.line("t", n, source=self.src, color=c)
        # six plots, not eleven: Bokeh's repaint of a plot (axes, ticks, grid) costs more
        # than its lines, so quantities share a plot on twin axes where they can
        self.f_ctl = figure(title="controls tau_u* (40) left, tau_r* (65) right; limits dotted",
                            x_axis_label="t (s)", y_axis_label="tau_u (N)",
                            name="fig_controls", **kw)
        u = self.f_ctl.line("t", "tau_u", source=self.src)
        self.f_ctl.y_range.renderers = [u]
        self.f_ctl.extra_y_ranges = {"r": bm.DataRange1d()}
        r_ = self.f_ctl.line("t", "tau_r", source=self.src, color=pal[1], y_range_name="r")
        self.f_ctl.extra_y_ranges["r"].renderers = [r_]
        self.f_ctl.add_layout(bm.LinearAxis(y_range_name="r", axis_label="tau_r (N m)"),
                              "right")
        self.spans = {}
        for key, colour, rng in (("u", pal[0], "default"), ("r", pal[1], "r")):
            for sign in (1, -1):
                sp = bm.Span(location=0, dimension="width", line_color=colour,
                             line_dash="dotted", line_width=2, visible=False, y_range_name=rng)
                self.f_ctl.add_layout(sp)
                self.spans[(key, sign)] = sp
        self.f_est = figure(title="estimates in their bounds (8) = [0, 1]; true loads dashed",
                            x_axis_label="t (s)", y_axis_label="(estimate - min) / (max - min)",
                            name="fig_estimates", x_range=self.f_ctl.x_range,
                            y_range=bm.Range1d(-0.08, 1.08), **kw)
        self.true_spans = {}
        for colour, comp in zip(pal, ("Eu", "Ev", "Er")):
            self.f_est.line("t", f"frac_{comp}", source=self.src, color=colour)
            sp = bm.Span(location=0, dimension="width", line_color=colour, line_dash="dashed")
            self.f_est.add_layout(sp)
            self.true_spans[comp] = sp
        for level in (0.0, 1.0):
            self.f_est.add_layout(bm.Span(location=level, dimension="width", line_color="red",
                                          line_dash="dotted", line_width=2))
        self.f_VW = figure(title="V_Sigma left, cost integrand W (72) right",
                           x_axis_label="t (s)", y_axis_label="V_Sigma", name="fig_V_W",
                           x_range=self.f_ctl.x_range, **kw)
        v = self.f_VW.line("t", "V_Sigma", source=self.src, color=pal[2])
        self.f_VW.y_range.renderers = [v]
        self.f_VW.extra_y_ranges = {"W": bm.DataRange1d()}
        w = self.f_VW.line("t", "W", source=self.src, color=pal[4], y_range_name="W")
        self.f_VW.extra_y_ranges["W"].renderers = [w]
        self.f_VW.add_layout(bm.LinearAxis(y_range_name="W", axis_label="W"), "right")
        self.eig = bm.ColumnDataSource(data={"re": [], "im": []}, name="eigenvalues")
        # its ranges set from each check's eigenvalues (_show_check): a DataRange1d with no
        # data (between two checks) warns in the browser's console at every paint
        self.f_eig = figure(title="eigenvalues on the line (gains check)",
                            x_axis_label="Re (1/s)", y_axis_label="Im (1/s)", name="fig_eig",
                            x_range=bm.Range1d(-1.0, 0.1), y_range=bm.Range1d(-1.0, 1.0), **kw)
        self.f_eig.scatter("re", "im", source=self.eig, size=7)
        # the keys of the plots as static HTML, not Bokeh legends: a legend is drawn on the
        # canvas at every repaint, its text measured again (a third of the browser's time)
        def key(*items):
            return " &nbsp; ".join(f'<span style="color:{c}">&#9644; {html.escape(n)}</span>'
                                   for c, n in items)
        keys = [("path", key((pal[0], "vehicle"), ("black", "reference (dashed)"),
                             ("#d62728", "waypoints of the mission"))),
                ("tracking errors", key(*zip(pal, ("X1e1", "X1e2", "X2e1", "X2e2", "psi_e",
                                                   "r_e")))),
                ("controls", key((pal[0], "tau_u (left axis)"), (pal[1], "tau_r (right axis)"),
                                 ("#666", "limits dotted"))),
                ("estimates", key(*zip(pal, ("tau_hat_Eu", "tau_hat_Ev", "tau_hat_Er")),
                                  ("red", "bounds (8)"), ("#666", "true loads dashed"))),
                ("V and W", key((pal[2], "V_Sigma (left axis)"), (pal[4], "W (right axis)")))]
        self.w_keys = bm.Div(text="<br>".join(f"<b>{n}</b>: {k}" for n, k in keys),
                             width=860, styles={"font-size": "11px"})

        # separate roots, laid out side by side by PAGE_TEMPLATE: a changed text lays out
        # its own root only, never the plots (a whole-page layout costs more than a redraw)
        roots = {
            "head": column(
                bm.Div(text="<b>ODIN design page</b>: every change re-simulates the run "
                            "(the code of odin sim) and redraws the plots."),
                row(self.w_source, self.w_rescan), self.w_feedback, self.w_cond10,
                bm.Div(text="<b>gains</b>, each with the conditions it must satisfy")),
            "gains": column(*gain_rows),
            "settings": column(
                bm.Div(text="<b>sample time and departures</b> (the departures need the "
                            "sampled-data loop)"),
                self.w_sampled, row(self.w_Ts, self.w_sub), self.w_plant, self.w_tabs,
                self.w_mission,
                row(self.w_export_name, self.w_export_toml, self.w_export_png),
                self.w_export_status),
            "status": column(self.w_status),
            "views": column(gridplot([[self.f_path, self.f_err], [self.f_ctl, self.f_est],
                                      [self.f_VW, self.f_eig]], merge_tools=True,
                                     toolbar_location="right"), self.w_keys),
            "check": column(self.w_check, self.w_strip),
        }
        roots["status"].tags = [self.texts, self.packed]   # in the document by these
        for name, root in roots.items():
            root.name = f"root_{name}"
            self.doc.add_root(root)

        self.doc.template = PAGE_TEMPLATE
        self.doc.title = "ODIN design page"
        self._guard(self._load, first)

    def _mission_widgets(self):
        """The mission box: its kind, the chosen pattern's parameters, the Mission keys, a
        line on the mission of the last run."""
        bm = self.bm
        from bokeh.layouts import column, row
        self.w_mission_kind = bm.Select(title="mission (odin.mission: waypoints flown by "
                                              "LOS guidance of the reference, then a loiter)",
                                        options=list(MISSION_KINDS), value="none",
                                        name="mission_kind", width=420)
        self.w_mission_kind.on_change("value", lambda a, o, n: self._mission_changed())
        self.w_pattern, boxes = {}, []
        for kind in mission.PATTERNS:
            fields = []
            for key, default in pattern_parameters(kind).items():
                ti = bm.TextInput(title=f"{kind}.{key}", value="", width=120,
                                  placeholder=f"{default:g}", max_length=MAX_TEXT,
                                  name=f"mission_{kind}.{key}")
                ti.on_change("value", lambda a, o, n: self._mission_changed())
                self.w_pattern[(kind, key)] = ti
                fields.append(ti)
            box = column(*[row(*fields[i:i + 5]) for i in range(0, len(fields), 5)],
                         visible=False, name=f"mission_box_{kind}")
            boxes.append(box)
        self.w_pattern_box = dict(zip(mission.PATTERNS, boxes))
        defaults = {f.name: f.default for f in dataclasses.fields(mission.Mission)}
        self.w_mission_key = {}
        for key in MISSION_KEYS:
            d = defaults[key]
            ti = bm.TextInput(title=key, value="", width=120, max_length=MAX_TEXT,
                              placeholder="scenario's" if d is None else f"{d:g}",
                              name=f"mission_key.{key}")
            ti.on_change("value", lambda a, o, n: self._mission_changed())
            self.w_mission_key[key] = ti
        self.w_mission_keys = row(*self.w_mission_key.values(), visible=False,
                                  name="mission_keys")
        self.w_mission_note = bm.Div(text="mission: none", width=640, height=36,
                                     name="mission_note", styles={"font-size": "11px"})
        for w in [*self.w_pattern.values(), *self.w_mission_key.values()]:
            w.js_on_change("value", bm.CustomJS(code=JS_INPUT))
        self.w_mission_kind.js_on_change("value", bm.CustomJS(code=JS_INPUT))
        return [self.w_mission_kind, *boxes, self.w_mission_keys, self.w_mission_note]

    def _mission_changed(self):
        if self.loading:
            return

        def go():
            kind = self.w_mission_kind.value
            if kind not in MISSION_KINDS:
                raise AppError(f"mission: no such choice {str(kind)[:40]!r}")
            for k, box in self.w_pattern_box.items():
                box.visible = k == kind
            self.w_mission_keys.visible = kind in mission.PATTERNS
            texts = {key: ti.value for (k, key), ti in self.w_pattern.items() if k == kind}
            keys = {key: ti.value for key, ti in self.w_mission_key.items()}
            for text in [*texts.values(), *keys.values()]:
                if not isinstance(text, str) or len(text) > MAX_TEXT:
                    raise AppError(f"mission: a field holds at most {MAX_TEXT} characters")
            table = mission_table(kind, texts, keys,
                                  self.source_missions.get(self.source_label))
            if table is None:
                self.tables.pop("mission", None)
            else:
                self.tables["mission"] = table
            self.schedule()
        self._guard(go)

    def _show_mission(self, plan, result):
        """The waypoints on the path (sent only when they change) and the mission's line."""
        wps = None if plan is None else tuple(map(tuple, plan.waypoints.tolist()))
        if wps != self.waypoints:
            self.waypoints = wps
            self.wp.data = {"wx": [w[0] for w in wps or ()], "wy": [w[1] for w in wps or ()]}
        if plan is None:
            text = "mission: none (the reference is the scenario's line and circle)"
        elif result is None:
            text = f"{mission.title(plan.mission)}: the run failed before its end"
        else:
            rep = mission.report(result, plan)["summary"]
            rms = rep["cross_track_rms_after_first_leg_m"]
            text = (f"{mission.title(plan.mission)}: {rep['waypoints']} waypoints, the "
                    f"reference reached the last at t = {rep['mission_time_s']:.1f} s; the "
                    f"vehicle reached {rep['waypoints_reached_by_vehicle']}/{rep['legs']} "
                    f"acceptance circles, cross-track RMS after the first leg "
                    + (f"{rms:.3g} m" if math.isfinite(rms) else "none (one leg)"))
        self._text("mission_note", _html(text, None))

    def _text(self, name, html):
        """Set the text of Div ``name`` (a key of text_divs): sent with the other texts of
        the same update in one message, or at once outside an update."""
        if html != self.text_now[name]:
            self.text_next[name] = html
        if not self.batching:
            self._flush_texts()

    def _flush_texts(self):
        if self.text_next:
            self.text_now.update(self.text_next)
            self.text_next = {}
            self.texts.data = {k: [v] for k, v in self.text_now.items()}

    # --- callbacks: each one records the change and schedules one update ---------------
    def _guard(self, fn, *a):
        """Run a callback; whatever it raises (but Ctrl-C) becomes a message on the page."""
        try:
            fn(*a)
        except (KeyboardInterrupt, SystemExit):
            raise
        except Exception as e:   # noqa: BLE001 - the page never breaks
            self._show_error(e)

    def _gain_cb(self, name):
        def cb(attr, old, new):
            if not self.loading:
                self._guard(self._set, "gains", name, new)
        return cb

    def _dep_cb(self, group, key):
        def cb(attr, old, new):
            if not self.loading:
                self._guard(self._set_dep, group, key, new)
        return cb

    def _set(self, group, key, value):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise AppError(f"{group}.{key}: expected a number, got {str(value)[:40]!r}")
        self.tables.setdefault(group, {})[key] = float(value)
        self.schedule()

    def _set_dep(self, group, key, text):
        if not isinstance(text, str) or len(text) > MAX_TEXT:
            raise AppError(f"{group}.{key}: at most {MAX_TEXT} characters")
        self.dep_text[(group, key)] = text
        self.schedule()

    def _on_feedback(self, attr, old, new):
        if self.loading:
            return
        def go():
            if new not in (0, 1):
                raise AppError(f"feedback: no such choice {new!r}")
            self.tables.setdefault("solver", {})["feedback"] = params.FEEDBACK[new]
            self.schedule()
        self._guard(go)

    def _on_plant(self, attr, old, new):
        if self.loading:
            return
        def go():
            if new not in params.PLANTS:
                raise AppError(f"plant: must be one of {params.PLANTS}, got {str(new)[:40]!r}")
            self.tables.setdefault("solver", {})["plant"] = new
            self.schedule()
        self._guard(go)

    def _controller_changed(self):
        if self.loading:
            return
        def go():
            c = self.tables.setdefault("controller", {})
            if self.w_sampled.active:
                c["sample_time"] = self.w_Ts.value
                c["substeps"] = self.w_sub.value
            else:
                c.pop("sample_time", None)
                c["substeps"] = self.w_sub.value
            self.schedule()
        self._guard(go)

    def _on_source(self, attr, old, new):
        self._guard(self._load, new)

    def _on_rescan(self, event=None):
        def go():
            fresh = sources(self.folder)
            keep = {k: v for k, v in self.sources.items() if not k.startswith("file ")}
            self.sources = {**keep, **{k: v for k, v in fresh.items() if k.startswith("file ")}}
            self.w_source.options = list(self.sources)
        self._guard(go)

    def _load(self, label):
        """Take the settings of a source (a label the page offered, nothing else)."""
        if label not in self.sources:
            raise AppError(f"scenario {str(label)[:80]!r}: not one the page offers")
        s = self.sources[label]()
        try:
            params.validate_choices(s)      # the widgets below hold only these words
        except params.ParameterError as e:
            raise AppError(f"{label}: {e}") from None
        tables = tables_of(s)
        if label.startswith(("file ", "shipped ")):     # read again: the file may have changed
            self.source_missions[label] = source_mission(self.folder, label)
        own = self.source_missions.get(label)
        if own is not None:
            tables["mission"] = own
        self.loading = True
        try:
            self.w_mission_kind.value = "none" if own is None else "the scenario's"
            for k, box in self.w_pattern_box.items():
                box.visible = False
            self.w_mission_keys.visible = False
            for name, sl in self.w_gains.items():
                v = getattr(s.gains, name)
                if math.isfinite(v):
                    sl.start, sl.end = min(sl.start, v), max(sl.end, v)
                    sl.value = v
            self.w_feedback.active = params.FEEDBACK.index(s.solver.feedback)
            self.w_plant.value = s.solver.plant
            Ts = s.controller.sample_time
            self.w_sampled.active = Ts is not None
            if Ts is not None:
                self.w_Ts.start, self.w_Ts.end = min(self.w_Ts.start, Ts), max(self.w_Ts.end, Ts)
            self.w_Ts.value = Ts if Ts is not None else DEFAULT_TS
            self.w_sub.end = max(self.w_sub.end, s.controller.substeps)
            self.w_sub.value = s.controller.substeps
            for (group, key), ti in self.w_dep.items():
                ti.value = scenario_mod.toml_value(getattr(getattr(s, group), key))
        finally:
            self.loading = False
        self.tables, self.dep_text, self.source_label = tables, {}, label
        self.schedule()

    # --- the update ---------------------------------------------------------------------
    def schedule(self):
        """One update after the messages now waiting: a drag's many changes coalesce."""
        if not self.pending:
            self.pending = True
            self.doc.add_next_tick_callback(self._update)

    def _dep_items(self):
        return [f"{g}.{k}={v}" for (g, k), v in self.dep_text.items() if v.strip() != ""]

    def _update(self):
        self.pending = False
        self.batching = True
        try:
            self._guard(self._update_now)
        finally:
            self.batching = False
            self._flush_texts()

    def _update_now(self):
        t0, c0 = time.perf_counter(), time.thread_time()
        self.generation += 1
        self.executor.current(self.slot, self.generation)   # a running strip stops
        try:
            s0 = scenario_mod.from_dict(self.tables, "page")
            self._show_conditions(s0)
        except Exception as e:   # noqa: BLE001 - shown by build below
            del e
        try:
            where = (f"{self.source_label}: [mission]"
                     if self.w_mission_kind.value == "the scenario's" else "mission box")
            s, warns, plan, base = build_run(self.tables, self._dep_items(), where)
        except (params.ParameterError, scenario_mod.ScenarioFileError, errors.InputError) as e:
            self._status(f"not run: {e}", bad=True)
            self._clear_check("gains check: none (the settings do not run)",
                              "robustness strip: none (the settings do not run)")
            return
        lib = self.lib_for(s.solver.saturation)
        result, failed = simulate(s, lib)
        self.scenario, self.result, self.plan, self.base = s, result, plan, base
        self.mission_shown = copy.deepcopy(self.tables.get("mission"))
        self.packed.data = {"v": packed_columns(result)}
        self._limits(s)
        self._show_mission(plan, None if failed else result)
        wall = (time.perf_counter() - t0) * 1e3
        cpu = (time.thread_time() - c0) * 1e3
        if failed:
            self._status(f"the run failed: {failed}", bad=True)
        else:
            e = np.abs(result.diag["errors"][-1]).max()
            Ts = s.controller.sample_time
            loop = (f"sampled-data loop, Ts = {Ts:g} s" if Ts is not None else
                    f"continuous loop, {result.stats.get('integrator', '')}")
            self._status(f"ran {s.solver.t_final:g} s ({len(result.t)} samples, {loop}) in "
                         f"{wall:.1f} ms on the server ({cpu:.1f} ms CPU); largest tracking "
                         f"error at the end {e:.3g}", bad=False,
                         more=[f"warning: {w}" for w in warns])
        self._submit_check(s, lib)

    def _show_conditions(self, s):
        self._text("cond_10", _html(condition_10_text(s), None))
        for name, rows in gain_conditions(s).items():
            self._text(f"cond_{name}", "<br>".join(_html(t, ok) for ok, t in rows))

    def _limits(self, s):
        a = s.actuators
        for key, lim in (("u", a.tau_u_max), ("r", a.tau_r_max)):
            for sign in (1, -1):
                sp = self.spans[(key, sign)]
                sp.visible = math.isfinite(lim)
                if math.isfinite(lim):
                    sp.location = sign * lim
        b, L = s.bounds, s.true_loads()
        for comp, sp in self.true_spans.items():
            lo, hi = getattr(b, f"tau_{comp}_min"), getattr(b, f"tau_{comp}_max")
            sp.location = (getattr(L, f"tau_{comp}") - lo) / (hi - lo)

    def _submit_check(self, s, lib):
        """The gains check (about 0.2 s: the Floquet multipliers integrate one period), then
        the robustness strip, in the worker process (Background), started once the settings
        have rested for CHECK_DELAY s, so that they neither delay nor compete with the
        redraws of a drag. Until it is back, the check
        of earlier settings is not shown (cleared once per burst of changes: unchanged values
        are not sent again)."""
        gen = self.generation
        self._clear_check()
        self.doc.add_timeout_callback(lambda: self._start_check(gen, s, lib),
                                      int(CHECK_DELAY * 1000))

    def _start_check(self, gen, s, lib):
        if gen != self.generation:      # a newer change came: its own check follows
            return
        del lib                         # the worker process loads its own
        bg = self.executor
        bg.current(self.slot, gen)

        def later(show, fail):
            def done(result, error):
                if error is not None:
                    result = fail(error)
                if result is None or self.closed:   # a newer change came first, or gone
                    return
                try:
                    self.doc.add_next_tick_callback(lambda: self._guard(show, gen, *result))
                except Exception:   # noqa: BLE001 - the page closed meanwhile: no one to tell
                    if not self.closed:
                        raise
            return done
        bg.submit(background_check, self.slot, gen, s, done=later(
            self._show_check, lambda e: (f"gains check failed: {e}", None)))
        bg.submit(background_strip, self.slot, gen, s, done=later(
            self._show_strip, lambda e: (html.escape(f"robustness strip failed: {e}"),)))

    def _close(self):
        """The browser left: the page's jobs in the worker stop, its slot is free again."""
        self.closed = True
        self.generation += 1
        self.executor.current(self.slot, self.generation)
        self.executor.release(self.slot)

    def _clear_check(self, why=CHECK_WAITING, strip_why=STRIP_WAITING):
        self._text("gains_check", why)
        self._text("robustness_strip", strip_why)
        if len(self.eig.data["re"]):
            self.eig.data = {"re": [], "im": []}

    def _show_strip(self, gen, html_):
        if gen == self.generation:
            self._text("robustness_strip", html_)

    def _show_check(self, gen, text, eig):
        if gen != self.generation:
            return
        self._text("gains_check", text)
        eig = [complex(z) for z in eig or [] if np.isfinite(complex(z))]
        self.eig.data = {"re": [z.real for z in eig], "im": [z.imag for z in eig]}
        if eig:
            for rng, vals in ((self.f_eig.x_range, [z.real for z in eig] + [0.0]),
                              (self.f_eig.y_range, [z.imag for z in eig])):
                lo, hi = min(vals), max(vals)
                pad = 0.05 * (hi - lo) if hi > lo else max(abs(lo), 1.0)
                rng.update(start=lo - pad, end=hi + pad)

    def _status(self, text, bad, more=()):
        self._text("status", "<br>".join([_html(text, not bad)] + [_html(m, None) for m in more]))

    def _show_error(self, e):
        if isinstance(e, (params.ParameterError, scenario_mod.ScenarioFileError,
                          errors.InputError)):
            self._status(f"refused: {e}", bad=True)
        else:
            logging.getLogger("odin.app").exception("internal error")
            self._status(f"internal error {type(e).__name__}: {e} (the page keeps its last "
                         "run; please report it)", bad=True)

    # --- export -------------------------------------------------------------------------
    def _export_name(self):
        name = self.w_export_name.value
        if not isinstance(name, str) or not NAME_RE.fullmatch(name) or "." in name:
            raise AppError(f"export name {str(name)[:80]!r}: only letters, digits, _ and - "
                           "(at most 64)")
        if self.scenario is None:
            raise AppError("nothing to export: the current settings do not run")
        return name

    def _on_export_toml(self, event=None):
        def go():
            name = self._export_name()
            if self.plan is None:
                path = export_toml(self.folder, name, self.scenario)
            else:   # the settings before the mission and its table: odin sim applies it
                path = export_toml(self.folder, name, self.base, self.mission_shown)
            self.w_export_status.text = _html(f"wrote {path}", True)
        self._guard_export(go)

    def _on_export_png(self, event=None):
        def go():
            from . import render
            name = self._export_name()
            path = export_png(self.folder, name, self.result,
                              render.title(self.scenario, self.source_label))
            self.w_export_status.text = _html(f"wrote {path}", True)
        self._guard_export(go)

    def _guard_export(self, fn):
        try:
            fn()
        except (KeyboardInterrupt, SystemExit):
            raise
        except OSError as e:
            self.w_export_status.text = _html(f"export failed: {e.strerror or e}: "
                                              f"{e.filename or ''}", False)
        except Exception as e:   # noqa: BLE001
            self.w_export_status.text = _html(f"export refused: {e}", False)


def _html(text, ok):
    colour = {True: "#1a7f37", False: "#cf222e", None: "#333"}[ok]
    return f'<span style="color:{colour}">{html.escape(str(text))}</span>'


# ----------------------------------------------------------------------------- the server


def require_bokeh():
    """The InputError naming the extra when Bokeh is not installed (odin app checks it before
    it writes anything)."""
    import importlib.util
    if importlib.util.find_spec("bokeh") is None:
        raise errors.InputError("odin app needs the extra 'app' (Bokeh), which is not "
                                f"installed: {errors.install_extra('app')}")


def serve(host, port, folder, initial=None, backend="auto", ready=None):
    """Serve the page until Ctrl-C; call ``ready(url)`` once listening. The gains check and
    the robustness strip run in a worker process started by multiprocessing's "spawn", which
    imports the main module again: a script that calls serve() itself must do so under
    ``if __name__ == "__main__":`` (the commands `odin app` and `python -m odin app` do)."""
    try:
        from bokeh.application import Application
        from bokeh.application.handlers.function import FunctionHandler
        from bokeh.server.server import BaseServer
        from bokeh.server.tornado import BokehTornado
        from bokeh.server.util import bind_sockets
        from tornado.httpserver import HTTPServer
        from tornado.ioloop import IOLoop
    except ImportError as e:
        raise errors.InputError(f"odin app needs the extra 'app' (Bokeh): "
                                f"{errors.install_extra('app')} ({e})") from None
    libs, lock = {}, threading.Lock()

    def lib_for(saturation):
        with lock:
            if saturation not in libs:
                try:
                    libs[saturation] = loader.library(saturation, backend)
                except (ValueError, FileNotFoundError) as e:
                    raise AppError(str(e)) from None
            return libs[saturation]

    lib_for(params.Solver().saturation)     # compile (or load) before the first page
    executor = Background(backend)

    def make_doc(doc):
        Page(doc, folder, initial, lib_for, executor)

    try:
        sockets, port = bind_sockets(host, port)
    except OSError as e:
        raise errors.InputError(f"--host {host} --port {port}: cannot listen there "
                                f"({e.strerror or e})") from None
    url_host = f"[{host}]" if ":" in host else host
    origin = f"{url_host}:{port}"
    loop = IOLoop.current()
    app = BokehTornado({"/": Application(FunctionHandler(make_doc))},
                       extra_websocket_origins=[origin] + (
                           [f"localhost:{port}"] if host in ("127.0.0.1", "localhost") else []),
                       websocket_max_message_size_bytes=MAX_MESSAGE_BYTES,
                       absolute_url=f"http://{origin}", redirect_root=True)
    http = HTTPServer(app, xheaders=False)
    http.add_sockets(sockets)
    server = BaseServer(loop, app, http)
    server.start()
    url = f"http://{origin}/"
    # Python runs a signal's handler in the main thread once it next executes: a Ctrl-C that
    # the kernel gives to another thread of the process would wait for the loop's next event
    # (Bokeh's own timers: tens of seconds). Waking the loop four times a second bounds that.
    from tornado.ioloop import PeriodicCallback
    PeriodicCallback(lambda: None, 250).start()
    if ready is not None:
        ready(url)
    try:
        loop.start()
    finally:
        server.stop()
        server.unlisten()
        executor.close()
    return url


class _OneLine(logging.Formatter):
    """What Bokeh and Tornado log (a refused or malformed message from a browser, say) as one
    line on stderr, the exception named but never its traceback."""

    def format(self, record):
        msg = record.getMessage().strip().splitlines()
        line = msg[0] if msg else ""
        if record.exc_info and record.exc_info[1] is not None:
            e = record.exc_info[1]
            text = str(e).strip().splitlines()
            line += f": {type(e).__name__}" + (f": {text[0][:200]}" if text else "")
        return f"odin app: {record.levelname.lower()}: {line}"


def quiet_logs():
    """Warnings and errors of the server as one line each (_OneLine); no access log."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_OneLine())
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(logging.WARNING)
    for name in ("bokeh", "tornado"):
        logging.getLogger(name).setLevel(logging.WARNING)
    logging.getLogger("tornado.access").setLevel(logging.ERROR)


# ----------------------------------------------------------------------------- the browser
# Driving the page in headless Chromium (tests/test_app.py, bench/app_latency.py): the
# system's chromium through Playwright, never a browser Playwright would download.

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync")


def browser_missing():
    """Why the page cannot be driven in a browser here (None when it can)."""
    import importlib.util
    for mod, extra in (("bokeh", "app"), ("playwright", "app")):
        if importlib.util.find_spec(mod) is None:
            return f"{mod} is not installed ({errors.install_extra(extra)})"
    if not os.access(CHROMIUM, os.X_OK):
        return f"{CHROMIUM} is missing (apt-get install chromium chromium-driver)"
    return None


def launch_browser(playwright, workdir, width=1750, height=1500):
    """A headless Chromium context with a fresh profile in ``workdir``. Started through a
    two-line wrapper that lifts the soft address-space limit the test suite sets (Chromium
    reserves far more address space than it uses, and fails to start under the cap)."""
    workdir = pathlib.Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    wrapper = workdir / "chromium.sh"
    wrapper.write_text(f'#!/bin/sh\nulimit -S -v unlimited 2>/dev/null\nexec {CHROMIUM} "$@"\n')
    wrapper.chmod(0o755)
    profile = workdir / "profile"
    return playwright.chromium.launch_persistent_context(
        str(profile), executable_path=str(wrapper), headless=True,
        args=list(CHROMIUM_ARGS),
        viewport={"width": width, "height": height}, timeout=60_000)


class Running:
    """``odin app`` in a subprocess (the real command line): ``url`` once it listens,
    ``stderr_lines`` what it said on stderr; ``interrupt()`` sends Ctrl-C and returns (exit
    code, what it said on stderr after that)."""

    def __init__(self, folder, *args, timeout=120):
        import subprocess
        import queue
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "odin", "app", "--out", str(folder), *args],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        lines, self.stderr_lines = queue.Queue(), []
        threading.Thread(target=lambda: [lines.put(x) for x in self.proc.stdout],
                         daemon=True).start()
        self._err = threading.Thread(target=lambda: self.stderr_lines.extend(self.proc.stderr),
                                     daemon=True)
        self._err.start()
        try:
            first = lines.get(timeout=timeout)
        except queue.Empty:
            self.proc.kill()
            raise RuntimeError(f"odin app printed no address within {timeout} s") from None
        m = re.search(r"http://\S+/", first)
        if not m:
            self.proc.kill()
            raise RuntimeError(f"odin app said {first!r}")
        self.url = m.group(0)
        self.first_line = first

    def interrupt(self, timeout=30):
        import signal
        import subprocess
        before = len(self.stderr_lines)
        self.proc.send_signal(signal.SIGINT)
        try:
            rc = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            rc = None
        self._err.join(timeout=10)
        return rc, "".join(self.stderr_lines[before:])

    def close(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


if __name__ == "__main__":
    errors.not_a_command("odin.app", "odin app")
