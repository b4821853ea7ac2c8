"""python -m odin.sim: the paper's Section 6 experiment, as `odin sim` (odin.commands.sim); the
figure's process is forked first, as the console script does (odin.console)."""
import sys

if __name__ == "__main__":
    from odin.console import main
    sys.exit(main(["sim", *sys.argv[1:]]))
