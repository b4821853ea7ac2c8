"""FMI 2.0 co-simulation FMUs of the ODIN controller and plant, built from the standalone C.

``odin fmu [--out DIR] [--saturation S]`` (or ``make fmu``) writes
``odin_controller_<saturation>.fmu`` and ``odin_plant.fmu``. Each holds a modelDescription.xml
whose names, units and descriptions come from generated/manifest.json (itself written from
derive/units.py, like the C header comments) and start values from odin.params (Section 6),
and a shared library compiled from fmi/*.c and the standalone generated C only (no Python, no
CasADi runtime). The FMI 2.0 headers are taken from the installed FMPy at build time.

Controller FMU (output feedback): inputs x, y, psi (measured eta) and tau_ud_cmd, tau_rd
(ignored when the parameter reference_internal is true: then the Section 6 schedule
parameters tau_ud0, tau_rd_before, tau_rd_switch_time, tau_rd_after drive the internal
reference); outputs tau_u, tau_r, the estimates tau_hat_E*, Xhat2, r_hat and the reference
position x_d, y_d, psi_d; every parameter of p, Ts, substeps, omega_ud and the initial
reference and observer states. fmi2DoStep must advance a whole number of periods Ts.

The reference the FMU starts with is the scenario's, or the build is refused: the schedule
parameters hold a constant tau_ud and at most one tau_rd switch, so a scenario with more
tau_rd switches or with tau_ud steps is an FMUReferenceError (exit 2) naming the key and the
numbers (``reference_schedule``). A mission (``build(..., mission=m)``; ``odin fmu`` passes
the scenario file's [mission]) goes in as the FMU's mission parameters (mission_internal
true, n_waypoints, wp_*, leg_speed_*, ...: fmi/mission_model.c), whose guidance computes the
reference at each sample as odin.mission.plan does (``mission_start_values``).

Plant FMU: model (7) with the loads tau_Eu, tau_Ev, tau_Er as parameters, inputs tau_u,
tau_r, outputs eta and nu, integrated inside by RK4 steps of at most h_plant (default 1 ms).
"""
from __future__ import annotations

import hashlib
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import uuid
import xml.sax.saxutils as xs
import zipfile

from . import errors, loader, params

FMU_SRC = loader.package_data("fmi")   # the FMU wrappers' C: fmi/ of the clone
CFLAGS = ("-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-O2", "-fPIC", "-shared")
PLATFORM = "linux64"


class FMUBuildError(errors.RunError):
    """Building an FMU failed (exit 1); the message says why and what to do."""


class FMUReferenceError(errors.InputError):
    """The scenario's reference cannot be held by the controller FMU's parameters (exit 2):
    the message names the key, what the FMU holds, what the scenario has and what to do."""


def _steps_text(steps, unit, at="from", shown=4):
    """The steps as text, at most ``shown`` of them (the first ones and the last)."""
    words = [f"{v:g} {unit} {at} {t:g} s" for t, v in steps]
    if len(words) > shown:
        words = words[:shown - 1] + [f"... {len(words) - shown} more ...", words[-1]]
    return ", ".join(words)


