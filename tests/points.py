"""Seeded random input points for the generated functions.

Parameters are the Section 6 values scaled by random factors in [0.7, 1.3]; states and
reference values are drawn around a running vehicle, so that (47) holds and alpha_psi's
denominator stays away from zero (the region where the design is defined)."""
import numpy as np

from odin import params

_SCALES = {"x": 10, "y": 10, "psi": 3, "u": 3, "v": 1, "r": 0.5, "x_d": 10, "y_d": 10,
           "psi_d": 3, "u_d": 3, "v_d": 0.5, "r_d": 0.5, "dtau_ud": 50, "ddtau_ud": 20,
           "tau_rd": 10, "Xhat21": 3, "Xhat22": 3, "r_hat": 0.5}


def base_values():
    s = params.paper()
    vals = s.named_values()
    vals.update(tau_ud=s.reference.tau_ud0, tau_ud_cmd=s.reference.tau_ud0, omega_ud=1.0,
                tau_rd=1.33 * s.vehicle.J)
    return vals


def draw(rng, names):
    base = base_values()
    out = []
    for n in names:
        if n in base and n not in _SCALES:
            out.append(base[n] * rng.uniform(0.7, 1.3) if base[n] != 0 else 0.0)
        else:
            out.append(rng.normal(0.0, _SCALES.get(n, 1.0)))
    return np.array(out)
