"""The `odin` command line: one program, subcommands, one vocabulary of options.

    odin sim | gains {check,tune,table} | montecarlo | lyapunov [options]
    odin --version

Every option that more than one command takes is defined once, in SHARED, with one name, one
meaning and one default; a command adds the ones that apply to it with ``shared(parser, ...)``.
An option another command takes but this one does not is refused by name ("--feedback does
not apply to odin lyapunov"), exit 2.

Adding a command is one line of COMMANDS: the module either provides ``configure(parser)``
(its options) and ``run(args)`` (returns the exit code), or only ``main(argv)``, which then gets
its arguments unparsed. Adding a shared option is one entry of SHARED, plus its name in the
``shared(...)`` call of each command it applies to (and in SOLVER_FIELDS when it sets a field
of params.Solver of the same name, which ``scenario(args)`` then applies).

Exit codes (odin.errors.run, the boundary every entry point goes through): 0 done, 1 the run failed, 2 bad input, 130 interrupted, 143 terminated.
"""
from __future__ import annotations

import argparse
import importlib
import json
import pathlib
import platform
import re
import shlex
import sys
import tomllib

from . import __version__, errors, params

# name: (module, one-line help). The order is the order of `odin --help`.
COMMANDS = {
    "sim": ("odin.commands.sim", "simulate the closed loop (default: the paper's Section 6 run)"),
    "gains": ("odin.commands.gains", "check, tune and compare gain sets"),
    "montecarlo": ("odin.commands.montecarlo", "many random runs: test the global tracking claim"),
    "lyapunov": ("odin.commands.lyapunov", "sample the error space for V4' < 0 (state feedback)"),
    "certificate": ("odin.commands.certificate", "SDP certificate of V4' < 0 near the reference "
                                        "(extra sdp)"),
    "fmu": ("odin.commands.fmu", "build the FMI 2.0 co-simulation FMUs of the controller and the plant "
                                "(extra fmi)"),
    "app": ("odin.commands.app", "the design page in the browser: tune the gains, watch the run "
                        "(extra app)"),
    "compare": ("odin.commands.compare", "the paper's controller against PID-LOS and NMPC, same loop "
                                "and departures (extra compare for the tuning)"),
}

BASE_PRESET = "paper"   # the paper's Section 6 experiment; a command that differs says so
_OLD_FEEDBACK = {**params.OLD_FEEDBACK, "both": "output or state"}
BACKENDS = ("auto", "compiled", "serialized")
_SOLVER = params.Solver()   # the one source of the numeric defaults below


def _sigmas():
    from . import loader
    try:
        m = loader.manifest()
        return tuple(sorted(m["saturations"])), m["default_saturation"]
    except FileNotFoundError:   # reported by the command that needs generated/
        return ("algebraic", "tanh"), _SOLVER.saturation


_SIGMAS, _SIGMA_DEFAULT = _sigmas()


def _shipped():
    """The names of the scenarios shipped with the package (scenarios/*.toml)."""
    from . import mission
    return mission.shipped_scenarios()

def _seed(text):
    """--seed: an integer in [0, 2^63 - 1] (NumPy's SeedSequence takes no negative entropy;
    the seeds are kept as 64-bit integers)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0: got {v}")
    if v > 2 ** 63 - 1:       # sensors.seed's and the sweep's range: named here, as --seed
        raise argparse.ArgumentTypeError(f"must be at most 2^63 - 1: got {v}")
    return v


def _feedback(text):
    """--feedback: 'output' or 'state'; the old spellings are refused naming the new one."""
    if text in _OLD_FEEDBACK:
        raise argparse.ArgumentTypeError(f"{text!r} is no longer accepted: write --feedback "
                                         f"{_OLD_FEEDBACK[text]}")
    return text


def path(text):
    """A file or folder name on the command line: an empty one is refused (pathlib would take
    it for the current folder)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path: give a file or folder name")
    return pathlib.Path(text)