def reference_schedule(s: params.Scenario):
    """(tau_ud0, tau_rd_before, tau_rd_switch_time, tau_rd_after): the controller FMU's
    schedule parameters that reproduce the scenario's reference inputs exactly (a switch time
    of 1e300 s: no switch). Steps that repeat the value in force change nothing and are
    dropped. Raises FMUReferenceError when the scenario has more than one tau_rd switch or a
    tau_ud command other than tau_ud0 (the FMU holds tau_ud0 constant)."""
    ref = s.reference
    rd = [tuple(map(float, ref.tau_rd_steps[0]))]
    for t, v in ref.tau_rd_steps[1:]:
        if float(v) != rd[-1][1]:
            rd.append((float(t), float(v)))
    ud, now = [], float(ref.tau_ud0)
    for t, c in ref.tau_ud_steps:
        if float(c) != now:
            ud.append((float(t), float(c)))
            now = float(c)
    problems = []
    if len(rd) > 2:
        problems.append(
            f"reference.tau_rd_steps has {len(rd) - 1} switches (tau_rd = "
            f"{_steps_text(rd, 'N m')}), the FMU's parameters tau_rd_before, "
            "tau_rd_switch_time, tau_rd_after hold at most one")
    if ud:
        problems.append(
            f"reference.tau_ud_steps changes the tau_ud command "
            f"{'once' if len(ud) == 1 else f'{len(ud)} times'} (to {_steps_text(ud, 'N', 'at')}), "
            f"the FMU's parameter tau_ud0 holds one constant command ({ref.tau_ud0:g} N)")
    if problems:
        raise FMUReferenceError(
            "the controller FMU cannot start with this scenario's reference: "
            + "; ".join(problems) + ". Either remove these steps from the scenario and drive "
            "the reference from the importing tool through the FMU's inputs tau_ud_cmd and "
            "tau_rd (parameter reference_internal = false), or give the scenario a [mission] "
            "(the FMU flies a mission's waypoints itself, mission_internal)")
    if len(rd) == 1:
        return float(ref.tau_ud0), rd[0][1], 1e300, rd[0][1]
    return float(ref.tau_ud0), rd[0][1], rd[1][0], rd[1][1]


class SampledFMUWarning(UserWarning):
    """odin fmu of a continuous-loop scenario: the controller FMU is sampled-data."""


def mission_scenario(s: params.Scenario, m):
    """The scenario the controller FMU flies mission m on: s itself when its controller is
    sampled; a continuous one (the FMU is sampled-data) with controller.sample_time the
    mission's guidance period T_g, at which the continuous loop's guidance runs too (the
    FMU's guidance runs at every sample, on its own reference), and controller.substeps the
    RK4 sub-steps the continuous loop's plan takes per guidance sample (at most
    mission.RK4_H_CONTINUOUS each, within the generated step's maximum), so the FMU's
    reference is the plan's."""
    if s.controller.sample_time is not None:
        return s
    from . import loader, mission
    cfg = mission.settings(s, m)
    n_max = loader.substeps_max(s.solver.saturation)
    nsub = cfg["rk4_substeps"] if n_max is None else min(cfg["rk4_substeps"], n_max)
    return s.replace(controller={"sample_time": cfg["guidance_period"], "substeps": nsub})


def mission_start_values(s: params.Scenario, m):
    """{name: start value} of the controller FMU's parameters that fly mission m on scenario s
    (the scenario without the mission applied): odin.mission.fmu_parameters on
    mission_scenario(s, m), with the reference schedule parameters at the mission's start
    (at waypoint 0 heading along leg 0, at rest, tau_ud0 leg 0's command, no tau_rd switch;
    the FMU does not use them while mission_internal is true). Raises MissionError."""
    from . import mission
    s_m = mission_scenario(s, m)
    reals, ints, bools = mission.fmu_parameters(s_m, m)
    start = dict(reals, **ints, **bools)
    x, y, psi, u, v, r = mission.initial_reference(s_m, m)
    start.update(x_d0=x, y_d0=y, psi_d0=psi, u_d0=u, v_d0=v, r_d0=r,
                 tau_ud0=s.vehicle.d_l * reals["leg_speed_0"], tau_rd_before=0.0,
                 tau_rd_switch_time=1e300, tau_rd_after=0.0, reference_internal=True)
    return start


# Bounds the FMUs enforce (fmi2Error with a logged message beyond them):
# controller samples per fmi2DoStep (each a few microseconds times substeps);
SAMPLES_PER_STEP_MAX = 1_000_000
# the plant's internal RK4 step h_plant at least the time resolution of odin.params (1e-9 s),
# and at most PLANT_STEPS_MAX RK4 steps per fmi2DoStep (about a second of computing).
H_PLANT_MIN = 1e-9
PLANT_STEPS_MAX = 10_000_000


