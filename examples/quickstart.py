"""Quick start: the fast preset (K2 = 600 I), output feedback, 60 s; when do all tracking
errors stay below 1e-3, and where do the disturbance estimates end up?

    python examples/quickstart.py [OUTDIR]      (default out/examples/quickstart)
"""
import pathlib
import sys

import numpy as np

from odin import core, output, params, plots

out = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "out/examples/quickstart")

s = params.fast()                  # a frozen Scenario: the Section 6 experiment with K2 = 600 I
r = core.simulate(s)               # validates, compiles the generated C once, runs dop853

e = np.abs(r.diag["errors"]).max(axis=1)          # largest tracking error at each sample
above = np.nonzero(e >= 1e-3)[0]
print(f"largest tracking error at t = {r.t[-1]:g} s: {e[-1]:.3g}")
print(f"all tracking errors < 1e-3 from t = {r.t[above[-1] + 1]:g} s")
for name in r.diag_names["tau_hat"]:
    print(f"{name} = {r.series('tau_hat', name)[-1]:.4f}")
print(f"true loads: tau_Eu = {s.loads.tau_Eu:g} N, tau_Ev = {s.loads.tau_Ev:g} N, "
      f"tau_Er = {s.loads.tau_Er:g} N m")

# one output set: timeseries.npz, .csv, .units.csv, fig2.png and metadata.json, which lists them
paths = output.write(r, out, figure=plots.fig2(r, plots.title(s, "preset fast")))
print("wrote " + ", ".join(map(str, paths)))
