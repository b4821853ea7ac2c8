"""Standalone C for a vehicle: generated/<sigma>/odin_controller_<sigma>.c/.h and
generated/odin_plant.c/.h.

The controller file holds only what a vehicle runs: the observer initialization
(observer_centre), the continuous controller (40), (65), one RK4 sub-step of the
controller-side ODEs and the sampled-data step of derive/sampled.py written as a plain C loop
around them (its work arrays on the stack, a few hundred bytes), for both feedback modes. It is CasADi's self-contained C (no CasADi
runtime, only <math.h>; no heap: every function takes its work arrays from the caller, of the
sizes the header defines, so it is reentrant). The plant file holds model (7) and one RK4 step
of it, for simulators, the C example and the plant FMU.

CasADi writes every internal function with the full argument list (arg, res, iw, w, mem)
whether it uses them or not; -Wextra rejects that, so each function body is opened with
``(void)`` casts of its parameters, the standard C idiom for a parameter unused on purpose.
The header documents every input and output element, in order, with its unit from
derive/units.py, the table the manifest is written from.
"""
import re

import casadi as ca

from . import units

_DEF = re.compile(r"^((?:static |CASADI_SYMBOL_EXPORT )?[A-Za-z_][\w \*]*?\b(\w+)\(([^()]*)\)) ?\{$",
                  re.M)


def mark_unused_parameters(code):
    """Open every function definition with (void) casts of all its parameters."""
    def repl(m):
        params = [q.strip() for q in m.group(3).split(",")]
        names = [re.split(r"[\s\*]+", q)[-1] for q in params if q and q != "void"]
        if not names:
            return m.group(0)
        return m.group(1) + " {\n  " + " ".join(f"(void){n};" for n in names)
    return _DEF.sub(repl, code)


def _renamed(f, name):
    """The same function under another C name."""
    if f.is_a("SXFunction"):
        ins = f.sx_in()
    else:
        ins = f.mx_in()
    return ca.Function(name, ins, f.call(ins), f.name_in(), f.name_out())


def _doc(cname, entry):
    """C comment documenting every input and output element of one function."""
    lines = [f" * {cname}: {entry['doc']}", " *"]
    for io in ("inputs", "outputs"):
        lines.append(f" *   {io}:")
        for k, (arg, els) in enumerate(entry[io]):
            lines.append(f" *     {'arg' if io == 'inputs' else 'res'}[{k}] {arg} "
                         f"({len(els)} element{'s' if len(els) != 1 else ''}):")
            for i, e in enumerate(els):
                lines.append(f" *       [{i}] {e} [{units.unit(e)}]: {units.meaning(e)}")
    lines.append(" *")
    return lines


def _write(folder, base, header, fns, entries, intro, generate, names=None, extra_c="",
           extra_h=""):
    cg = ca.CodeGenerator(f"{base}.c", {"with_header": True, "prefix": f"{base}_"})
    for f in fns:
        cg.add(f)
    generate(cg, folder)
    doc = ["/*", *[f" * {l}" if l else " *" for l in intro], " *"]
    for n in names or [f.name() for f in fns]:
        doc += _doc(n, entries[n])
    doc += [" */"]
    c = folder / f"{base}.c"
    c.write_text(f"/* {header} */\n" + mark_unused_parameters(c.read_text()) + extra_c)
    h = folder / f"{base}.h"
    text = h.read_text()
    h.write_text(f"/* {header} */\n#ifndef {base.upper()}_H\n#define {base.upper()}_H\n"
                 + "\n".join(doc) + "\n" + text + extra_h + f"#endif /* {base.upper()}_H */\n")
    return [c.name, h.name]


def _call_convention():
    return [
        "Every function f below is called as",
        "  f(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, 0)",
        "with arg[i] pointing to the elements of input i, res[i] to storage for output i, and",
        "work arrays the caller owns: arg of f_SZ_ARG pointers, res of f_SZ_RES pointers,",
        "iw of f_SZ_IW integers, w of f_SZ_W reals (macros below). It returns 0, allocates",
        "nothing and keeps no state between calls, so it is reentrant. Only libm is needed.",
        "casadi_real is double unless defined otherwise before inclusion (-Dcasadi_real=float).",
        "",
        "Sampled-data use, at every sample t_k = k Ts (derive/sampled.py):",
        "  k = 0: xi = observer_centre(meas_0, xi_init, p), ref = initial reference state,",
        "         pre = (tau_ud(0), 0, 0);",
        "  every k: step(Ts, substeps, meas_k, xi, ref, pre, cmd, p) -> tau (hold it until",
        "         t_k + Ts), tau_hat, and xi, ref, pre for t_k + Ts.",
        "RK4 sub-steps of Ts/substeps stay stable while Ts/substeps times the fastest",
        "observer rate (about kEl * (tau_Eu_max - tau_Eu_min)/2) is below 2.78.",
    ]