def fmi_headers() -> pathlib.Path:
    """The FMI 2.0 headers shipped with the installed FMPy (fmpy/c-code)."""
    try:
        import fmpy
    except ImportError:
        raise errors.InputError("building FMUs needs the FMI 2.0 headers that FMPy ships "
                                "(the 'fmi' extra): " + errors.install_extra("fmi")) from None
    d = pathlib.Path(fmpy.__file__).parent / "c-code"
    if not (d / "fmi2Functions.h").is_file():
        raise FMUBuildError(f"no fmi2Functions.h in FMPy's c-code folder {d}")
    return d


# The start value of the controller FMU's Ts when the scenario's controller is continuous
# (controller.sample_time unset, the CLI's and the API's default): an FMU is a sampled-data
# controller, so it needs a period; the master sets its own. Its substeps start at the
# scenario's controller.substeps, the default of odin sim --substeps and odin.params alike.
TS_START = 0.05
SUBSTEPS = params.Controller().substeps


def _var(name, causality, variability, start=None, vtype="Real", initial=None):
    return dict(name=name, causality=causality, variability=variability, start=start,
                type=vtype, initial=initial)


def controller_variables(saturation="tanh", scenario: params.Scenario = None, mission=None):
    """The controller FMU's variables, in value-reference order per type. Start values: the
    scenario's (its reference schedule through reference_schedule, which refuses one the
    parameters cannot hold), or with ``mission`` (an odin.mission.Mission; ``scenario`` then
    is the scenario without it applied) the mission's (mission_start_values)."""
    s = scenario or params.paper()
    fn = loader.manifest()["saturations"][saturation]["functions"][f"step_{params.SUFFIX['output']}"]
    vals = s.named_values()
    p_names = dict(fn["inputs"])["p"]
    ref, ini = s.reference, s.initial
    if mission is None:
        tau_ud0, rd_before, rd_switch, rd_after = reference_schedule(s)
        eta_d0, nu_d0 = ref.eta_d0, ref.nu_d0
    else:
        start = mission_start_values(s, mission)
        tau_ud0, rd_before, rd_switch, rd_after = (
            start[n] for n in ("tau_ud0", "tau_rd_before", "tau_rd_switch_time", "tau_rd_after"))
        eta_d0 = [start[n] for n in ("x_d0", "y_d0", "psi_d0")]
        nu_d0 = [start[n] for n in ("u_d0", "v_d0", "r_d0")]
    out = [_var(n, "parameter", "fixed", vals[n]) for n in p_names]
    Ts = s.controller.sample_time or TS_START
    out += [_var("Ts", "parameter", "fixed", Ts), _var("omega_ud", "parameter", "fixed",
                                                         ref.omega_ud),
            _var("tau_ud0", "parameter", "fixed", tau_ud0),
            _var("tau_rd_before", "parameter", "fixed", rd_before),
            _var("tau_rd_switch_time", "parameter", "fixed", rd_switch),
            _var("tau_rd_after", "parameter", "fixed", rd_after)]
    out += [_var(n + "0", "parameter", "fixed", v)
            for n, v in zip(("x_d", "y_d", "psi_d", "u_d", "v_d", "r_d"),
                            (*eta_d0, *nu_d0))]
    out += [_var("Xhat21_0", "parameter", "fixed", ini.Xhat2_0[0]),
            _var("Xhat22_0", "parameter", "fixed", ini.Xhat2_0[1]),
            _var("r_hat0", "parameter", "fixed", ini.r_hat0)]
    out += [_var(n, "input", "continuous", v) for n, v in
            zip(("x", "y", "psi"), ini.eta0)]
    out += [_var("tau_ud_cmd", "input", "continuous", tau_ud0),
            _var("tau_rd", "input", "continuous", 0.0)]
    out += [_var(n, "output", "discrete", initial="calculated") for n in
            ("tau_u", "tau_r", "tau_hat_Eu", "tau_hat_Ev", "tau_hat_Er", "Xhat21", "Xhat22",
             "r_hat", "x_d", "y_d", "psi_d")]
    out += [_var("substeps", "parameter", "fixed", s.controller.substeps, "Integer"),
            _var("reference_internal", "parameter", "fixed", True, "Boolean")]
    from . import mission as mission_mod   # waypoints as parameters (fmi/mission_model.c)
    out += [dict(_var(n, "parameter", "fixed", v, t), unit=u, meaning=d)
            for n, t, v, u, d in mission_mod.fmu_variables(s)]
    if mission is not None:   # the mission's start values, over the defaults above
        for v in out:
            if v["name"] in start:
                v["start"] = start[v["name"]]
    return out, p_names


