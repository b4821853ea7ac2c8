"""python -m odin: the `odin` command line (odin.cli)."""
import sys

from .cli import main

sys.exit(main())
