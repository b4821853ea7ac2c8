"""Property-based fuzzing of the command lines through the error boundary (Hypothesis).

Generated scenario files (valid and invalid values, unknown keys, wrong types, NaN and inf,
garbage bytes, a directory) and generated command lines of sim, montecarlo, lyapunov and
gains check run in-process through odin.errors.run; every departure key (--departure) and
--draw ranges get hostile values (0, negative, 1e16, 1e300, NaN, inf, words, 2^64), and a run
that starts must have had every value inside the bounds of docs/reliability.md. For every
input: no traceback, the exit code is 0, 1 or 2, a rejected input (2) gets an error line that names an option, a parameter or the file, a
failed run (1) an error line, and no output folder is left half-written (a metadata.json
always describes files that are all there, whole; no staging folder stays behind).

The profile is derandomized (the same examples on every run, so CI is deterministic), with no
deadline, and small: the runs are short (t_final <= 1 s) and the example counts low.
"""
import contextlib
import dataclasses
import io
import json
import math
import pathlib
import tempfile
import warnings

from hypothesis import HealthCheck, event, example, given, settings, strategies as st

from odin import errors, lyapunov, montecarlo, params, sim
from odin.commands import lyapunov as lyapunov_cmd
from odin.commands import montecarlo as montecarlo_cmd
from odin.commands import sim as sim_cmd

PROFILE = dict(derandomize=True, deadline=None, database=None,
               suppress_health_check=[HealthCheck.too_slow])

GROUPS = {f.name: [g.name for g in dataclasses.fields(f.type if isinstance(f.type, type)
                                                       else getattr(params, f.type))]
          for f in dataclasses.fields(params.Scenario)}
PARAMETER_NAMES = {k for keys in GROUPS.values() for k in keys} | set(GROUPS) | {
    "tau_ud", "tau_El", "tau_Eu", "tau_Ev", "tau_Er", "varpi0"}

def mostly(draw, valid, invalid, odds=4):
    """A valid choice ``odds`` times in ``odds + 1``, else an invalid one."""
    return draw(st.sampled_from(valid if draw(st.integers(0, odds)) else invalid))


# --- scenario files --------------------------------------------------------------------------

numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, 1.0, -1.0, 0.5, 2.0, 600.0, 1875.0, 1e-13, 1e308, 12.0]),
    st.integers(-10**6, 10**6))
values = st.one_of(
    numbers, st.booleans(), st.text(max_size=4),
    st.lists(numbers, max_size=4),
    st.lists(st.lists(numbers, min_size=2, max_size=2), max_size=3))


DEFAULTS = {g: dataclasses.asdict(getattr(params.fast(), g)) for g in GROUPS}


@st.composite
def a_value(draw, default):
    """A value for a key whose default is ``default``: mostly of the right type and near it,
    sometimes NaN, inf, huge, negative, zero, or of the wrong type."""
    if draw(st.integers(0, 3)) == 0:
        return draw(values)
    if default is None:                 # an optional number (e.g. controller.sample_time)
        return draw(st.sampled_from([0.05, 0.01, 0.0, -1.0, 1e9]))
    if isinstance(default, str):
        return draw(st.sampled_from({"feedback": ["of", "sf"], "plant": ["reduced", "full"],
                                     "sigma": ["tanh", "algebraic"],
                                     "observer_init": ["centre", "zero"]}.get(
                                         "x", ["of", "sf", "tanh", "zero", "full"])))
    if isinstance(default, (list, tuple)):
        if default and isinstance(default[0], (list, tuple)):
            return [[draw(st.sampled_from([0.0, 5.0, 12.0, 30.0])) + k,
                     draw(st.sampled_from([10.0, 1875.0, 2000.0]))] for k in range(
                         draw(st.integers(0, 3)))]
        return [draw(a_value(x)) for x in default]
    if isinstance(default, int):
        return draw(st.sampled_from([default, 1, 0, -1, 10**9]))
    factor = draw(st.sampled_from([1.0, 0.5, 2.0, 1.1, -1.0, 0.0, 1e3]))
    return default * factor


