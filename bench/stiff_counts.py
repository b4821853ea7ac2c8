"""Work counts of the stiff methods on the 60-s Section 6 state-feedback run: how many steps,
right-hand sides, Jacobians and LU factorizations LSODA (scipy.integrate.odeint, the same
Fortran as numbalsoda's) and scipy's solve_ivp BDF and Radau need at rtol = atol = 1e-10, on
odin's own right-hand side and its generated exact Jacobian (jac_ode_sf). Times are not
measured here (the callbacks are Python): docs/speed.md multiplies these counts by the C costs
of the bench to bound what a BDF in C could reach, and compares them with odin's bdf (SciPy's
BDF in C, `make bench`), whose counts are solve_ivp BDF's to 2 %.

    python bench/stiff_counts.py
"""
from __future__ import annotations

import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
from scipy.integrate import odeint, solve_ivp  # noqa: E402

from odin import core, loader, params  # noqa: E402

sys.path.insert(0, str(ROOT / "bench"))
import peers  # noqa: E402

TOL = 1e-10


def main():
    s = params.paper(feedback="state")
    lib = loader.library(s.solver.saturation)
    fname = "ode_sf"
    rhs, jac = peers.odin_functions(lib, fname)
    grid, x0 = core.output_grid(s), core.initial_state(lib, s)
    segs = core.segments(s)
    pv = [core.parameter_vector(lib, fname, s, cmd, trd) for _, _, cmd, trd in segs]
    print(f"state feedback, 60 s, {len(grid)} samples, rtol = atol = {TOL:g}, "
          f"{len(segs)} segments")
    finals = {}
    tot = dict(steps=0, rhs=0, jac=0, bdf_samples=0)
    x_ = x0
    for (a, b, _, _), pp in zip(segs, pv):
        tout = grid[(grid >= a - 1e-12) & (grid <= b + 1e-12)]
        y, info = odeint(lambda y, tt: rhs(y, pp, tt), x_, tout,
                         Dfun=lambda y, tt: jac(y, pp, tt), rtol=TOL, atol=TOL,
                         full_output=True, mxstep=100000)
        x_ = y[-1]
        tot["steps"] += int(info["nst"][-1])
        tot["rhs"] += int(info["nfe"][-1])
        tot["jac"] += int(info["nje"][-1])
        tot["bdf_samples"] += int(np.sum(info["mused"] == 2))
    finals["LSODA"] = x_
    print(f"  LSODA (odeint): {tot['steps']} steps, {tot['rhs']} right-hand sides, "
          f"{tot['jac']} Jacobians (one LU each); BDF at {tot['bdf_samples']} of "
          f"{len(grid) - len(segs)} samples")
    for method in ("BDF", "Radau"):
        tot = dict(nfev=0, njev=0, nlu=0)
        x_ = x0
        for (a, b, _, _), pp in zip(segs, pv):
            tout = grid[(grid >= a - 1e-12) & (grid <= b + 1e-12)]
            sol = solve_ivp(lambda tt, y: rhs(y, pp, tt), (a, b), x_,
                            method=method, t_eval=tout, rtol=TOL, atol=TOL,
                            jac=lambda tt, y: jac(y, pp, tt))
            if not sol.success:
                raise SystemExit(f"{method}: {sol.message}")
            x_ = sol.y[:, -1]
            for k in tot:
                tot[k] += int(getattr(sol, k))
        finals[method] = x_
        print(f"  solve_ivp {method}: {tot['nfev']} right-hand sides, {tot['njev']} "
              f"Jacobians, {tot['nlu']} LU factorizations")
    ref = core.simulate(s.replace(solver={"rtol": 1e-12, "atol": 1e-12,
                                          "integrator": "cvodes"}), lib).x[-1]
    for k, v in finals.items():
        print(f"  {k}: final state within {np.max(np.abs(v - ref)):.1e} of CVODES at 1e-12")
    return 0


if __name__ == "__main__":
    sys.exit(main())
