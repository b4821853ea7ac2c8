"""Compare the paper's gains with the fast preset: condition (47), the slowest local time
constant the gains check predicts, and the error the simulation leaves after 60 s.

    python examples/compare_gains.py
"""
import numpy as np

from odin import core, gains, loader, params

lib = loader.library()             # the generated functions for the default saturation function (tanh)
print("| gains | margin of (47) (N) | slowest time constant (s) | max |X1e| at 60 s (m) |")
print("|---|---|---|---|")
for name in ("paper", "fast"):
    s = params.PRESETS[name]()
    lhs, rhs, margin = params.condition_47(s)
    tau = gains.local_modes(lib, s)["line"]["time_constant"]
    r = core.simulate(s, lib)
    X1e = np.hypot(r.series("errors", "X1e1"), r.series("errors", "X1e2"))
    print(f"| {name} | {margin:.1f} | {tau:.4g} | {X1e[-1]:.3g} |")