@st.composite
def scenario_tables(draw):
    data = {}
    if draw(st.booleans()):
        data["preset"] = mostly(draw, ["paper", "fast"], ["slow", 3])
    for group in draw(st.lists(st.sampled_from(sorted(GROUPS) + ["gainz"]), max_size=3,
                               unique=True)):
        if draw(st.integers(0, 9)) == 0:
            data[group] = draw(numbers)          # a value where a table belongs
            continue
        keys = GROUPS.get(group, ["k1"]) + ["bogus_key"]
        data[group] = {k: draw(a_value(DEFAULTS.get(group, {}).get(k, 1.0))) for k in draw(
            st.lists(st.sampled_from(keys), min_size=1, max_size=3, unique=True))}
    return data


def _toml(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else
                                            "-inf" if v == -math.inf else repr(v))
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    return "[" + ", ".join(_toml(x) for x in v) + "]"


def write_toml(data, path):
    lines = [f"preset = {_toml(data['preset'])}"] if "preset" in data else []
    tables = []
    for g, table in data.items():
        if g == "preset":
            continue
        if isinstance(table, dict):
            tables.append(f"[{g}]\n" + "".join(f"{k} = {_toml(v)}\n" for k, v in table.items()))
        else:
            lines.append(f"{g} = {_toml(table)}")
    path.write_text("\n".join(lines) + "\n" + "\n".join(tables))


scenario_files = st.one_of(
    scenario_tables().map(lambda d: ("toml", d)),
    st.sampled_from([("bytes", b"\xff\xfe[gains]\n"), ("bytes", b"[gains\n"),
                     ("bytes", b"a = " + b"[" * 3000 + b"]" * 3000), ("dir", None),
                     ("missing", None)]))


def _materialize(kind, content, folder):
    path = folder / "scenario.toml"
    if kind == "toml":
        write_toml(content, path)
    elif kind == "bytes":
        path.write_bytes(content)
    elif kind == "dir":
        path.mkdir()
    return path


# --- running through the boundary ------------------------------------------------------------

def run_cli(main, argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), \
            warnings.catch_warnings():
        warnings.simplefilter("ignore")          # load-outside-bounds warnings only inform
        rc = errors.run(main, argv)
    return rc, out.getvalue(), err.getvalue()


def _tokens(argv, path=None, data=None):
    """What an error line may name: the options given, every parameter, the file."""
    toks = {a for a in argv if a.startswith("-")} | PARAMETER_NAMES
    toks |= {a.lstrip("-").replace("-", "_") for a in argv if a.startswith("--")}
    if path is not None:
        toks.add(str(path))
    return toks


def check_outcome(rc, out, err, argv, out_dir, existed, path=None):
    assert "Traceback" not in out + err, err
    assert rc in (0, 1, 2), (rc, err)
    event(f"exit {rc}")
    error_lines = [l for l in err.splitlines() if "error:" in l]
    if rc == 2:
        assert error_lines, err
        assert any(t in l for l in error_lines for t in _tokens(argv, path)), err
        if not existed:
            assert not out_dir.exists(), "bad input created the output folder"
    if rc == 1:
        assert error_lines, err
    parent = out_dir.parent
    assert not [p.name for p in parent.iterdir() if ".tmp-" in p.name or ".probe-" in p.name]
    for d in (out_dir, out_dir.with_name(out_dir.name + ".incomplete")):
        meta = d / "metadata.json"
        if d.is_dir() and meta.exists():
            m = json.loads(meta.read_text())
            assert isinstance(m["complete"], bool)
            for name, info in m["files"].items():
                assert (d / name).stat().st_size == info["bytes"], name
    if rc == 0 and out_dir.is_dir():
        assert json.loads((out_dir / "metadata.json").read_text())["complete"] is True


# --- odin.sim --------------------------------------------------------------------------------