def plant_variables(scenario: params.Scenario = None):
    s = scenario or params.paper()
    vals = s.named_values()
    vehicle = ("m_RB", "m_A", "J_RB", "J_A", "d_l", "d_r")
    out = [_var(n, "parameter", "fixed", vals[n]) for n in vehicle]
    out += [_var(n, "parameter", "fixed", vals[n]) for n in ("tau_Eu", "tau_Ev", "tau_Er")]
    out += [_var(n + "0", "parameter", "fixed", v) for n, v in
            zip(("x", "y", "psi", "u", "v", "r"), (*s.initial.eta0, *s.initial.nu0))]
    out += [_var("h_plant", "parameter", "fixed", 0.001)]
    out += [_var("tau_u", "input", "continuous", 0.0), _var("tau_r", "input", "continuous",
                                                            0.0)]
    out += [_var(n, "output", "continuous", initial="calculated")
            for n in ("x", "y", "psi", "u", "v", "r")]
    return out


def _numbered(variables):
    """Value references per type, in list order."""
    count = {"Real": 0, "Integer": 0, "Boolean": 0}
    for v in variables:
        v["vr"] = count[v["type"]]
        count[v["type"]] += 1
    return count


def _c_number(x):
    return repr(float(x)) if abs(float(x)) < 1e300 else "1e300"


def vars_header(variables, guid, extra):
    """C header: value references, start values, names, inputs, of one FMU."""
    count = _numbered(variables)
    real = [v for v in variables if v["type"] == "Real"]
    lines = [f"/* generated by odin/fmu.py from generated/manifest.json; do not edit */",
             f'#define MODEL_GUID "{guid}"',
             f"#define NR {count['Real']}", f"#define NI {count['Integer']}",
             f"#define NB {count['Boolean']}"]
    prefix = {"Real": "VR", "Integer": "VI", "Boolean": "VB"}
    lines += [f"#define {prefix[v['type']]}_{v['name']} {v['vr']}" for v in variables]

    def arr(ctype, name, items):
        items = list(items) or ["0"]
        return f"static const {ctype} {name}[] = {{{', '.join(items)}}};"

    lines.append(arr("fmi2Real", "START_R", (_c_number(v["start"] or 0.0) for v in real)))
    lines.append(arr("fmi2Integer", "START_I", (str(int(v["start"])) for v in variables
                                               if v["type"] == "Integer")))
    lines.append(arr("fmi2Boolean", "START_B", (str(int(bool(v["start"]))) for v in variables
                                               if v["type"] == "Boolean")))
    lines.append(arr("int", "CAN_SET_R", ("1" if v["causality"] in ("parameter", "input")
                                          else "0" for v in real)))
    lines.append(arr("int", "IS_INPUT_R", ("1" if v["causality"] == "input" else "0"
                                           for v in real)))
    lines.append(arr("char* const", "NAME_R", (f'"{v["name"]}"' for v in real)))
    inputs = [v for v in real if v["causality"] == "input"]
    lines.append(f"#define N_INPUTS_R {len(inputs)}")
    lines.append(arr("fmi2ValueReference", "INPUTS_R", (str(v["vr"]) for v in inputs)))
    lines += extra
    return "\n".join(lines) + "\n"


