"""Writes embedded/guidance_script.h, the scripted input of the guidance step in the embedded
check (`make embedded`).

The mission is the shipped transit (scenarios/transit.toml: five waypoints, four legs at 4 and
3 m/s, then a 60-s loiter; 180 s): its waypoints, the leg commands d_l U_leg, the guidance
settings odin.mission derives for it, and the reference states (x_d, y_d, psi_d, u_d, v_d,
r_d) of the Python guidance loop (odin.mission.apply, engine 'python') at every STRIDE-th
guidance sample (T_g = 0.05 s, so every 0.5 s: at most 2 m of travel between two, well inside
the 5-m acceptance circles, so no circle is stepped over), with the leg, tau_ud command and
tau_rd the Python guidance gave at each: the independent reference the host build is checked
against (tests/test_embedded.py). Numbers are C99 hexadecimal literals, exact in double.
Re-run: python embedded/guidance_script.py
"""
import pathlib

import numpy as np

from odin import mission

HERE = pathlib.Path(__file__).resolve().parent
SCENARIO = HERE.parent / "scenarios" / "transit.toml"
STRIDE = 10


def _arr(name, vals, dims):
    vals = np.asarray(vals, dtype=float)
    if vals.ndim == 1:
        body = ", ".join(float(v).hex() for v in vals)
    else:
        body = ",\n  ".join("{" + ", ".join(float(v).hex() for v in row) + "}" for row in vals)
    return f"static const double {name}{dims} = {{\n  {body}}};\n"


def plan():
    base, m = mission.load_scenario(SCENARIO)
    _, p = mission.apply(base, m, engine="python")
    return m, p


def samples(p):
    """The scripted sample indices and the Python guidance's (leg, tau_ud_cmd, tau_rd) there."""
    n_in = len(p.tau_rd)       # the final sample carries no inputs
    ks = np.arange(0, n_in, STRIDE)
    expected = np.column_stack([np.asarray(p.leg)[ks], np.asarray(p.tau_ud_cmd)[ks],
                                np.asarray(p.tau_rd)[ks]])
    return ks, expected


def main():
    m, p = plan()
    cfg = p.settings
    ks, expected = samples(p)
    ref = np.asarray(p.ref, float)[ks, :6]
    wp = np.asarray(p.waypoints, float)
    c = [cfg["acceptance_radius"], cfg["lookahead"], cfg["tau_rd_max"], cfg["heading_gain"],
         cfg["loiter_tau_rd"], cfg["guidance_period"]]
    text = ("/* Scripted input of the embedded check's guidance step, written by "
            "embedded/guidance_script.py (see there); do not edit. */\n"
            "#ifndef ODIN_GUIDANCE_SCRIPT_H\n#define ODIN_GUIDANCE_SCRIPT_H\n"
            f"#define GSCRIPT_N {len(ks)}\n#define GSCRIPT_NWP {len(wp)}\n"
            f"#define GSCRIPT_SUBSTEPS {int(cfg['rk4_substeps'])}\n"
            + _arr("gscript_wp", wp.ravel(), f"[{2 * len(wp)}]")
            + _arr("gscript_tau_cmd", cfg["tau_ud_cmd"], f"[{len(wp) - 1}]")
            + "/* acceptance_radius, lookahead, tau_rd_max, heading_gain, loiter_tau_rd, "
              "period */\n"
            + _arr("gscript_cfg", c, "[6]")
            + _arr("gscript_ref", ref, f"[{len(ks)}][6]")
            + "/* the Python guidance at these samples: leg, tau_ud_cmd, tau_rd */\n"
            + _arr("gscript_expected", expected, f"[{len(ks)}][3]")
            + "#endif\n")
    (HERE / "guidance_script.h").write_text(text)


if __name__ == "__main__":
    main()
