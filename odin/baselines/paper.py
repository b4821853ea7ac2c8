"""The paper's controller as a callable of the comparison loop (odin.baselines.loop).

At each sample it calls the generated step function step_<feedback> (derive/sampled.py), the
very function odin.sampled runs: the controls from the measurement and the controller's states,
and those states (observers (69) or (24), reference model (9), tau_ud prefilter) advanced over
the period by RK4 sub-steps. tests/test_baselines.py checks that this loop reproduces
odin.sampled's run of the same scenario.
"""
from __future__ import annotations

import numpy as np

from .. import loader, params, sampled


class Paper:
    """Inverse optimal tracking control with the paper's observers, gains of the scenario."""
    name = "paper"
    extra_time = 0.0

    def __init__(self, scenario=None):
        self.scenario = scenario   # None: the run's scenario (its gains)

    def start(self, ctx):
        s = self.scenario or ctx.scenario
        lib, mode = ctx.lib, ctx.mode
        self.ctx = ctx
        # the compiled step function even where the loop's plant runs serialized (full model)
        self.f = loader.library(lib.saturation).function(f"step_{params.SUFFIX[mode]}")
        values = s.named_values()
        step = f"step_{params.SUFFIX[mode]}"
        self.p = np.array([values[n] for n in lib.names(step, "inputs", "p")])
        z0, order = sampled.initial_z(lib, s)
        val = dict(zip(order, z0))
        self.names = {a: lib.names(step, "inputs", a) for a in ("xi", "ref", "pre")}
        self.xi, self.ref, self.pre = (np.array([val[n] for n in self.names[a]])
                                       for a in ("xi", "ref", "pre"))
        self.Ts, self.n = float(ctx.Ts), int(ctx.scenario.controller.substeps)
        self.tau_hat = None

    def step(self, k, meas):
        tau, th, xi, ref, pre = self.f(self.Ts, self.n, meas, self.xi, self.ref, self.pre,
                                       self.ctx.cmd[k], self.p)
        self.xi, self.ref, self.pre = (np.array(v).ravel() for v in (xi, ref, pre))
        self.tau_hat = np.array(th).ravel()
        return np.array(tau).ravel()
