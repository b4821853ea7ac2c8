"""odin ts_table: the command line over odin.ts_table (its options and run; odin.ts_table holds
what it runs, for Python users too)."""
from __future__ import annotations

import argparse
import sys
import numpy as np
from .. import cli, core, errors, params, sampled
from .. import ts_table  # noqa: E402

# `odin ts_table --help` describes the command with its library module's text
__doc__ = ts_table.__doc__


def main(argv=None):
    """python -m odin.commands.ts_table: print the table (no options but --help)."""
    def go(argv):
        cli.Parser(prog="python -m odin.commands.ts_table", description=__doc__,
                   formatter_class=argparse.RawDescriptionHelpFormatter).parse_args(argv)
        ts_table.table()
        return 0
    return errors.run(go, argv, prog="python -m odin.commands.ts_table")


if __name__ == "__main__":
    sys.exit(main())