def model_description(variables, model_name, identifier, guid, description):
    elements = loader.manifest()["elements"]
    def described(v):   # (unit, meaning): the manifest's, or the variable's own (a mission's)
        return (v["unit"], v["meaning"]) if "meaning" in v else elements[v["name"]]

    units = sorted({described(v)[0] for v in variables if v["type"] == "Real"})
    L = ['<?xml version="1.0" encoding="UTF-8"?>',
         f'<fmiModelDescription fmiVersion="2.0" modelName="{model_name}" guid="{guid}" '
         f'description={xs.quoteattr(description)} generationTool="odin (odin/fmu.py)" '
         'variableNamingConvention="flat" numberOfEventIndicators="0">',
         f'  <CoSimulation modelIdentifier="{identifier}" '
         'canHandleVariableCommunicationStepSize="true" canGetAndSetFMUstate="true" '
         'canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="false" '
         'canInterpolateInputs="false"/>',
         "  <UnitDefinitions>"]
    L += [f"    <Unit name={xs.quoteattr(u)}/>" for u in units]
    L += ["  </UnitDefinitions>", "  <ModelVariables>"]
    for v in variables:
        unit, meaning = described(v)
        attrs = (f'name="{v["name"]}" valueReference="{v["vr"]}" '
                 f'description={xs.quoteattr(meaning)} causality="{v["causality"]}" '
                 f'variability="{v["variability"]}"')
        if v["initial"]:
            attrs += f' initial="{v["initial"]}"'
        if v["type"] == "Real":
            start = f' start="{_c_number(v["start"])}"' if v["start"] is not None else ""
            inner = f"<Real unit={xs.quoteattr(unit)}{start}/>"
        elif v["type"] == "Integer":
            inner = f'<Integer start="{int(v["start"])}"/>'
        else:
            inner = f'<Boolean start="{"true" if v["start"] else "false"}"/>'
        L.append(f"    <ScalarVariable {attrs}>{inner}</ScalarVariable>")
    L += ["  </ModelVariables>", "  <ModelStructure>", "    <Outputs>"]
    outs = [i + 1 for i, v in enumerate(variables) if v["causality"] == "output"]
    L += [f'      <Unknown index="{i}"/>' for i in outs]
    L += ["    </Outputs>", "    <InitialUnknowns>"]
    L += [f'      <Unknown index="{i}"/>' for i in outs]
    L += ["    </InitialUnknowns>", "  </ModelStructure>", "</fmiModelDescription>"]
    return "\n".join(L) + "\n"


def _guid(*parts):
    h = hashlib.sha256()
    for p in parts:
        h.update(p if isinstance(p, bytes) else p.encode())
    return "{" + str(uuid.UUID(h.hexdigest()[:32])) + "}"