T_FINAL = (["0.2", "0.5", "1"], ["0", "-1", "nan", "inf", "abc", "1e12"])
DT = (["0.1", "0.05", "0.25"], ["0", "1e-12", "nan", "x", "2"])
OPTIONAL = {
    "--preset": (["paper", "fast"], ["bogus"]), "--feedback": (["output", "state"], ["xx", "of"]),
    "--plant": (["reduced", "full"], ["mixed"]), "--saturation": (["tanh", "algebraic"], ["erf"]),
    "--observer-init": (["centre", "zero"], ["middle"]),
    "--rtol": (["1e-8", "1e-6"], ["1", "nan", "0", "1e-20", "x"]),
    "--atol": (["1e-8", "1e-10"], ["-1", "inf"]),
    "--backend": (["auto", "compiled", "serialized"], ["gpu"]), "--bogus": (["1"], ["1"]),
}


@st.composite
def sim_command_lines(draw):
    argv = ["--t-final", mostly(draw, *T_FINAL), "--dt", mostly(draw, *DT), "--no-plot"]
    for opt in draw(st.lists(st.sampled_from(sorted(OPTIONAL)), max_size=3, unique=True)):
        if opt == "--bogus" and draw(st.integers(0, 3)):
            continue
        argv += [opt, mostly(draw, *OPTIONAL[opt])]
    return argv


VALID_ARGV = ["--t-final", "0.5", "--dt", "0.1", "--no-plot"]


@settings(max_examples=60, **PROFILE)
@example(argv=VALID_ARGV, scenario=None, out_kind="new")       # each unreadable file, always
@example(argv=VALID_ARGV, scenario=("bytes", b"\xff\xfe[gains]\n"), out_kind="new")
@example(argv=VALID_ARGV, scenario=("bytes", b"[gains\n"), out_kind="existing")
@example(argv=VALID_ARGV, scenario=("bytes", b"a = " + b"[" * 3000 + b"]" * 3000),
         out_kind="new")
@example(argv=VALID_ARGV, scenario=("dir", None), out_kind="new")
@example(argv=VALID_ARGV, scenario=("missing", None), out_kind="new")
@example(argv=VALID_ARGV, scenario=("toml", {"reference": {"tau_rd_steps": [
    [0.0, 0.0], [0.2, 16.0], [0.2 + 1e-13, 10.0]]}}), out_kind="new")
@given(argv=sim_command_lines(), scenario=st.one_of(st.none(), scenario_files),
       out_kind=st.sampled_from(["new", "new", "existing", "file"]))
def test_fuzz_sim(argv, scenario, out_kind):
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        path = None
        event(f"scenario {scenario[0] if scenario else None}")
        if scenario is not None:
            path = _materialize(*scenario, tmp)
            argv = argv + ["--scenario", str(path)]
        out_dir = tmp / "out"
        if out_kind == "existing":
            out_dir.mkdir()
        elif out_kind == "file":
            out_dir.write_text("x")
        rc, out, err = run_cli(sim_cmd.main, argv + ["--out", str(out_dir)])
        if out_kind == "file":      # refused before any work, the file untouched
            assert rc == 2 and "Traceback" not in out + err, err
            assert out_dir.read_text() == "x"
            return
        check_outcome(rc, out, err, argv, out_dir, out_kind == "existing", path)
        if scenario is not None and scenario[0] != "toml":   # unreadable files: bad input
            assert rc == 2, err


# --- odin.montecarlo and odin.lyapunov --------------------------------------------------------

@st.composite
def mc_command_lines(draw):
    def pick(valid, invalid):
        return mostly(draw, valid, invalid, odds=6)
    return ["-n", pick(["1", "2", "3"], ["0", "-3", "x", "20000000"]),
            "--horizon", pick(["0.5", "1"], ["0", "nan", "inf"]),
            "--dt", pick(["0.5", "0.25"], ["0", "2", "nan"]),
            "--rtol", pick(["1e-6", "1e-8"], ["1", "nan", "0"]),
            "--radius", pick(["5", "50"], ["0", "nan", "inf"]),
            "--chunk", pick(["1", "2"], ["0"]), "--seed", pick(["0", "3"], ["-1", "x"]),
            "--worst", pick(["1", "0"], ["-1"]), "--no-progress"]


