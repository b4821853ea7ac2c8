"""Writes embedded/script.h, the scripted input of the embedded check (`make embedded`).

The script is what a port is checked with: the measurements eta_k of a sampled-data closed loop
(fast preset, output feedback, sigma = tanh, Ts = 10 ms, 2 sub-steps, plant by CVODES at 1e-12;
odin.sampled) for the first SCRIPT_N samples, the commands in force at each, the parameter
vector p and the controller's initial states (xi at the centre of the observers' bounds). The
driver (embedded/drive.c) feeds these measurements to the controller step in open loop, its own
states fed back, so every build sees exactly the same inputs; numbers are C99 hexadecimal
literals, exact in double. Re-run: python embedded/script.py [N] (default 100).
"""
import pathlib
import sys

import numpy as np

from odin import loader, params, sampled

HERE = pathlib.Path(__file__).resolve().parent
TS, SUBSTEPS = 0.01, 2


def _arr(name, vals, dims):
    vals = np.asarray(vals, dtype=float)
    if vals.ndim == 1:
        body = ", ".join(float(v).hex() for v in vals)
    else:
        body = ",\n  ".join("{" + ", ".join(float(v).hex() for v in row) + "}" for row in vals)
    return f"static const double {name}{dims} = {{\n  {body}}};\n"


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    n = int(argv[0]) if argv else 100
    s = params.fast(t_final=(n - 1) * TS, dt=TS, rtol=1e-12, atol=1e-12).replace(
        controller={"sample_time": TS, "substeps": SUBSTEPS})
    lib = loader.library("tanh")
    r = sampled.simulate(s, lib)
    assert len(r.t) == n, (len(r.t), n)
    z0, order = sampled.initial_z(lib, s)
    val = dict(zip(order, z0))
    names = {a: lib.names("step_of", "inputs", a) for a in ("meas", "xi", "ref", "pre", "p")}
    values = s.named_values()
    p = [values[k] for k in names["p"]]
    cmd = sampled.commands(s, r.t)
    meas = r.x[:, :3]
    text = ("/* Scripted input of the embedded check, written by embedded/script.py (see there);"
            " do not edit. */\n#ifndef ODIN_SCRIPT_H\n#define ODIN_SCRIPT_H\n"
            f"#define SCRIPT_N {n}\n#define SCRIPT_TS {TS!r}\n#define SCRIPT_SUBSTEPS {SUBSTEPS}\n"
            + _arr("script_p", p, f"[{len(p)}]")
            + _arr("script_xi0", [val[k] for k in names["xi"]], "[6]")
            + _arr("script_ref0", [val[k] for k in names["ref"]], "[6]")
            + _arr("script_pre0", [val[k] for k in names["pre"]], "[3]")
            + _arr("script_meas", meas, f"[{n}][3]")
            + _arr("script_cmd", cmd, f"[{n}][3]")
            + "#endif\n")
    (HERE / "script.h").write_text(text)


if __name__ == "__main__":
    main()
