"""odin fmu: the command line over odin.fmu (its options and run; odin.fmu holds
what it runs, for Python users too)."""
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
from .. import cli, errors, loader, params
from .. import fmu  # noqa: E402

# `odin fmu --help` describes the command with its library module's text
__doc__ = fmu.__doc__


def configure(p):
    """The options of `odin fmu` (and `odin fmu`)."""
    p.epilog = ("Writes odin_controller_<saturation>.fmu, odin_plant.fmu and metadata.json into "
                "--out (default out/fmu); the FMUs' start values are the scenario's (Ts: its "
                f"[controller] sample_time, else {fmu.TS_START:g} s; substeps: its [controller] "
                "substeps). Needs a C compiler and the 'fmi' extra (FMPy's FMI 2.0 headers).")
    cli.shared(p, "preset", "scenario", "saturation", "gain", "out")
    return p


def run(args):
    s = cli.scenario(args)
    params.validate(s)
    saturation = s.solver.saturation
    if saturation not in loader.manifest()["saturations"]:
        raise errors.InputError(f"solver.saturation {saturation!r} (--saturation or the "
                                f"scenario's): not generated; choose one of "
                                f"{sorted(loader.manifest()['saturations'])}")
    out = cli.outdir(args)
    from .. import output
    names = (f"odin_controller_{saturation}.fmu", "odin_plant.fmu")
    with output.OutputSet(out, owns=names + (output.METADATA,)) as o:
        paths = fmu.build(o.dir, saturation, s)
        c = s.controller
        final = o.commit(cli.metadata(args, scenario=s.as_dict(), fmus={
            "controller": {"file": paths[0].name, "Ts_start_s": c.sample_time or fmu.TS_START,
                           "substeps_start": c.substeps},
            "plant": {"file": paths[1].name}}))
    for n in names:
        print(final / n)
    print(final / output.METADATA)
    return 0


def main(argv=None):
    return cli.module_main(configure, run, "python -m odin.commands.fmu", "fmu",
                           __doc__.split("\n\n")[0], argv)


if __name__ == "__main__":
    sys.exit(main())
