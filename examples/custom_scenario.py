"""A scenario of one's own: a heavier surge load, state feedback, a longer run; saved as a
TOML scenario file that `odin sim --scenario FILE` runs, then read back and simulated.

    python examples/custom_scenario.py [OUTDIR]   (default out/examples/custom)
"""
import pathlib
import sys

import numpy as np

from odin import core, params, scenario

out = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "out/examples/custom")
out.mkdir(parents=True, exist_ok=True)

s = params.fast(feedback="state", t_final=80.0)       # state feedback (Section 4), 80 s
s = s.replace(loads={"tau_Eu": 250.0})            # inside its bounds (8): [93.75, 281.25] N
params.validate(s)                                 # raises ParameterError naming what fails

path = out / "heavy_surge_load.toml"
path.write_text(scenario.to_toml(s, "fast"))       # every parameter, by name
print(f"wrote {path}; run it with: odin sim --scenario {path}")

r = core.simulate(scenario.load(path))             # the file gives back the same scenario
est = r.series("tau_hat", "tau_hat_Eu")
print(f"tau_hat_Eu: {est[0]:.2f} N at t = 0, {est[-1]:.4f} N at t = {r.t[-1]:g} s "
      f"(true {s.loads.tau_Eu:g} N)")
print(f"largest tracking error at the end: {np.abs(r.diag['errors'][-1]).max():.3g}")
