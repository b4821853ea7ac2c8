"""python -m odin: the `odin` command line (odin.console, then odin.cli)."""
import sys

from .console import main

sys.exit(main())