_STEP_C = """
/* Sampled-data step, hand-written around the generated functions above (derive/standalone.py):
 * tau = controller(meas, xi, ref, (pre, tau_rd), p), held; then `substeps` RK4 sub-steps of
 * length Ts/substeps of the controller-side ODEs (substep). Returns 0, or 1 (outputs
 * untouched) when Ts is not positive and finite or substeps < 1. Every array is the
 * caller's; nothing static, nothing allocated. */
int {base}_step_{mode}(casadi_real Ts, int substeps, const casadi_real* meas,
    const casadi_real* xi, const casadi_real* ref, const casadi_real* pre,
    const casadi_real* cmd, const casadi_real* p, casadi_real* tau, casadi_real* tau_hat,
    casadi_real* xi_next, casadi_real* ref_next, casadi_real* pre_next) {{
  const casadi_real* arg[{sz_arg}];
  casadi_real* res[{sz_res}];
  casadi_int iw[{sz_iw}];
  casadi_real w[{sz_w}];
  casadi_real tauref[4], xi_dot[{nx}], z[{nz}], h;
  int j, i;
  if (!(Ts > 0) || !(Ts < HUGE_VAL) || substeps < 1) return 1;
  for (i = 0; i < 3; ++i) tauref[i] = pre[i];
  tauref[3] = cmd[2];
  arg[0] = meas; arg[1] = xi; arg[2] = ref; arg[3] = tauref; arg[4] = p;
  res[0] = tau; res[1] = xi_dot; res[2] = tau_hat;
  {base}_controller_{mode}(arg, res, iw, w, 0);
  for (i = 0; i < {nx}; ++i) xi_next[i] = xi[i];
  for (i = 0; i < 6; ++i) ref_next[i] = ref[i];
  for (i = 0; i < 3; ++i) pre_next[i] = pre[i];
  h = Ts / (casadi_real)substeps;
  for (j = 0; j < substeps; ++j) {{
    for (i = 0; i < {nx}; ++i) z[i] = xi_next[i];
    for (i = 0; i < 6; ++i) z[{nx} + i] = ref_next[i];
    for (i = 0; i < 3; ++i) z[{nx} + 6 + i] = pre_next[i];
    arg[0] = &h; arg[1] = meas; arg[2] = tau; arg[3] = z; arg[4] = z + {nx};
    arg[5] = z + {nx} + 6; arg[6] = cmd; arg[7] = p;
    res[0] = xi_next; res[1] = ref_next; res[2] = pre_next;
    {base}_substep_{mode}(arg, res, iw, w, 0);
  }}
  return 0;
}}
"""

_STEP_H = """
#ifdef __cplusplus
extern "C" {{
#endif
int {base}_step_{mode}(casadi_real Ts, int substeps, const casadi_real* meas,
    const casadi_real* xi, const casadi_real* ref, const casadi_real* pre,
    const casadi_real* cmd, const casadi_real* p, casadi_real* tau, casadi_real* tau_hat,
    casadi_real* xi_next, casadi_real* ref_next, casadi_real* pre_next);
#ifdef __cplusplus
}}
#endif
"""


def write(sigma, folder, built, entries, header, generate):
    """odin_controller_<sigma>.c/.h: observer_centre, controller, substep and the step, both
    modes."""
    base = f"odin_controller_{sigma}"
    fns, ents, steps_c, steps_h = [], {}, [], []
    for mode in ("of", "sf"):
        for kind in ("observer_centre", "controller", "substep"):
            src = f"{kind}_{mode}"
            cname = f"{base}_{src}"
            fns.append(_renamed(built[src], cname))
            ents[cname] = entries[src]
        sizes = [built[f"{k}_{mode}"] for k in ("controller", "substep")]
        fill = dict(base=base, mode=mode, nx=built[f"controller_{mode}"].size1_in(1),
                    sz_arg=max(f.sz_arg() for f in sizes), sz_res=max(f.sz_res() for f in sizes),
                    sz_iw=max(1, max(f.sz_iw() for f in sizes)),
                    sz_w=max(1, max(f.sz_w() for f in sizes)))
        fill["nz"] = fill["nx"] + 9
        steps_c.append(_STEP_C.format(**fill))
        steps_h.append(_STEP_H.format(**fill))
        ents[f"{base}_step_{mode}"] = {
            **entries[f"step_{mode}"],
            "doc": "the sampled-data step: int f(Ts, substeps, meas, xi, ref, pre, cmd, p, "
                   "tau, tau_hat, xi_next, ref_next, pre_next) with plain arrays in the order "
                   "below; returns 0, or 1 for a bad Ts or substeps (substeps is an int here)."}
    intro = [f"ODIN sampled-data controller, saturation sigma = {sigma}: output feedback (_of,",
             "Section 5, measures eta) and state feedback (_sf, Section 4, measures eta, nu).",
             "", *_call_convention()]
    names = [f.name() for f in fns] + [f"{base}_step_{m}" for m in ("of", "sf")]
    return _write(folder, base, header, fns, ents, intro, generate, names,
                  "".join(steps_c), "".join(steps_h))


def write_plant(folder, built, entries, header, generate):
    """odin_plant.c/.h: model (7) and one RK4 step of it."""
    f = built["plant"]
    x, tau, p, env = f.sx_in()
    h = ca.SX.sym("h")

    def g(xx):
        return f(xx, tau, p, env)

    k1 = g(x)
    k2 = g(x + h / 2 * k1)
    k3 = g(x + h / 2 * k2)
    k4 = g(x + h * k3)
    rk4 = ca.Function("odin_plant_rk4", [h, x, tau, p, env],
                      [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)],
                      ["h", "x", "tau", "p", "env"], ["x_next"])
    plant = _renamed(f, "odin_plant")
    pe = entries["plant"]
    ents = {"odin_plant": pe,
            "odin_plant_rk4": {"doc": "One classical RK4 step of length h of model (7), the "
                                      "controls and loads held: k1 = f(x), k2 = f(x + h/2 k1), "
                                      "k3 = f(x + h/2 k2), k4 = f(x + h k3), "
                                      "x+ = x + h/6 (k1 + 2 k2 + 2 k3 + k4).",
                               "inputs": [["h", ["h_plant"]]] + pe["inputs"],
                               "outputs": [["x_next", pe["inputs"][0][1]]]}}
    intro = ["ODIN plant: reduced model (7) with constant earth-fixed loads, and one RK4 step.",
             "", *_call_convention()[:7]]
    return _write(folder, "odin_plant", header, [plant, rk4], ents, intro, generate), ents