@settings(max_examples=14, **PROFILE)
@given(argv=mc_command_lines())
def test_fuzz_montecarlo(argv):
    with tempfile.TemporaryDirectory() as tmp:
        out_dir = pathlib.Path(tmp) / "mc"
        rc, out, err = run_cli(montecarlo_cmd.main, argv + ["--out", str(out_dir)])
        check_outcome(rc, out, err, argv, out_dir, False)


@st.composite
def lyapunov_command_lines(draw):
    def pick(valid, invalid):
        return mostly(draw, valid, invalid)
    argv = ["-n", pick(["5", "20"], ["0", "x"]), "--radius", pick(["1", "10"], ["0", "nan"]),
            "--scales", pick(["1", "1,0.1"], ["0", "nan", "0.1,x", "inf"]),
            "--seed", pick(["1", "2"], ["-1"])]
    if draw(st.booleans()):
        argv += ["--rho1", pick(["1", "2.5"], ["nan", "-1", "1e308"])]
    if draw(st.booleans()):
        argv += ["--preset", pick(["paper", "fast"], ["nope"])]
    return argv


@settings(max_examples=10, **PROFILE)
@given(argv=lyapunov_command_lines())
def test_fuzz_lyapunov(argv):
    rc, out, err = run_cli(lyapunov_cmd.main, argv)
    assert "Traceback" not in out + err, err
    assert rc in (0, 1, 2)
    if rc == 2:
        lines = [l for l in err.splitlines() if "error:" in l]
        assert lines and any(t in l for l in lines for t in _tokens(argv)), err


# --- the departure keys (--departure) and the Monte Carlo's ranges (--draw) -------------------

DEPARTURE_TABLES = ("sensors", "actuators", "sea", "model_error")
DEPARTURE_KEYS = [(g, k) for g in DEPARTURE_TABLES for k in GROUPS[g]]
HOSTILE = ["0", "-1", "1e15", "-1e15", "1e16", "1e300", "-1e300", "nan", "inf", "-inf", "1e-300",
           "abc", str(2 ** 64), "1.5", "[1, 2]"]


def _departure_value(draw, group, key):
    default = DEFAULTS[group][key]
    if isinstance(default, str):
        return mostly(draw, ['"jonswap"', '"pm"'], ['"flat"', "1"])
    if not draw(st.integers(0, 2)):
        return draw(st.sampled_from(HOSTILE))
    if isinstance(default, int):
        return draw(st.sampled_from(["1", "7", "64", str(default)]))
    factor = draw(st.sampled_from([0.5, 1.0, 2.0, 0.1]))
    return repr(default * factor if default not in (0.0, math.inf) else factor)


@st.composite
def departure_command_lines(draw):
    argv = ["--t-final", "0.5", "--dt", "0.1", "--no-plot",
            "--sample-time", mostly(draw, ["0.1", "0.05"], ["0", "-1", "nan", "1e-12"], odds=8)]
    if draw(st.booleans()):
        argv += ["--plant", "full"]
    for group, key in draw(st.lists(st.sampled_from(DEPARTURE_KEYS + [("sea", "bogus")]),
                                    min_size=1, max_size=3, unique=True)):
        value = _departure_value(draw, group, key) if key != "bogus" else "1"
        argv += ["--departure", f"{group}.{key}={value}"]
    return argv