def _gain(text):
    """--gain NAME=VALUE: a field of odin.params.Gains and a number."""
    import dataclasses
    name, eq, val = text.partition("=")
    known = [f.name for f in dataclasses.fields(params.Gains)]
    if name.strip() not in known or not eq:
        raise argparse.ArgumentTypeError(f"--gain takes NAME=VALUE with NAME one of "
                                         f"{', '.join(known)}: got {text!r}")
    try:
        return name.strip(), float(val)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--gain {name}: {val!r} is not a number") from None


# The shared options: dest -> (flags, add_argument keywords). Defaults of None mean "the
# scenario's value"; the help states what that is for both presets.
SHARED = {
    "preset": (("--preset",), dict(
        choices=sorted(params.PRESETS), default=None,
        help="starting parameter set: 'paper' (Section 6 as printed) or 'fast' (K2 = 600 I, "
             "satisfies (47), errors < 1e-3 within 60 s); default %(base)s")),
    "scenario": (("--scenario",), dict(
        metavar="FILE", default=None,
        help="TOML scenario file setting any parameter, or the name of a scenario shipped "
             f"with the package ({', '.join(_shipped())}); not together with --preset")),
    "feedback": (("--feedback",), dict(
        type=_feedback, choices=params.FEEDBACK, default=None,
        help="'output': output feedback, only eta measured (Section 5); 'state': state "
             "feedback (Section 4); default: the scenario's (output)")),
    "gain": (("--gain",), dict(
        type=_gain, action="append", metavar="NAME=VALUE", default=None,
        help="set a gain of the scenario, e.g. k4=16 (repeatable; NAME a field of "
             "odin.params.Gains: k11, k12, k21, k22, k3, k4, beta_u1, beta_r1, the "
             "observer gains kEl1, ...)")),
    "plant": (("--plant",), dict(
        choices=params.PLANTS, default=None,
        help="'reduced': model (7) with the constant loads [loads]; 'full': model (1) with "
             "ocean current, wind and waves [environment]; default: the scenario's (reduced)")),
    "saturation": (("--saturation",), dict(
        choices=_SIGMAS, default=None,
        help=f"the saturation function σ of Definition 3.1 (a folder of generated/): "
             f"{', '.join(_SIGMAS)}; default: the scenario's ({_SIGMA_DEFAULT})")),
    "t_final": (("--t-final",), dict(
        type=float, metavar="S", default=None,
        help=f"duration of a run in s; default: the scenario's ({_SOLVER.t_final:g}); "
             "refused with a mission, whose loiter_time sets the end")),
    "dt": (("--dt",), dict(
        type=float, metavar="S", default=None,
        help=f"output sample period in s (the continuous loop samples the multiples of dt, "
             f"every switch of the commands and t_final; a sampled-data one every "
             f"round(dt / Ts) periods and the last); default: the scenario's ({_SOLVER.dt:g})")),
    "rtol": (("--rtol",), dict(
        type=float, metavar="R", default=None,
        help=f"relative tolerance of the integrator; default: the scenario's ({_SOLVER.rtol:g})")),
    "atol": (("--atol",), dict(
        type=float, metavar="A", default=None,
        help=f"absolute tolerance of the integrator; default: the scenario's ({_SOLVER.atol:g})")),
    "integrator": (("--integrator",), dict(
        choices=params.INTEGRATORS, default=None,
        help="'cvodes': CVODES BDF with the exact Jacobian; 'dop853': the explicit "
             "Dormand-Prince 8(5,3) in C (odin.integrate); 'rodas': Hairer's RODAS, a "
             "Rosenbrock 4(3) method in C on the exact Jacobian (continuous loop only); "
             "'adams': Shampine and Gordon's variable-order Adams-Bashforth-Moulton PECE in C "
             "(continuous loop and montecarlo); 'bdf': SciPy's variable-order BDF (NDF) in C "
             "on the exact Jacobian (continuous loop and montecarlo); "
             "'auto': for the continuous loop "
             "dop853 with output feedback, cvodes for the stiff state-feedback loop; with "
             "--sample-time dop853 on the plant over each period (either feedback; CVODES "
             "with a thruster lag or the full model's sea); default: the scenario's (auto)")),
    "sample_time": (("--sample-time",), dict(
        type=float, metavar="TS", default=None,
        help="run the controller sampled every TS s with its controls held (odin.sampled); "
             "default: the scenario's [controller] sample_time (none: continuous)")),
    "substeps": (("--substeps",), dict(
        type=int, metavar="N", default=None,
        help="RK4 sub-steps of the sampled controller's ODEs per period; default: the "
             "scenario's (1)")),
    # departures from the theory (odin.departures, docs/robustness.md)
    "departure": (("--departure",), dict(
        action="append", metavar="GROUP.KEY=VALUE", default=None,
        help="set a value of a departure table [sensors], [actuators], [sea] or "
             "[model_error], e.g. sensors.sigma_x=0.1, actuators.tau_r_max=100, sea.Hs=1 "
             "(repeatable; needs --sample-time, the sea also --plant full)")),
    "draw": (("--draw",), dict(
        action="append", metavar="GROUP.KEY=LO:HI", default=None,
        help="draw a departure value uniformly in [LO, HI] for each run, e.g. "
             "model_error.d_l=0.7:1.3 (repeatable; adds to the scenario's [draws])")),
    "seed": (("--seed",), dict(
        type=_seed, metavar="S", default=0,
        help="seed of the random draws, an integer in [0, 2^63 - 1] (default 0)")),
    "out": (("--out",), dict(
        type=path, metavar="DIR", default=None,
        help="output folder, created if missing; default out/%(command)s")),
    "format": (("--format",), dict(
        choices=("csv", "netcdf"), default="csv",
        help="the data files: 'csv' (NPZ and CSV, with the units sidecar *.units.csv), "
             "'netcdf' (a netCDF file with CF-style units and long_name attributes and the "
             "scenario as global attributes; extra netcdf); default csv")),
    "no_progress": (("--no-progress",), dict(
        action="store_true", default=False,
        help="no progress on stderr (a bar on a terminal, else a line per 10 percent)")),
    "no_plot": (("--no-plot",), dict(
        action="store_true", default=False, help="write no figure (faster)")),
    "backend": (("--backend",), dict(
        choices=BACKENDS, default="auto",
        help="'compiled': the generated C (needs a C compiler); 'serialized': CasADi's "
             "virtual machine; 'auto': compiled when a compiler exists (default auto)")),
}


