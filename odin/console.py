"""The `odin` console script (and python -m odin): for `odin sim` the figure's process is
started first (odin.render.start_early: forked after NumPy, before CasADi and the runtime are
imported; not with --no-plot, --help or --version), then odin.cli.main runs the command.

Only the standard library and NumPy are imported before the fork: odin.cli imports the runtime.
"""
import sys


def main(argv=None):
    """Entry point; returns the exit code of odin.cli.main (130 for a Ctrl-C while the
    command is still being imported, before odin.errors' boundary is in place)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        if argv[:1] == ["sim"]:
            import numpy  # noqa: F401 - the figure's process needs it: imported before the fork
            from . import render
            render.start_early(argv[1:])
        from . import cli
    except KeyboardInterrupt:
        print("interrupted: nothing was written", file=sys.stderr)
        return 130
    return cli.main(argv)
