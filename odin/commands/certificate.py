"""odin certificate: the command line over odin.certificate (its options and run; odin.certificate holds
what it runs, for Python users too)."""
from __future__ import annotations

import importlib.util
import math
import sys
import textwrap

import numpy as np

from .. import certificate, cli, errors, params

# `odin certificate --help` describes the command with its library module's text
__doc__ = certificate.__doc__


def configure(p):
    """The options of `odin certificate` (and `odin certificate`)."""
    p.epilog = textwrap.fill(
        "Prints one row per segment and writes certificate.csv, its units "
        "certificate.units.csv and metadata.json into --out. "
        "Needs the 'sdp' extra (cvxpy, Clarabel, mpmath). The Hessian is taken by CasADi's "
        "automatic differentiation through the serialized functions, so --backend does not "
        "apply.", break_on_hyphens=False)
    cli.shared(p, "preset", "scenario", "feedback", "saturation", "gain", "out")
    p.add_argument("--segment", choices=list(certificate.SEGMENTS) + ["both"], default="both",
                   help="steady state of the Section 6 reference: the straight line "
                        "(psi_d = 0) or the circle (every phase) (default both)")
    p.add_argument("--phases", type=int, default=None,
                   help=f"phases sampled on the circle (default {certificate.N_PHASES})")
    p.add_argument("--solver", choices=("CLARABEL", "SCS"), default="CLARABEL",
                   help="SDP solver of cvxpy (default CLARABEL)")
    return p


def run(a):
    if a.phases is not None and a.segment == "line":
        raise errors.InputError(f"--phases {a.phases} sets the phases sampled on the circle, "
                                "and --segment line has none: leave --phases out, or give "
                                "--segment circle or both")
    a.phases = certificate.N_PHASES if a.phases is None else a.phases
    certificate.check_work(a.phases)      # before any work; certificate.family checks again
    s = cli.scenario(a, with_mission=False)
    if getattr(a, "_scenario_tables", {}).get("mission") is not None:
        import warnings
        warnings.warn(f"{a._scenario_file}: its [mission] is not certified: odin certificate "
                      "takes the steady states of the scenario's [reference] (the line and "
                      "the circle), with its vehicle, bounds and gains",
                      params.UnusedSettingWarning)
    s = certificate.scenario_of(s, s.solver.feedback)   # validated, its loads inside the bounds
    missing = [m for m in ("cvxpy", "clarabel", "mpmath") if importlib.util.find_spec(m) is None]
    if missing:
        raise errors.InputError(f"{', '.join(missing)} missing: odin certificate needs the "
                                "'sdp' extra: " + errors.install_extra("sdp"))
    out = cli.outdir(a)
    label = cli.source(a).removeprefix("preset ").removeprefix("scenario ")
    mode = s.solver.feedback
    segs = list(certificate.SEGMENTS) if a.segment == "both" else [a.segment]
    print("H(rho, phi) = d^2 V4'/de^2 at e = 0, e = (X1e, X2e in the path frame, psi_e, "
          "r_e), estimate errors 0. t: the SDP's largest margin, H + t I <= 0 at the sampled "
          "phases, rho >= 0; lmax: max eigenvalue of H at its rho; gamma: decay rate of V4 "
          "(V4' <= -gamma V4 to second order) at that rho, at the samples and bounded over every "
          "phase (1/s); H3[r_e,r_e] = 2 (J k3 - d_r - beta_r1 k4).")
    if a.gain:
        print(f"gain overrides: {dict(a.gain)}")
    print(f"{'preset':6} {'fb':2} {'segment':7} {'t':>10} {'rho':>30} {'lmax numpy':>11} "
          f"{'lmax mpmath':>11} {'gamma samp':>10} {'gamma all':>10} {'H3[r,r]':>7}  answer",
          flush=True)
    status, rows, failed = 0, [], []
    for sg in segs:
        try:
            row = certificate.certify(certificate.Case(s, mode, sg), None, a.phases, a.solver)
        except (certificate.CertificateError, np.linalg.LinAlgError, ArithmeticError) as exc:
            print(f"error: {label} {mode} {sg}: {type(exc).__name__}: {exc}; the rows "
                  "printed above stand", file=sys.stderr)
            failed.append(sg)
            status = 1
            continue
        ans = row["answer"]
        rho = "(" + ", ".join(f"{x:.4g}" for x in ans.rho) + ")"
        g_s, g_all, _ = row["every_phase"] or (math.nan, math.nan, 0)
        if ans.t <= 0:
            sv = row.get("s")
            ok = sv is not None and sv[0] > 0 and min(sv[1:]) >= 0
            text = (f"NO rho >= 0: exact dual certificate s0 = {float(sv[0]):.6g} > 0, "
                    f"s1..s3 = {', '.join(f'{float(x):.3g}' for x in sv[1:])} >= 0"
                    if ok else "infeasible at the samples; dual certificate NOT verified")
            status = status if ok else 1
        elif row["t_all"] is not None:
            text = (f"FEASIBLE at every phase: H <= -{row['t_all']:.4g} I, "
                    f"V4' <= -{g_all:.4g} V4 to second order")
        else:
            text = ("feasible at the sampled phases; the bound between phases does "
                    "not close: raise --phases")
        if ans.status != "optimal":
            text += f" (solver status {ans.status})"
        lm = row["lambda_max"]
        print(f"{label[:6]:6} {mode:2} {sg:7} {ans.t:10.5g} {rho:>30} {lm[0]:11.5g} "
              f"{lm[1]:11.5g} {g_s:10.4g} {g_all:10.4g} "
              f"{row['r_e_diagonal'][3]:7.4g}  {text}", flush=True)
        if row.get("ranges") is not None:
            print("    feasible set at the samples (closure), each rho_i over it: " +
                  ", ".join(f"rho{i + 1} in [{lo:.4g}, "
                            f"{'unbounded' if hi >= certificate.RHO_CAP * (1 - 1e-6) else f'{hi:.4g}'}]"
                            for i, (lo, hi) in enumerate(row["ranges"])), flush=True)
        rows.append(dict(zip(certificate.CSV_COLUMNS, (label, mode, sg, ans.t,
                                           *ans.rho, lm[0], lm[1], g_s, g_all,
                                           row["r_e_diagonal"][3], text))))
    import csv
    import io
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=certificate.CSV_COLUMNS, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    from .. import output
    paths = cli.write_outputs(a, out, {"certificate.csv": buf.getvalue(),
                                       "certificate.units.csv": output.units_text(certificate.CSV_COLUMNS)},
                              columns=output.column_info(certificate.CSV_COLUMNS),
                              scenario=s.as_dict(), segments_failed=failed,
                              complete=not failed)
    print("wrote " + ", ".join(map(str, paths)))
    return status


def main(argv=None):
    return cli.module_main(configure, run, "python -m odin.commands.certificate", "certificate",
                           __doc__.split("\n\n")[0], argv)


if __name__ == "__main__":
    sys.exit(main())