def _in_bounds(group, key, text):
    """The README's bound on a value a run accepted: a number at most 1e15 in magnitude
    (an actuator limit may be inf), a seed or count a whole number >= 0."""
    import tomllib
    try:
        v = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return False
    if key in ("seed", "components"):
        return isinstance(v, int) and not isinstance(v, bool) and 0 <= v < 2 ** 63
    if key == "spectrum":
        return v in params.SPECTRA
    if group == "actuators" and key != "lag" and v == math.inf:
        return True
    return isinstance(v, (int, float)) and math.isfinite(v) and abs(v) <= params.MAX_MAGNITUDE


@settings(max_examples=50, **PROFILE)
@example(argv=["--t-final", "0.5", "--dt", "0.1", "--no-plot", "--sample-time", "0.1",
               "--departure", "sensors.seed=-1"])
@example(argv=["--t-final", "0.5", "--dt", "0.1", "--no-plot", "--sample-time", "0.1",
               "--plant", "full", "--departure", "sea.Hs=1", "--departure", "sea.Tp=1e-300"])
@example(argv=["--t-final", "0.5", "--dt", "0.1", "--no-plot", "--sample-time", "0.1",
               "--departure", "sensors.bias_x=1e300"])
@given(argv=departure_command_lines())
def test_fuzz_departures(argv):
    """Every departure key with hostile values: a run that starts (exit 0 or 1) had every
    value inside the README's bounds; a refused one (2) names the key."""
    with tempfile.TemporaryDirectory() as tmp:
        out_dir = pathlib.Path(tmp) / "out"
        rc, out, err = run_cli(sim_cmd.main, argv + ["--out", str(out_dir)])
        check_outcome(rc, out, err, argv, out_dir, False)
        assert "internal error" not in err, err        # validation first, or a mapped error
        if rc in (0, 1):
            given_values = [a.split("=", 1) for a in argv[argv.index("--no-plot"):]
                            if "=" in a]
            for name, text in given_values:
                group, key = name.split(".")
                assert _in_bounds(group, key, text), (name, text, rc, err)


@st.composite
def draw_command_lines(draw):
    argv = ["-n", "2", "--chunk", "2", "--t-final", "0.5", "--dt", "0.5", "--no-progress",
            "--no-plot", "--sample-time", "0.1"]
    valid, hostile = ["0.5", "1", "2"], ["0", "-1", "1e15", "1e16", "1e300", "nan", "inf", "x"]
    for group, key in draw(st.lists(st.sampled_from(
            [gk for gk in DEPARTURE_KEYS if gk[0] != "sea"] + [("sensors", "seed")]),
            min_size=1, max_size=2, unique=True)):
        lo, hi = mostly(draw, valid, hostile, odds=2), mostly(draw, valid, hostile, odds=2)
        argv += ["--draw", f"{group}.{key}={lo}:{hi}"]
    return argv


@settings(max_examples=24, **PROFILE)
@example(argv=["-n", "3", "--t-final", "0.5", "--dt", "0.5", "--no-progress", "--no-plot",
               "--sample-time", "0.1", "--draw", "sensors.sigma_x=-1:1"])
@given(argv=draw_command_lines())
def test_fuzz_draws(argv):
    """--draw ranges with hostile ends: a sweep that ran only ran valid scenarios (every drawn
    value in summary.csv is within the bound and its run validates); a refused one (2) before
    any row was written names the --draw."""
    with tempfile.TemporaryDirectory() as tmp:
        out_dir = pathlib.Path(tmp) / "mc"
        rc, out, err = run_cli(montecarlo_cmd.main, argv + ["--out", str(out_dir)])
        check_outcome(rc, out, err, argv, out_dir, False)
        assert "internal error" not in err, err
        if rc == 2:
            assert "--draw" in err, err
        if rc == 0:
            import csv
            rows = list(csv.DictReader(open(out_dir / "summary.csv")))
            base = params.fast(t_final=0.5, dt=0.5).replace(controller={"sample_time": 0.1})
            names = [a.split("=")[0] for a in argv if a.count(".") and "=" in a]
            for row in rows:
                for name in names:
                    group, key = name.split(".")
                    v = float(row[name])
                    assert math.isfinite(v) and abs(v) <= params.MAX_MAGNITUDE, (name, v)
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        params.validate(base.replace(**{group: {key: v}}))


