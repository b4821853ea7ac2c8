"""odin app: the command line over odin.app (its options and run; odin.app holds
what it runs, for Python users too)."""
from __future__ import annotations

import concurrent.futures
import dataclasses
import functools
import io
import ipaddress
import logging
import math
import os
import pathlib
import re
import sys
import threading
import time
import tomllib
import warnings
import numpy as np
from .. import cli, core, errors, loader, mission, params, sampled, scenario as scenario_mod
from .. import app  # noqa: E402

# `odin app --help` describes the command with its library module's text
__doc__ = app.__doc__


def configure(p):
    p.add_argument("--host", default=app.DEFAULT_HOST,
                   help="address to listen on (default 127.0.0.1, this machine only; another "
                        "address makes the page reachable from the network, without any "
                        "authentication)")
    p.add_argument("--port", type=int, default=0,
                   help="port to listen on (default 0: a free port)")
    cli.shared(p, "preset", "scenario", "feedback", "saturation", "gain", "backend")
    p.add_argument("--out", type=cli.path, default=None, metavar="DIR",
                   help="the one folder the page reads scenario files from and writes its "
                        "exports to, created if missing (default out/app)")
    return p


def run(args):
    host, loopback = app.check_host(args.host)
    if not 0 <= args.port <= 65535:
        raise errors.InputError(f"--port {args.port}: must be 0 (a free port) .. 65535")
    from .. import output
    folder = args.out if args.out is not None else pathlib.Path("out") / "app"
    output.check_writable(folder, "--out")
    app.require_bokeh()
    initial = None
    if any(getattr(args, n, None) is not None
           for n in ("scenario", "preset", "feedback", "saturation", "gain")):
        # now: a bad file or an old spelling is an error before serving (inadmissible gains
        # are not: the page shows which condition fails)
        params.validate_numbers(cli.scenario(args))
        s = cli.scenario(args, with_mission=False)    # the page applies the mission itself
        table = None
        if getattr(args, "scenario", None) is not None:
            table = mission.file_table(cli.scenario_path(args.scenario))
        initial = (f"command line: {cli.source(args)}", lambda: s, table)
    folder.mkdir(parents=True, exist_ok=True)     # once the input is known to be good
    app.quiet_logs()

    def ready(url):
        warn = "" if loopback else (" (listening beyond this machine: anyone who reaches "
                                    "it can use the page)")
        print(f"odin app: serving {url} (folder {folder}); Ctrl-C stops{warn}", flush=True)

    try:
        app.serve(host, args.port, folder, initial, args.backend, ready)
    except KeyboardInterrupt:
        raise errors.Interrupted(f"the page stopped; exports in {folder} are kept") from None
    return 0


def main(argv=None):
    return cli.module_main(configure, run, "python -m odin.commands.app", "app", __doc__, argv)


if __name__ == "__main__":
    sys.exit(main())
