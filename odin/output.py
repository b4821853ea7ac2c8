"""Writing a run: NPZ and CSV time series and a JSON metadata record.

Columns (CSV) and arrays (NPZ) are named in README.md, section "Output files".
"""
from __future__ import annotations

import json
import pathlib
import platform

import casadi as ca
import numpy as np

from . import __version__, loader


def columns(result):
    """Ordered (name, 1-D array) pairs: t, every closed-loop state, every diagnostic element."""
    cols = [("t", result.t)]
    cols += [(n, result.x[:, i]) for i, n in enumerate(result.state_names)]
    seen = {n for n, _ in cols}
    for out, arr in result.diag.items():
        for i, n in enumerate(result.diag_names[out]):
            if n in seen:  # diagnostics repeat no state name today; keep names unique anyway
                n = f"{out}.{n}"
            seen.add(n)
            cols.append((n, arr[:, i]))
    return cols


def metadata(result, wall_time=None, lib=None):
    m = loader.manifest()
    return {
        "odin": __version__, "casadi": ca.__version__, "numpy": np.__version__,
        "python": platform.python_version(), "generated_sha256": loader.generated_hash(),
        "generated_with": {"sympy": m["sympy"], "casadi": m["casadi"]},
        "backend": lib.backend if lib else None, "complete": result.complete,
        "integrator_stats": result.stats, "wall_time_s": wall_time,
        "scenario": result.scenario.as_dict(),
    }


def write(result, outdir, wall_time=None, lib=None):
    """Write timeseries.npz, timeseries.csv and metadata.json into outdir; return the paths."""
    outdir = pathlib.Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    cols = columns(result)
    npz = outdir / "timeseries.npz"
    arrays = {n: a for n, a in cols}
    arrays["state"] = result.x
    arrays["state_names"] = np.array(result.state_names)
    np.savez(npz, **arrays)
    csv = outdir / "timeseries.csv"
    np.savetxt(csv, np.column_stack([a for _, a in cols]), delimiter=",",
               header=",".join(n for n, _ in cols), comments="", fmt="%.12g")
    meta = outdir / "metadata.json"
    meta.write_text(json.dumps(metadata(result, wall_time, lib), indent=1) + "\n")
    return [npz, csv, meta]