@settings(max_examples=8, **PROFILE)
@example(scenario=("dir", None))
@example(scenario=("toml", {"gains": {"k21": 1e300}}))
@given(scenario=scenario_files)
def test_fuzz_gains_check(scenario):
    """odin gains check on generated scenario files, through the `odin` command line."""
    from odin import cli
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        path = _materialize(*scenario, tmp)
        out_dir = tmp / "out"
        argv = ["gains", "check", "--scenario", str(path), "--out", str(out_dir)]
        rc, out, err = run_cli(cli.main, argv)
        check_outcome(rc, out, err, argv, out_dir, False, path)
        assert "internal error" not in err, err


# --- missions and every command's parser -------------------------------------------------------

def _toml_value(v):
    """A TOML literal of a Python value (numbers, NaN, inf, bools, strings, nested lists)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else
                                            "-inf" if v == -math.inf else repr(v))
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    return "[" + ", ".join(_toml_value(x) for x in v) + "]"


coords = st.one_of(st.floats(-300, 300), st.sampled_from([0.0, 1e300, math.nan, math.inf]))
MISSION_KEYS = {"speeds": st.lists(st.one_of(st.floats(0.5, 5), st.sampled_from(
                    [0.0, -1.0, 1e9, math.nan])), max_size=5),
                "speed": st.one_of(st.floats(0.5, 5), st.sampled_from([0.0, -3.0, math.inf])),
                "acceptance_radius": st.sampled_from([5.0, 0.0, -1.0, 1e6, math.nan]),
                "loiter_radius": st.sampled_from([25.0, 0.1, -5.0, math.inf]),
                "loiter_time": st.sampled_from([10.0, 0.0, -1.0, 1e12]),
                "lookahead": st.sampled_from([10.0, 0.0, math.nan]),
                "tau_rd_max": st.sampled_from([30.0, 0.0, 1e16]),
                "guidance_period": st.sampled_from([0.05, 0.0, 1e-9, 10.0]),
                "bogus_key": st.just(1.0), "name": st.sampled_from(["m", 3.0])}


@st.composite
def mission_tables(draw):
    """[mission] tables: waypoints (few, repeated, non-finite, too close) or a pattern with
    good and bad parameters, plus some of the other keys with hostile values."""
    table = {}
    if draw(st.booleans()):
        n = draw(st.integers(0, 5))
        wps = [[draw(coords), draw(coords)] for _ in range(n)]
        if n and draw(st.integers(0, 3)) == 0:
            wps.append(list(wps[-1]))                       # a repeated waypoint
        table["waypoints"] = wps if draw(st.integers(0, 5)) else "[[0, 0]]"
    else:
        kind = draw(st.sampled_from(["lawnmower", "racetrack", "circle", "spiral"]))
        pat = {"type": kind}
        for k in draw(st.lists(st.sampled_from(["length", "width", "spacing", "radius",
                                                "laps", "points", "x0", "wobble"]),
                               max_size=3, unique=True)):
            pat[k] = draw(st.sampled_from([20.0, 60.0, 0.0, -10.0, 1e9, math.nan]))
        table["pattern"] = pat
    for k in draw(st.lists(st.sampled_from(sorted(MISSION_KEYS)), max_size=3, unique=True)):
        table[k] = draw(MISSION_KEYS[k])
    return table


def _mission_toml(table):
    lines = ["[mission]"]
    pattern = table.get("pattern")
    for k, v in table.items():
        if k != "pattern":
            lines.append(f"{k} = {v if isinstance(v, str) and v.startswith('[') else _toml_value(v)}")
    if pattern is not None:
        lines.append("[mission.pattern]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in pattern.items()]
    return "\n".join(lines) + "\n"


@settings(max_examples=25, **PROFILE)
@example(table={"waypoints": [[0.0, 0.0], [60.0, 0.0]], "speed": 3.0, "loiter_time": 10.0})
@example(table={"waypoints": [[0.0, 0.0]]})
@example(table={"waypoints": [[0.0, 0.0], [0.0, 0.0]]})
@example(table={"waypoints": [[0.0, 0.0], [math.nan, 1.0]]})
@example(table={"pattern": {"type": "lawnmower", "spacing": -10.0}})
@given(table=mission_tables())
def test_fuzz_mission(table):
    """odin sim --mission FILE with generated missions: a mission is flown or refused with one
    line naming the waypoint, leg or key (exit 2), never an internal error."""
    from odin import cli
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        path = tmp / "mission.toml"
        path.write_text(_mission_toml(table))
        out_dir = tmp / "out"
        argv = ["sim", "--preset", "fast", "--mission", str(path), "--dt", "0.5", "--no-plot",
                "--out", str(out_dir)]
        rc, out, err = run_cli(cli.main, argv)
        names = set(table) | set(table.get("pattern", {})) | {"waypoint", "leg", "mission",
                                                              "speed", "(10)", "(47)"}
        assert "internal error" not in err, err
        check_outcome(rc, out, err, argv + [f"--{n}" for n in names], out_dir, False, path)
        event("flown" if rc == 0 else f"exit {rc}")


def _parser_of(command):
    from odin import cli
    p = cli.build_parser()
    sub = next(a for a in p._actions if isinstance(a, type(p._subparsers._group_actions[0])))
    sp = sub.choices[command.split()[0]]
    if " " in command:
        subsub = next(a for a in sp._actions if hasattr(a, "choices") and isinstance(
            a.choices, dict))
        sp = subsub.choices[command.split()[1]]
    return p, sp


def _all_commands():
    from odin import cli
    p = cli.build_parser()
    sub = next(a for a in p._actions if hasattr(a, "choices") and isinstance(a.choices, dict))
    out = []
    for name, sp in sub.choices.items():
        subsub = [a for a in sp._actions if hasattr(a, "choices") and isinstance(a.choices, dict)]
        out += [f"{name} {s}" for s in subsub[0].choices] if subsub else [name]
    return sorted(out)


ALL_COMMANDS = _all_commands()
TOKENS = ["1", "0", "-1", "nan", "inf", "1e300", "abc", "", "--", "-", "=", "output", "state",
          "of", "paper", "fast", "x=1", "k21=nan", "sensors.seed=-1", "--no-such-option"]


@st.composite
def any_command_line(draw):
    """A command and a few of its own options with generated values (a third of them not the
    option's type), or stray tokens."""
    from odin import cli
    command = draw(st.sampled_from(ALL_COMMANDS))
    _, sp = _parser_of(command)
    opts = sorted({o for a in sp._actions for o in a.option_strings
                   if o.startswith("--") and o not in ("--help", "--version")})
    argv = command.split()
    for o in draw(st.lists(st.sampled_from(opts or ["--out"]), max_size=3, unique=True)):
        argv += [o, draw(st.sampled_from(TOKENS))]
    if draw(st.integers(0, 4)) == 0:
        argv.append(draw(st.sampled_from(TOKENS)))
    return argv


@settings(max_examples=150, **PROFILE)
@given(argv=any_command_line())
def test_fuzz_every_command_parses_or_says_why(argv):
    """Every command's parser (odin.cli, the one every command uses) on generated option
    values: it parses, or refuses in one line naming an option or value (InputError, exit 2);
    never another exception. Parsing only: running each command is the tests above and each
    command's own tests (some take minutes)."""
    from odin import cli
    p = cli.build_parser()
    try:
        cli.parse(p, argv)
        event("parsed")
    except errors.InputError as e:
        msg = str(e)
        assert "\n" not in msg.strip(), msg
        assert msg.startswith("odin"), msg
        event("refused")
    except SystemExit as e:    # argparse's own --help/--version paths only
        assert e.code in (0, None), (argv, e.code)