def _compile(identifier, sources, includes, defines, header_text, workdir):
    cc = loader.find_compiler()
    if cc is None:
        raise FMUBuildError("building FMUs needs a C compiler (set CC or install cc/gcc)")
    (workdir / "odin_fmu_vars.h").write_text(header_text)
    so = workdir / f"{identifier}.so"
    cmd = [cc, *CFLAGS, *[f"-D{d}" for d in defines], f"-I{workdir}",
           *[f"-I{i}" for i in includes], *map(str, sources), "-o", str(so), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise FMUBuildError(f"compiling {identifier} failed ({' '.join(cmd)}):\n"
                            f"{proc.stdout}{proc.stderr}")
    return so


def _package(target, md, so, identifier, sources):
    tmp = target.with_suffix(".fmu.part")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", md)
        z.write(so, f"binaries/{PLATFORM}/{identifier}.so")
        for s in sources:
            z.write(s, f"sources/{s.name}")
    os.replace(tmp, target)   # complete or absent, never half-written
    return target


def build_controller(out_dir, saturation="tanh", scenario=None, mission=None):
    """odin_controller_<saturation>.fmu in ``out_dir``; returns its path. ``mission``: an
    odin.mission.Mission flown by the FMU itself (``scenario`` without it applied). Raises
    FMUReferenceError (before writing anything) when the scenario's reference does not fit
    the FMU's parameters."""
    variables, p_names = controller_variables(saturation, scenario, mission)
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    identifier = f"odin_controller_{saturation}"
    gen = loader.generated_dir()
    csrc = gen / saturation / f"{identifier}.c"
    sources = [FMU_SRC / "odin_fmu.c", csrc]
    by_name = {v["name"]: v for v in variables}
    _numbered(variables)
    substeps_max = loader.manifest()["saturations"][saturation]["substeps_max"]
    extra = [f"#define NP {len(p_names)}",
             f"#define ODIN_MAX_MAGNITUDE {params.MAX_MAGNITUDE!r}",   # as odin sim refuses
             "static const int P_VRS[] = {" + ", ".join(str(by_name[n]["vr"]) for n in p_names)
             + "};",
             # the generated step's own limit on RK4 sub-steps (derive/sampled.py), and the
             # samples one fmi2DoStep may take: beyond, a call would not return for hours
             f"#define ODIN_SUBSTEPS_MAX {int(substeps_max)}",
             f"#define ODIN_SAMPLES_PER_STEP_MAX {SAMPLES_PER_STEP_MAX}",
             f'#define ODIN_CONTROLLER_HEADER "{identifier}.h"',
             f"#define ODIN_STEP {identifier}_step_{params.SUFFIX['output']}",
             f"#define ODIN_CENTRE {identifier}_observer_centre_{params.SUFFIX['output']}"]
    guide = [FMU_SRC / "mission_model.c", pathlib.Path(__file__).parent / "csrc" / "guidance.c"]
    blob = b"".join(p.read_bytes() for p in sources + [FMU_SRC / "controller_model.c"] + guide)
    md0 = model_description(variables, identifier, identifier, "", "")
    guid = _guid(blob, md0)
    md = model_description(variables, identifier, identifier, guid,
                           "ODIN output-feedback sampled-data controller "
                           f"(saturation = {saturation})")
    with tempfile.TemporaryDirectory() as w:
        so = _compile(identifier, sources, [fmi_headers(), FMU_SRC, gen / saturation,
                                            guide[1].parent],
                      ["ODIN_FMU_CONTROLLER"], vars_header(variables, guid, extra),
                      pathlib.Path(w))
        return _package(out_dir / f"{identifier}.fmu", md, so, identifier,
                        sources + guide + [FMU_SRC / "controller_model.c",
                                   FMU_SRC / "controller_model.h", gen / saturation /
                                   f"{identifier}.h"])


def build_plant(out_dir, scenario=None):
    """odin_plant.fmu in ``out_dir``; returns its path."""
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    identifier = "odin_plant"
    variables = plant_variables(scenario)
    _numbered(variables)
    by_name = {v["name"]: v for v in variables}
    m = loader.manifest()["plant_standalone"]["functions"]["odin_plant"]
    p_names = dict(m["inputs"])["p"]
    extra = [f"#define NP {len(p_names)}",
             f"#define ODIN_MAX_MAGNITUDE {params.MAX_MAGNITUDE!r}",   # as odin sim refuses
             f"#define ODIN_H_PLANT_MIN {H_PLANT_MIN!r}",
             f"#define ODIN_PLANT_STEPS_MAX {PLANT_STEPS_MAX}",
             "static const int P_VRS[] = {" + ", ".join(
                 str(by_name[n]["vr"]) if n in by_name else "-1" for n in p_names) + "};",
             "static const int ENV_VRS[] = {" + ", ".join(
                 str(by_name[n]["vr"]) for n in dict(m["inputs"])["env"]) + "};",
             "static const int INIT_VRS[] = {" + ", ".join(
                 str(by_name[n + "0"]["vr"]) for n in dict(m["inputs"])["x"]) + "};",
             "static const int STATE_VRS[] = {" + ", ".join(
                 str(by_name[n]["vr"]) for n in dict(m["inputs"])["x"]) + "};"]
    gen = loader.generated_dir()
    sources = [FMU_SRC / "odin_fmu.c", gen / "odin_plant.c"]
    blob = b"".join(p.read_bytes() for p in sources + [FMU_SRC / "plant_model.c"])
    guid = _guid(blob, model_description(variables, identifier, identifier, "", ""))
    md = model_description(variables, identifier, identifier, guid,
                           "ODIN plant: model (7) with constant earth-fixed loads, RK4 inside")
    with tempfile.TemporaryDirectory() as w:
        so = _compile(identifier, sources, [fmi_headers(), FMU_SRC, gen], ["ODIN_FMU_PLANT"],
                      vars_header(variables, guid, extra), pathlib.Path(w))
        return _package(out_dir / f"{identifier}.fmu", md, so, identifier,
                        sources + [FMU_SRC / "plant_model.c", FMU_SRC / "plant_model.h",
                                   gen / "odin_plant.h"])


def build(out_dir="out/fmu", saturation="tanh", scenario=None, mission=None):
    """Both FMUs, their start values from ``scenario`` (default: Section 6) and ``mission``
    (an odin.mission.Mission the controller FMU flies itself; ``scenario`` is then the one
    without the mission applied: mission.apply's schedule of one tau_rd step per sample does
    not fit the FMU's parameters and is refused); returns (controller path, plant path)."""
    return (build_controller(out_dir, saturation, scenario, mission),
            build_plant(out_dir, scenario))


def osp_system_structure(folder, controller_fmu, plant_fmu, Ts, substeps=SUBSTEPS):
    """OspSystemStructure.xml in ``folder`` connecting the two FMUs (plant eta -> controller
    measurement, controller tau -> plant), libcosim's fixed-step algorithm at step Ts. That
    algorithm steps both FMUs at once and then passes values on, so the plant gets the
    control one period late: odin.sampled with controller.delay = 1 is the same loop."""
    folder = pathlib.Path(folder)
    rel = [os.path.relpath(p, folder) for p in (controller_fmu, plant_fmu)]
    conn = [("plant", n, "controller", n) for n in ("x", "y", "psi")] + \
        [("controller", n, "plant", n) for n in ("tau_u", "tau_r")]
    L = ['<?xml version="1.0" encoding="utf-8"?>',
         '<OspSystemStructure xmlns="http://opensimulationplatform.com/MSMI/'
         'OSPSystemStructure" version="0.1">',
         "  <StartTime>0.0</StartTime>", f"  <BaseStepSize>{Ts!r}</BaseStepSize>",
         "  <Algorithm>fixedStep</Algorithm>", "  <Simulators>",
         f'    <Simulator name="controller" source="{rel[0]}" stepSize="{Ts!r}">',
         "      <InitialValues>",
         f'        <InitialValue variable="Ts"><Real value="{Ts!r}"/></InitialValue>',
         f'        <InitialValue variable="substeps"><Integer value="{int(substeps)}"/>'
         "</InitialValue>",
         "      </InitialValues>", "    </Simulator>",
         f'    <Simulator name="plant" source="{rel[1]}" stepSize="{Ts!r}"/>',
         "  </Simulators>", "  <Connections>"]
    for a, va, b, vb in conn:
        L.append(f'    <VariableConnection><Variable simulator="{a}" name="{va}"/>'
                 f'<Variable simulator="{b}" name="{vb}"/></VariableConnection>')
    L += ["  </Connections>", "</OspSystemStructure>"]
    path = folder / "OspSystemStructure.xml"
    path.write_text("\n".join(L) + "\n")
    return path


PLANT_OUT = ("x", "y", "psi", "u", "v", "r")


def _fmpy_slave(path, name):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(str(path))
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    s.instantiate()
    return s, {v.name: v.valueReference for v in md.modelVariables}


def run_fmpy(controller_fmu, plant_fmu, Ts, t_final, substeps=SUBSTEPS, real=None, reference=None,
             integer=None, boolean=None):
    """Co-simulate the two FMUs with FMPy in a master loop without delay: at each t_k the
    plant's eta goes to the controller, the controller steps (taking the sample t_k) and its
    tau goes to the plant for [t_k, t_k + Ts). ``real``: extra controller parameters by name;
    ``reference(t)``: (tau_ud_cmd, tau_rd) inputs, with reference_internal off; ``integer``,
    ``boolean``: parameters of those types by name (a mission: odin.mission.fmu_parameters).
    Returns
    (t, plant outputs (N x 6), controls held from each t_k (N x 2, NaN at the end))."""
    C, cv = _fmpy_slave(controller_fmu, "controller")
    P, pv = _fmpy_slave(plant_fmu, "plant")
    try:
        for s in (C, P):
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
        C.setReal([cv["Ts"]], [Ts])
        C.setInteger([cv["substeps"]], [substeps])
        for n, v in (real or {}).items():
            C.setReal([cv[n]], [v])
        for n, v in (integer or {}).items():     # e.g. a mission's n_waypoints
            C.setInteger([cv[n]], [v])
        for n, v in (boolean or {}).items():     # e.g. mission_internal
            C.setBoolean([cv[n]], [v])
        if reference is not None:
            C.setBoolean([cv["reference_internal"]], [False])
            C.setReal([cv["tau_ud_cmd"], cv["tau_rd"]], list(reference(0.0)))
        P.exitInitializationMode()
        C.setReal([cv[n] for n in ("x", "y", "psi")],
                  P.getReal([pv[n] for n in ("x", "y", "psi")]))
        C.exitInitializationMode()
        n = int(round(t_final / Ts))
        t = [k * Ts for k in range(n + 1)]
        X, U = [], []
        for k in range(n + 1):
            x = P.getReal([pv[m] for m in PLANT_OUT])
            X.append(x)
            if k == n:
                U.append([float("nan")] * 2)
                break
            C.setReal([cv[m] for m in ("x", "y", "psi")], x[:3])
            if reference is not None:
                C.setReal([cv["tau_ud_cmd"], cv["tau_rd"]], list(reference(t[k])))
            C.doStep(currentCommunicationPoint=t[k], communicationStepSize=Ts)
            tau = C.getReal([cv["tau_u"], cv["tau_r"]])
            U.append(tau)
            P.setReal([pv["tau_u"], pv["tau_r"]], tau)
            P.doStep(currentCommunicationPoint=t[k], communicationStepSize=Ts)
        return t, X, U
    finally:
        for s in (C, P):
            s.terminate()
            s.freeInstance()


def run_osp(controller_fmu, plant_fmu, Ts, t_final, substeps=SUBSTEPS, folder=None):
    """Co-simulate the two FMUs with libcosim (OSP) from an OspSystemStructure.xml, fixed-step
    algorithm at Ts. Returns (t_k for k >= 1, plant outputs at t_k (N x 6))."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    log_output_level(CosimLogLevel.ERROR)
    folder = pathlib.Path(folder or pathlib.Path(controller_fmu).parent)
    cfg = osp_system_structure(folder, controller_fmu, plant_fmu, Ts, substeps)
    ex = CosimExecution.from_osp_config_file(str(cfg))
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    ip = ex.slave_index_from_instance_name("plant")
    pv = {v.name.decode(): v.reference for v in ex.slave_variables(ip)}
    n = int(round(t_final / Ts))
    X = []
    for _ in range(n):
        if not ex.step(1):
            raise RuntimeError(f"libcosim stopped after t = {len(X) * Ts:g} s: "
                               f"{ex.status()}")
        X.append(list(obs.last_real_values(ip, [pv[m] for m in PLANT_OUT])))
    return [(k + 1) * Ts for k in range(n)], X


if __name__ == "__main__":
    errors.not_a_command("odin.fmu", "odin fmu")
