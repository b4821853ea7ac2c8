"""odin fmu: the command line over odin.fmu (its options and run; odin.fmu holds
what it runs, for Python users too)."""
from __future__ import annotations

import hashlib
import json
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import uuid
import warnings
import xml.sax.saxutils as xs
import zipfile
from .. import cli, errors, loader, params
from .. import fmu  # noqa: E402

# `odin fmu --help` describes the command with its library module's text
__doc__ = fmu.__doc__


def configure(p):
    """The options of `odin fmu` (and `odin fmu`)."""
    p.epilog = ("Writes odin_controller_<saturation>.fmu, odin_plant.fmu and metadata.json into "
                "--out (default out/fmu); the FMUs' start values are the scenario's (Ts: its "
                "[controller] sample_time, else a mission's guidance_period, else "
                f"{fmu.TS_START:g} s; substeps: its [controller] substeps, but for a mission "
                "on a continuous loop the RK4 sub-steps of its plan, at most 256). Needs a C "
                "compiler and the 'fmi' "
                "extra (FMPy's FMI 2.0 headers).")
    cli.shared(p, "preset", "scenario", "saturation", "gain", "out")
    return p


def run(args):
    s = cli.scenario(args)
    params.validate(s)
    if s.solver.feedback != "output":
        raise errors.InputError(f"solver.feedback = {s.solver.feedback!r}: the controller FMU "
                                "is the output-feedback controller (Section 5: eta measured, "
                                "the observers inside); set solver.feedback = 'output' to "
                                "build it")
    # what the two FMUs do not model is the importing tool's to add: said, not dropped silently
    left = [f"[{g}]" for g in params.departures_active(s)]
    if s.controller.delay:
        left.append(f"controller.delay = {s.controller.delay} (libcosim's fixed-step "
                    "algorithm delays by one period itself, docs/deployment.md)")
    if left:
        warnings.warn(f"the FMUs do not model {', '.join(left)}: the importing tool adds "
                      "sensor errors, actuator limits, waves or model error itself",
                      params.UnusedSettingWarning)
    saturation = s.solver.saturation
    if saturation not in loader.manifest()["saturations"]:
        raise errors.InputError(f"solver.saturation {saturation!r} (--saturation or the "
                                f"scenario's): not generated; choose one of "
                                f"{sorted(loader.manifest()['saturations'])}")
    # the reference the FMU starts with is the scenario's, or nothing is built (exit 2): a
    # schedule goes into the schedule parameters (one tau_rd switch at most, tau_ud constant),
    # a [mission] into the mission parameters (the FMU's guidance flies it at each sample)
    plan = getattr(args, "_mission_plan", None)
    if plan is None:
        base, m = s, None
        try:
            tau_ud0, before, switch, after = fmu.reference_schedule(s)
        except fmu.FMUReferenceError as e:
            raise fmu.FMUReferenceError(f"{cli.source(args)}: {e}") from None
        reference = {"reference_internal": True, "tau_ud0": tau_ud0, "tau_rd_before": before,
                     "tau_rd_switch_time": switch if switch < 1e300 else None,
                     "tau_rd_after": after}
        Ts, substeps = s.controller.sample_time or fmu.TS_START, s.controller.substeps
    else:
        base, m = cli.scenario(args, with_mission=False), plan.mission
        start = fmu.mission_start_values(base, m)
        Ts, substeps = start["Ts"], start["substeps"]
        if base.controller.sample_time is None:     # the FMU is sampled-data, odin sim was not
            warnings.warn(f"{cli.source(args)}: its loop is continuous and the "
                          f"controller FMU is sampled-data: it starts at Ts = {Ts:g} s (the "
                          f"mission's guidance period) with substeps = {substeps}, the loop "
                          f"`odin sim --sample-time {Ts:g} --substeps {substeps}` flies, not "
                          "the continuous one of odin sim", fmu.SampledFMUWarning)
        reference = {"mission_internal": True, "n_waypoints": start["n_waypoints"],
                     "guidance_period_s": Ts, "stop_time_s": s.solver.t_final,
                     "note": "the FMU's guidance computes the reference at each sample "
                             "(mission_internal); after the last waypoint it loiters until "
                             "the master stops, odin sim stops at stop_time_s"}
    out = cli.outdir(args)
    from .. import output
    names = (f"odin_controller_{saturation}.fmu", "odin_plant.fmu")
    with output.OutputSet(out, owns=names + (output.METADATA,)) as o:
        paths = fmu.build(o.dir, saturation, base, mission=m)
        scenario = s.as_dict()
        extra = {}
        if plan is not None:
            # one tau_rd step per guidance sample (tens of thousands): the FMU computes them,
            # the metadata keeps the mission that makes them
            for key, n in (("tau_rd_steps", len(plan.tau_rd)),
                           ("tau_ud_steps", len(s.reference.tau_ud_steps))):
                scenario["reference"][key] = {
                    "from": "mission", "steps": n,
                    "note": "odin.mission's guidance, computed inside the controller FMU at "
                            "each sample (mission_internal); the mission is under 'mission'"}
            extra["mission"] = json.loads(json.dumps(plan.as_dict(), default=cli.jsonable))
        final = o.commit(cli.metadata(args, scenario=scenario, fmus={
            "controller": {"file": paths[0].name, "Ts_start_s": Ts,
                           "substeps_start": substeps, "reference": reference},
            "plant": {"file": paths[1].name}}, **extra))
    for n in names:
        print(final / n)
    print(final / output.METADATA)
    return 0


def main(argv=None):
    return cli.module_main(configure, run, "python -m odin.commands.fmu", "fmu",
                           __doc__.split("\n\n")[0], argv)


if __name__ == "__main__":
    sys.exit(main())