# what the solver options of a scenario are called in odin.params.Solver
SOLVER_FIELDS = ("feedback", "plant", "saturation", "t_final", "dt", "rtol", "atol", "integrator")
# ... and of a scenario's [controller] (odin.params.Controller)
CONTROLLER_FIELDS = ("sample_time", "substeps")
_ALL_FLAGS = {f: dest for dest, (flags, _) in SHARED.items() for f in flags}


class _Once(argparse._StoreAction):
    """An option that takes one value, given twice, is refused naming both (argparse keeps the
    last one: `--preset fast --preset paper` ran the paper's)."""

    def __call__(self, parser, namespace, values, option_string=None):
        given = namespace.__dict__.setdefault("_given_once", {})
        if option_string is not None and self.dest in given:
            flag, first = given[self.dest]
            raise errors.InputError(f"{parser.prog}: {option_string} is given twice ({flag} "
                                    f"{first}, {option_string} {values}); give it once")
        given[self.dest] = (option_string, values)
        setattr(namespace, self.dest, values)


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors raised as errors.InputError (exit 2 through the boundary),
    every option spelled in full (a prefix such as --t-fin is refused: it would change meaning
    when an option is added) and an option of one value refused when given twice."""

    def __init__(self, *args, **kw):
        kw.setdefault("allow_abbrev", False)
        super().__init__(*args, **kw)
        self.register("action", None, _Once)
        self.register("action", "store", _Once)

    def error(self, message):
        raise errors.InputError(f"{self.prog}: {message} (see {self.prog} --help)")


# what --seed seeds in a single run: the departures' draws (sensor noise, the sea), unless
# --departure sets their seeds itself
SEED_DEPARTURES = ("seed of the departures' random draws (sets sensors.seed and sea.seed, "
                   "unless --departure sets them), an integer >= 0; default: the scenario's "
                   "(0)")


def shared(parser, *names, base=BASE_PRESET, base_note="", seed_note="", defaults=None):
    """Add the shared options ``names`` (keys of SHARED) to ``parser``. ``base``: the preset
    used when neither --preset nor --scenario is given; a command whose base is not the
    paper's says why in ``base_note``; ``seed_note`` what --seed seeds beyond the command's
    own draws (SEED_DEPARTURES: the departures' seeds, applied by ``scenario(args)``);
    ``defaults``: {name: text} for a command whose own base sets other defaults than the
    scenario's (the text replaces what follows 'default:' in the option's help)."""
    group = parser.add_mutually_exclusive_group() if {"preset", "scenario"} <= set(names) \
        else parser
    command = parser.get_default("_command") or "sim"
    for name in names:
        flags, kw = SHARED[name]
        kw = dict(kw)
        kw["help"] = kw["help"] % {"base": base + base_note, "command": command}
        if defaults and name in defaults:
            kw["help"] = kw["help"].split("; default:")[0] + f"; default: {defaults[name]}"
        if name == "seed" and seed_note:   # a run's seeds are its scenario's unless given
            kw.update(help=seed_note, default=None)
        (group if name in ("preset", "scenario") else parser).add_argument(
            *flags, dest=name, **kw)
    if {"preset", "scenario"} & set(names):   # a later call for other options keeps it
        parser.set_defaults(_base=base)
    elif parser.get_default("_base") is None:
        parser.set_defaults(_base=base)
    if seed_note is SEED_DEPARTURES:
        parser.set_defaults(_seeds_departures=True)
    return parser


def command_parser(prog, command, description, parent=None, **kw):
    """A parser for one command: standalone (``python -m odin.sim``) or, given the
    sub-parsers action ``parent``, as ``odin <command>``."""
    kw.setdefault("formatter_class", argparse.RawDescriptionHelpFormatter)
    if parent is None:
        p = Parser(prog=prog, description=description, **kw)
        p.add_argument("--version", action="version", version=version_line())
    else:
        p = parent.add_parser(command, description=description, **kw)
    p.set_defaults(_command=command, _prog=p.prog)
    return p


def scenario_path(name):
    """A scenario file: the path given, or a scenario shipped with the package by name
    (odin.mission.scenario_file, its messages naming --scenario)."""
    from . import mission
    return mission.scenario_file(name, "--scenario")


def scenario(args, with_mission=True):
    """The Scenario the options ask for: --scenario or --preset (else the command's base
    preset), then every solver option given on the command line, then the mission (unless
    ``with_mission`` is false: the settings a mission is applied to). Not yet validated."""
    from . import scenario as scenario_mod
    if getattr(args, "scenario", None) is not None:
        path = scenario_path(args.scenario)
        tables = scenario_mod.read_toml(path)    # kept: the messages name what the file set
        s = scenario_mod.from_dict(tables, str(path))
        args._scenario_file, args._scenario_tables = path, tables
        command = getattr(args, "_command", None)
        if tables.get("draws") and command != "montecarlo":
            import warnings
            warnings.warn(f"{path}: its [draws] ranges are read by odin montecarlo only; odin "
                          f"{command} runs the scenario's own values", params.UnusedSettingWarning)
    else:
        s = params.PRESETS[getattr(args, "preset", None) or args._base]()
    solver = {}
    for name in SOLVER_FIELDS:
        v = getattr(args, name, None)
        if v is not None:
            solver[name] = v
    s = s.replace(solver=solver) if solver else s
    controller = {n: getattr(args, n) for n in CONTROLLER_FIELDS
                  if getattr(args, n, None) is not None}
    s = s.replace(controller=controller) if controller else s
    set_by_option(args, "solver", *solver)      # a message on these is not the file's
    set_by_option(args, "controller", *controller)
    if getattr(args, "substeps", None) is not None and s.controller.sample_time is None:
        raise errors.InputError(f"--substeps {args.substeps} sets the sub-steps of the "
                                "sampled-data controller, and this run has none: give "
                                "--sample-time TS (or controller.sample_time) too")
    if getattr(args, "gain", None):
        twice = given_twice(n for n, _ in args.gain)
        if twice:
            raise errors.InputError(f"--gain {twice} is given twice: "
                                    + ", ".join(f"{n}={v:g}" for n, v in args.gain if n == twice)
                                    + "; give each gain once")
        s = s.replace(gains=dict(args.gain))
        set_by_option(args, "gains", *dict(args.gain))
    if getattr(args, "_seeds_departures", False) and getattr(args, "seed", None) is not None:
        s = s.replace(sensors={"seed": args.seed}, sea={"seed": args.seed})
        set_by_option(args, "sensors", "seed")
        set_by_option(args, "sea", "seed")
    s = departures(s, getattr(args, "departure", None))
    for item in getattr(args, "departure", None) or ():
        group, _, key = item.partition("=")[0].strip().partition(".")
        set_by_option(args, group, key)
    # a mission (--mission FILE, or the scenario file's [mission]) sets the reference (9)
    # inputs last, since its guidance period is the sample time (odin.mission)
    if not with_mission:
        return s
    s, args._mission_plan = _mission(args, s)
    if args._mission_plan is not None:   # the fields mission.apply sets
        from . import mission as mission_mod
        set_by_option(args, "reference", *mission_mod.APPLIED["reference"])
        set_by_option(args, "solver", *mission_mod.APPLIED["solver"])
    return s


def _mission(args, s):
    """(scenario, plan or None) for the command-line options: ``--mission FILE`` (odin sim),
    else the [mission] table of the ``--scenario`` file; the mission is applied after every
    other option (its guidance period is the sample time). A mission sets the run's duration:
    --t-final with a mission is an error."""
    from . import mission
    m, where = None, None
    if getattr(args, "mission", None) is not None:
        m, where = mission.load(args.mission), f"--mission {args.mission}:"
    elif getattr(args, "scenario", None) is not None:
        path, table = args._scenario_file, args._scenario_tables.get("mission")
        if table is not None:
            m, where = mission.from_table(table, f"{path}: [mission]"), f"{path}: [mission]"
    if m is None:
        return s, None
    if getattr(args, "t_final", None) is not None:
        raise mission.MissionError("--t-final does not apply with a mission: the run ends "
                                   "after the loiter; set [mission] loiter_time instead")
    try:
        return mission.apply(s, m)
    except mission.MissionError as e:    # the checks of the plan: named with the file
        msg = str(e)
        if not msg.startswith("mission: "):
            raise
        raise type(e)(f"{where} {msg[len('mission: '):]}") from None


def refuse_repeats(option, values, word, repeats, shown=str):
    """InputError naming each value given more than once in the comma-separated ``option``
    (``word``: what a value is; ``repeats``: what giving it again would repeat)."""
    twice = list(dict.fromkeys(x for x in values if values.count(x) > 1))   # in order, once each
    if twice:
        counts = ", ".join(f"{shown(x)} is given {values.count(x)} times" for x in twice)
        raise errors.InputError(f"{option} {','.join(map(shown, values))}: {counts}; give each "
                                f"{word} once (a {word} given again would only repeat its "
                                f"{repeats})")


def given_twice(names):
    """The first name that occurs twice in ``names``, else None."""
    seen = set()
    for n in names:
        if n in seen:
            return n
        seen.add(n)
    return None


def departures(s, items, label="--departure"):
    """--departure GROUP.KEY=VALUE for the tables [sensors], [actuators], [sea], [model_error]
    (the value parsed as in a scenario file: a number, inf, or a word for sea.spectrum);
    ``label`` names the items in messages (the option, or the page's field)."""
    from . import scenario as scenario_mod
    changes = {}
    for item in items or ():
        name, _, value = item.partition("=")
        group, _, key = name.strip().partition(".")
        if group not in ("sensors", "actuators", "sea", "model_error") or not value:
            raise errors.InputError(f"{label} {item!r}: expected GROUP.KEY=VALUE with GROUP "
                                    "one of sensors, actuators, sea, model_error")
        try:
            import tomllib
            val = tomllib.loads(f"v = {value.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            val = value.strip()
        if key in changes.get(group, {}):
            raise errors.InputError(f"{label} {group}.{key} is given twice: "
                                    f"{changes[group][key]} and {val}; give each key once")
        changes.setdefault(group, {})[key] = val
    if not changes:
        return s
    import dataclasses
    try:
        out = {}
        for g, table in changes.items():
            cur = getattr(s, g)
            known = {f.name for f in dataclasses.fields(cur)}
            for k, v in table.items():
                if k not in known:
                    raise scenario_mod.ScenarioFileError(
                        f"{label}: unknown key {k!r} in [{g}]; known: {sorted(known)}")
                out.setdefault(g, {})[k] = scenario_mod._convert(label, g, k, v,
                                                                 getattr(cur, k))
        return s.replace(**out)
    except scenario_mod.ScenarioFileError as e:
        raise errors.InputError(str(e)) from None


def source(args):
    """Where the parameters come from, for titles: 'preset paper', 'scenario FILE'."""
    if getattr(args, "scenario", None) is not None:
        return f"scenario {pathlib.Path(args.scenario).name}"
    return f"preset {getattr(args, 'preset', None) or args._base}"


def outdir(args):
    """The output folder: --out, else out/<command>; checked for writability (an InputError
    naming --out) before the command does any work."""
    from . import output
    out = args.out if args.out is not None else pathlib.Path("out") / args._command
    return output.check_writable(out)


def command_line(args):
    """The command line that made a result, as a shell would run it again."""
    argv = getattr(args, "_argv", None)
    if not argv:
        return shlex.join(sys.argv)
    # the program as the user typed it ("python -m odin.sim", "odin"), the arguments quoted
    return " ".join([argv[0], *map(shlex.quote, argv[1:])])


def version_line():
    import casadi
    import numpy
    return (f"odin {__version__} (CasADi {casadi.__version__}, NumPy {numpy.__version__}, "
            f"Python {platform.python_version()})")


def metadata(args, **extra):
    """The metadata every command writes beside its outputs: the command line, the options,
    the versions and the SHA-256 of generated/."""
    import casadi
    import numpy
    from . import loader
    m = loader.manifest()
    meta = {"command": command_line(args),
            "options": {k: (str(v) if isinstance(v, pathlib.Path) else v)
                        for k, v in sorted(vars(args).items()) if not k.startswith("_")},
            "odin": __version__, "casadi": casadi.__version__, "numpy": numpy.__version__,
            "python": platform.python_version(), "generated_sha256": loader.generated_hash(),
            "generated_with": {"sympy": m["sympy"], "casadi": m["casadi"]}}
    meta.update(extra)
    return meta


def write_outputs(args, folder, files=None, figures=None, owns=(), **extra):
    """Write ``files`` (name -> text), ``figures`` (name.png -> matplotlib Figure) and
    metadata.json as one output set into ``folder`` (odin.output.OutputSet: staged beside
    it, moved into place when complete; ``owns``: other names of the command's set, removed
    when not written, e.g. a figure --no-plot leaves out); return the paths written."""
    from . import output
    files = files or {}
    figures = figures or {}
    complete = extra.pop("complete", True)
    names = tuple(files) + tuple(figures)
    with output.OutputSet(folder, owns=names + tuple(owns) + (output.METADATA,)) as o:
        for name, text in files.items():
            (o.dir / name).write_text(text)
        for name, fig in figures.items():
            from .plots import PNG
            fig.savefig(o.dir / name, dpi=100, pil_kwargs=PNG)
        final = o.commit(json.loads(json.dumps(metadata(args, **extra), default=jsonable)),
                         complete=complete)
    return [final / n for n in list(names) + [output.METADATA]]


def jsonable(v):
    if isinstance(v, pathlib.Path):
        return str(v)
    if hasattr(v, "tolist"):
        return v.tolist()
    raise TypeError(f"not JSON serializable: {type(v).__name__}")


# options that were renamed: the old spelling is refused naming the new one
RENAMED = {"--sigma": ("--saturation", "the saturation function sigma of Definition 3.1; "
                                       "sigma_* keys are standard deviations")}


def parse(parser, argv):
    """Parse ``argv``; an argument no option of the command takes is one line naming it."""
    for a in argv:
        flag = a.split("=")[0]
        if flag in RENAMED:
            new, what = RENAMED[flag]
            raise errors.InputError(f"{parser.prog}: {flag} is now {new} ({what})")
    args, extra = parser.parse_known_args(argv)
    if extra:
        prog = getattr(args, "_prog", parser.prog)
        bad = next((e for e in extra if e.startswith("-")), extra[0])
        flag = bad.split("=")[0]
        if flag in _ALL_FLAGS:
            raise errors.InputError(f"{prog}: option {flag} does not apply to {prog} "
                                  f"(see {prog} --help)")
        raise errors.InputError(f"{prog}: unrecognized argument {bad!r} (see {prog} --help)")
    return args


def _standalone(module):
    return not hasattr(module, "configure")


def build_parser():
    """The `odin` parser with every command of COMMANDS."""
    p = Parser(prog="odin", description="ODIN: inverse optimal tracking control of an "
               "underactuated omni-directional intelligent navigator, derived with SymPy and "
               "compiled with CasADi. `odin COMMAND --help` explains each command.",
               epilog="Exit codes: 0 done, 1 the run failed, 2 bad input, 130 interrupted, "
                      "143 terminated (SIGTERM).")
    p.add_argument("--version", action="version", version=version_line())
    sub = p.add_subparsers(dest="_cmd", metavar="COMMAND", parser_class=Parser)
    for name, (modname, help_) in COMMANDS.items():
        mod = importlib.import_module(modname)
        if _standalone(mod):
            sp = sub.add_parser(name, help=help_, add_help=False, prefix_chars="\0")
            sp.add_argument("rest", nargs=argparse.REMAINDER,
                            help=f"the options of the command: see odin {name} --help")
            sp.set_defaults(_main=mod.main, _command=name, _prog=f"odin {name}")
        else:
            sp = command_parser(None, name, mod.__doc__, parent=sub, help=help_)
            mod.configure(sp)
            sp.set_defaults(_run=mod.run)
    return p


REFERENCE = "docs/commands.md"
REGENERATE = "python -m odin.cli --reference > docs/commands.md"


def leaf_parsers(p=None, path=("odin",)):
    """Every (command words, parser) that runs something, nested subcommands included, in the
    order of `odin --help` (what docs/commands.md and tests/test_conventions.py walk)."""
    p = p or build_parser()
    out = []
    for act in p._actions:
        if isinstance(act, argparse._SubParsersAction):
            for name, sp in act.choices.items():
                subs = [a for a in sp._actions if isinstance(a, argparse._SubParsersAction)]
                out += leaf_parsers(sp, path + (name,)) if subs else [(path + (name,), sp)]
    return out


def reference():
    """docs/commands.md: every command's usage, description and options (flags, default,
    help), written from the parsers themselves (REGENERATE), so it cannot drift from them."""
    def cell(text):
        return " ".join(str(text).split()).replace("|", "\\|")

    lines = ["# Command reference", "",
             f"Generated from the parsers by `{REGENERATE}`; `tests/test_conventions.py` "
             "fails when it differs from them. The options several commands take are defined "
             "once (odin/cli.py) and mean the same everywhere; an option a command does not "
             "take is refused by name. Exit codes: 0 done, 1 the run failed, 2 bad input, "
             "130 interrupted (Ctrl-C), 143 terminated (SIGTERM).", ""]
    for words, p in leaf_parsers():
        fmt = argparse.HelpFormatter(p.prog, width=100, max_help_position=100)
        fmt.add_usage(p.usage, p._actions, p._mutually_exclusive_groups, prefix="")
        usage = fmt.format_help().strip()
        lines += [f"## {' '.join(words)}", "", "```", usage, "```", ""]
        desc = (p.description or "").strip().split("\n\n")[0]
        if desc:
            lines += [cell(desc), ""]
        if p.epilog:
            lines += [cell(p.epilog), ""]
        lines += ["| option | default | meaning |", "|---|---|---|"]
        for act in p._actions:
            if act.help == argparse.SUPPRESS or isinstance(act, argparse._HelpAction):
                continue
            flags = ", ".join(act.option_strings) or act.metavar or act.dest
            if act.choices is not None and not isinstance(act.choices, dict):
                arg = "{" + ",".join(map(str, act.choices)) + "}"
            elif act.nargs == 0:
                arg = ""
            else:
                arg = act.metavar or (act.dest.upper() if act.option_strings else "")
            name = f"`{flags} {arg}`".replace(" `", "`") if act.option_strings else f"`{flags}`"
            default = ("" if act.default in (None, False, argparse.SUPPRESS, [])
                       or act.nargs == 0 else f"`{act.default}`")
            lines.append(f"| {name} | {default} | {cell(fmt._expand_help(act))} |")
        lines.append("")
    return "\n".join(lines)


_FIELD = re.compile(r"(?<![\w.])([a-z_]+)\.([A-Za-z_][A-Za-z_0-9]*)\b")
_FLAG = re.compile(r"(?<![\w-])--[a-z][a-z0-9-]*")


def _run_command(run, args):
    """``run(args)``, a ParameterError about values that the --scenario file set (and no
    option replaced) naming the file and its keys: validation runs on the merged scenario,
    whose messages name only the parameters."""
    from .loader import NotGeneratedError      # solver.saturation: a word the file may set
    try:
        return run(args)
    except (params.ParameterError, NotGeneratedError) as e:
        where = _set_in_file(args, str(e))
        if where is None:
            raise
        raise type(e)(f"{e}; set by {where}") from None


def set_by_option(args, group, *keys):
    """Record that a command-line option set these fields of ``group`` (a message about
    them is then not the scenario file's: _set_in_file)."""
    if not hasattr(args, "_options_set"):
        args._options_set = set()
    args._options_set |= {(group, k) for k in keys}


def _set_in_file(args, message):
    """'[gains] k4 in FILE' (every key of the file that ``message`` names) when the message
    names parameters (group.key) that the --scenario file sets and names none that a
    command-line option set, nor an option the command line gives; else None."""
    from . import scenario as scenario_mod
    path, tables = getattr(args, "_scenario_file", None), getattr(args, "_scenario_tables", {})
    if path is None or str(path) in message:     # the message names the file itself
        return None
    named = [(m[1], m[2]) for m in _FIELD.finditer(message) if m[1] in scenario_mod.GROUPS]
    given = {t.partition("=")[0] for t in getattr(args, "_argv", ())[1:] if t.startswith("--")}
    if set(named) & getattr(args, "_options_set", set()) or \
            given & set(_FLAG.findall(message)):
        return None
    keys = [f"[{g}] {k}" for g, k in dict.fromkeys(named)
            if isinstance(tables.get(g), dict) and k in tables[g]]
    return f"{', '.join(keys)} in {path}" if keys else None


def module_main(configure, run, prog, command, description, argv=None):
    """``python -m odin.<command>``: the same parser and run as ``odin <command>``, through the
    error boundary; returns the exit code."""
    def go(argv):
        p = command_parser(prog, command, description)
        configure(p)
        args = parse(p, argv)
        args._argv = [prog, *argv]
        return _run_command(getattr(args, "_run", run), args)
    return errors.run(go, argv, prog=prog)


def main(argv=None):
    """Entry point of the `odin` console script; returns the exit code."""
    def go(argv):
        if argv and argv[0] in COMMANDS:
            mod = importlib.import_module(COMMANDS[argv[0]][0])
            if _standalone(mod):   # a command that parses its own arguments gets them as given
                return mod.main(argv[1:])
        p = build_parser()
        if not argv:
            p.print_help()
            return 0
        args = parse(p, argv)
        args._argv = ["odin", *argv]
        return _run_command(args._run, args)
    return errors.run(go, argv, prog="odin")


if __name__ == "__main__":
    if sys.argv[1:] == ["--reference"]:   # REGENERATE: the command reference from the parsers
        print(reference())
        sys.exit(0)
    sys.exit(main())
