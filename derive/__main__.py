"""python -m derive OUT (make derive): derive the design and write generated/ into OUT."""
import sys

try:
    from .emit import main
except ModuleNotFoundError as e:     # a bare machine: say what to install, no traceback
    sys.exit(f"error: make derive needs the Python package {e.name!r}, which is not installed "
             "here: pip install -e '.[derive]' installs what the derivation uses (run it in "
             "the environment that holds odin, or set PYTHON=... for make)")

main()
