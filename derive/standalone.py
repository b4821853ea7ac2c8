"""Standalone C for a vehicle: generated/<sigma>/odin_controller_<sigma>.c/.h (double),
generated/<sigma>/odin_controller_<sigma>_float.c/.h (float) and generated/odin_plant.c/.h.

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

The step checks its arguments and results and returns one of STEP_CODES (0 or an error, every
output untouched on an error); substeps is bounded by ODIN_SUBSTEPS_MAX, derive/sampled.py's
N_MAX. The float build is CasADi's C with casadi_real = float made float throughout by
floatify (float libm calls and constants: no double promotion); its step keeps the states that
grow without bound over a mission (positions, headings, the observer states carrying them) in
double, computes in float relative to the reference (XI_SHIFT) and sums the RK4 increments
(increment) of the period before adding them to the double state (docs/embedded.md).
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
           extra_h="", real="double"):
    opts = {"with_header": True, "prefix": f"{base}_"}
    if real == "float":
        opts["casadi_real"] = "float"
    cg = ca.CodeGenerator(f"{base}.c", opts)
    for f in fns:
        cg.add(f)
    generate(cg, folder)
    doc = ["/*", *[f" * {l}" if l else " *" for l in intro], " *"]
    for n in names or [f.name() for f in fns]:
        doc += _doc(n, entries[n])
    doc += [" */"]
    c = folder / f"{base}.c"
    code = mark_unused_parameters(c.read_text())
    # the hand-written extra_c is float-clean (and double where it must be) as written
    c.write_text(f"/* {header} */\n" + (floatify(code) if real == "float" else code) + extra_c)
    h = folder / f"{base}.h"
    text = h.read_text()
    h.write_text(f"/* {header} */\n#ifndef {base.upper()}_H\n#define {base.upper()}_H\n"
                 + "\n".join(doc) + "\n" + _ONE_REAL[real] + text + extra_h
                 + f"#endif /* {base.upper()}_H */\n")
    return [c.name, h.name]


# Each header defines casadi_real only where it is not defined yet, so a header of the other
# build in the same translation unit would silently declare its functions with the wrong type
# (the float build's called through double prototypes): refused at compile time.
_ONE_REAL = {real: (f"#ifdef ODIN_{other.upper()}_HEADER\n"
                    f"#error \"a header of odin's {other} build is already included: casadi_real "
                    f"is one type in a translation unit; call the {real} build from a .c file "
                    f"of its own\"\n#endif\n#define ODIN_{real.upper()}_HEADER 1\n")
             for real, other in (("double", "float"), ("float", "double"))}


def _call_convention(real="double"):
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
        *(["  k = 0: xi = observer_centre(meas_0, xi_init, p), ref = initial reference state,",
           "         pre = (tau_ud(0), 0, 0);"] if real == "double" else
          ["  k = 0: ref = initial reference state, xi = observer_init(meas_0, xi_init, ref, p)",
           "         (in the step's relative coordinates: far from the origin observer_centre",
           "         on absolute positions loses float's digits), pre = (tau_ud(0), 0, 0);"]),
        "  every k: step(Ts, substeps, meas_k, xi, ref, pre, cmd, p) -> tau (hold it until",
        "         t_k + Ts), tau_hat, and xi, ref, pre for t_k + Ts.",
        "RK4 sub-steps of Ts/substeps stay stable while Ts/substeps times the fastest",
        "observer rate (about kEl * (tau_Eu_max - tau_Eu_min)/2) is below 2.78.",
    ]


# Return codes of the step, in both builds (the header defines them).
STEP_CODES = (("ODIN_STEP_OK", 0, "success: every output written"),
              ("ODIN_STEP_BAD_PERIOD", 1, "Ts not positive and finite, substeps outside "
               "1..ODIN_SUBSTEPS_MAX, or Ts/substeps not positive"),
              ("ODIN_STEP_NONFINITE_INPUT", 2, "an element of meas, xi, ref, pre, cmd or p is "
               "NaN or infinite (float build: or beyond float range once relative to the "
               "reference)"),
              ("ODIN_STEP_NONFINITE_RESULT", 3, "a result (tau, tau_hat or a next state) is NaN "
               "or infinite"))

_CODES_H = "".join(f"#ifndef {n}\n#define {n} {v}  /* {d} */\n#endif\n" for n, v, d in STEP_CODES)

# The observer states that carry a position or heading, and the gain that carries it: in (69)
# (derive/observers.py, lemma32) the sigma argument is xi_Ei + k1El_i X1_i + ... and
# xi_r + k1Er psi + ..., so shifting X1_i by -o_i (and x_d_i with it) leaves every estimate,
# control and derivative unchanged when xi_Ei is shifted by +k1El_i o_i (xi_r by +k1Er o_psi).
# State feedback (24) has no position in its observers. tests/test_standalone_c.py checks this
# invariance on the CasADi functions themselves.
XI_SHIFT = {"of": {"xi_El1": ("k1El1", 0), "xi_El2": ("k1El2", 1), "xi_r": ("k1Er", 2)},
            "sf": {}}

_HELPERS_C = """
/* 1 when every element is finite (isfinite is type-generic: no promotion). Do not build with
 * -ffast-math or -ffinite-math-only, which let the compiler assume this is always 1. */
static int odin_finite_{t}(const {ty}* v, int n) {{
  int i;
  for (i = 0; i < n; ++i) if (!isfinite(v[i])) return 0;
  return 1;
}}
"""

# the double checks of the float build by the exponent bits (C99 union punning, no library
# call): a processor with a single-precision FPU would otherwise compare doubles in software
_HELPERS_F = """#include <stdint.h>
/* the biased exponent of a double: 2047 for NaN and infinities, below 1023 + 127 for |v| < 2^127 */
static unsigned odin_exponent(double v) {
  union { double d; uint64_t u; } c;
  c.d = v;
  return (unsigned)((c.u >> 52) & 0x7FFu);
}
/* 1 when every element is finite */
static int odin_finite_d(const double* v, int n) {
  int i;
  for (i = 0; i < n; ++i) if (odin_exponent(v[i]) == 0x7FFu) return 0;
  return 1;
}
"""

_STEP_DOC = """
/* Sampled-data step, hand-written around the generated functions above (derive/standalone.py):
 * tau = controller(meas, xi, ref, (pre, tau_rd), p), held; then `substeps` RK4 sub-steps of
 * length Ts/substeps of the controller-side ODEs (substep). Returns ODIN_STEP_OK (0), or
 * ODIN_STEP_BAD_PERIOD (1), ODIN_STEP_NONFINITE_INPUT (2), ODIN_STEP_NONFINITE_RESULT (3) with
 * every output untouched: the caller keeps its previous state and controls. Every array is
 * the caller's (outputs may alias the matching inputs); nothing static, nothing allocated.{extra} */"""

_FLOAT_DOC = """
 * Float build: every computation is float. The positions and the heading (meas, ref) and the
 * observer states that carry them (xi) are double, because they grow without bound on a
 * mission while float keeps 24 bits: the step works relative to an origin o at the
 * reference's position and whole turns of its heading, (x_d, y_d, 2 pi round(psi_d / 2 pi)),
 * taken in double, shifts xi by k1 o (the observers' invariance), and adds the float increment
 * of every state over the period to its double value."""

_STEP_D = """
int {base}_step_{mode}(casadi_real Ts, int substeps, const casadi_real* meas,
    const casadi_real* xi, const casadi_real* ref, const casadi_real* pre,
    const casadi_real* cmd, const casadi_real* p, casadi_real* tau, casadi_real* tau_hat,
    casadi_real* xi_next, casadi_real* ref_next, casadi_real* pre_next) {{
  const casadi_real* arg[{sz_arg}];
  casadi_real* res[{sz_res}];
  casadi_int iw[{sz_iw}];
  casadi_real w[{sz_w}];
  casadi_real tauref[4], t[2], th[3], xi_dot[{nx}], z[{nz}], zn[{nz}], h;
  int j, i;
  if (!(Ts > 0) || !isfinite(Ts) || substeps < 1 || substeps > ODIN_SUBSTEPS_MAX
      || !(Ts / (casadi_real)substeps > 0)) return ODIN_STEP_BAD_PERIOD;
  if (!odin_finite_r(meas, {nm}) || !odin_finite_r(xi, {nx}) || !odin_finite_r(ref, 6)
      || !odin_finite_r(pre, 3) || !odin_finite_r(cmd, 3) || !odin_finite_r(p, {np}))
    return ODIN_STEP_NONFINITE_INPUT;
  for (i = 0; i < {nx}; ++i) z[i] = xi[i];
  for (i = 0; i < 6; ++i) z[{nx} + i] = ref[i];
  for (i = 0; i < 3; ++i) z[{nx} + 6 + i] = pre[i];
{body}  for (i = 0; i < {nx}; ++i) xi_next[i] = z[i];
  for (i = 0; i < 6; ++i) ref_next[i] = z[{nx} + i];
{tail}}}
"""

_STEP_F = """
int {base}_step_{mode}(float Ts, int substeps, const double* meas, const double* xi,
    const double* ref, const float* pre, const float* cmd, const float* p, float* tau,
    float* tau_hat, double* xi_next, double* ref_next, float* pre_next) {{
  const float* arg[{sz_arg}];
  float* res[{sz_res}];
  casadi_int iw[{sz_iw}];
  float w[{sz_w}];
  float tauref[4], t[2], th[3], xi_dot[{nx}], z[{nz}], zn[{nz}], d[{nz}], h;
  float m_[{nm}];
  double o[3], s[{nx}], v;
  int j, i;
  if (!(Ts > 0) || !isfinite(Ts) || substeps < 1 || substeps > ODIN_SUBSTEPS_MAX
      || !(Ts / (float)substeps > 0)) return ODIN_STEP_BAD_PERIOD;
  if (!odin_finite_d(meas, {nm}) || !odin_finite_d(xi, {nx}) || !odin_finite_d(ref, 6)
      || !odin_finite_f(pre, 3) || !odin_finite_f(cmd, 3) || !odin_finite_f(p, {np}))
    return ODIN_STEP_NONFINITE_INPUT;
{origin}  for (i = 0; i < {nm}; ++i) {{
    v = i < 3 ? meas[i] - o[i] : meas[i];
    if (odin_exponent(v) >= 1023u + 127u) return ODIN_STEP_NONFINITE_INPUT;  /* |v| >= 2^127 */
    m_[i] = (float)v;
  }}
  for (i = 0; i < {nx}; ++i) {{
    v = xi[i] + s[i];
    if (odin_exponent(v) >= 1023u + 127u) return ODIN_STEP_NONFINITE_INPUT;  /* |v| >= 2^127 */
    z[i] = (float)v;
  }}
  for (i = 0; i < 6; ++i) {{
    v = i < 3 ? ref[i] - o[i] : ref[i];
    if (odin_exponent(v) >= 1023u + 127u) return ODIN_STEP_NONFINITE_INPUT;  /* |v| >= 2^127 */
    z[{nx} + i] = (float)v;
  }}
  for (i = 0; i < 3; ++i) z[{nx} + 6 + i] = pre[i];
  for (i = 0; i < {nz}; ++i) d[i] = 0;
{body}  for (i = 0; i < {nx}; ++i) xi_next[i] = xi[i] + (double)d[i];
  for (i = 0; i < 6; ++i) ref_next[i] = ref[i] + (double)d[{nx} + i];
{tail}}}
"""

# the float build's observer initialization, in the step's coordinates
_INIT_F = """
/* Observer initialization of the float build: xi = observer_centre(meas, xi_init, p) computed
 * relative to the reference as the step computes (origin o at the reference's position and
 * whole turns of its heading, the observer states shifted by k1 o) and returned in double, so
 * that a vehicle kilometres from the origin starts with its estimates at the centre of their
 * bounds to float precision. Returns ODIN_STEP_OK, ODIN_STEP_NONFINITE_INPUT or
 * ODIN_STEP_NONFINITE_RESULT (xi untouched unless 0). */
int {base}_observer_init_{mode}(const double* meas, const double* xi_init, const double* ref,
    const float* p, double* xi) {{
  const float* arg[{sz_arg}];
  float* res[{sz_res}];
  casadi_int iw[{sz_iw}];
  float w[{sz_w}];
  float m_[{nm}], z[{nx}], zc[{nx}];
  double o[3], s[{nx}], v;
  int i;
  if (!odin_finite_d(meas, {nm}) || !odin_finite_d(xi_init, {nx}) || !odin_finite_d(ref, 6)
      || !odin_finite_f(p, {np}))
    return ODIN_STEP_NONFINITE_INPUT;
{origin}  for (i = 0; i < {nm}; ++i) {{
    v = i < 3 ? meas[i] - o[i] : meas[i];
    if (odin_exponent(v) >= 1023u + 127u) return ODIN_STEP_NONFINITE_INPUT;  /* |v| >= 2^127 */
    m_[i] = (float)v;
  }}
  for (i = 0; i < {nx}; ++i) {{
    v = xi_init[i] + s[i];
    if (odin_exponent(v) >= 1023u + 127u) return ODIN_STEP_NONFINITE_INPUT;
    z[i] = (float)v;
  }}
  arg[0] = m_; arg[1] = z; arg[2] = p;
  res[0] = zc;
  {base}_observer_centre_{mode}(arg, res, iw, w, 0);
  if (!odin_finite_f(zc, {nx})) return ODIN_STEP_NONFINITE_RESULT;
  for (i = 0; i < {nx}; ++i) xi[i] = (double)zc[i] - s[i];
  return ODIN_STEP_OK;
}}
"""

# shared by both builds: the controller, the sub-steps, the check of the results, the outputs
_BODY = """  for (i = 0; i < 3; ++i) tauref[i] = pre[i];
  tauref[3] = cmd[2];
  arg[0] = {meas}; arg[1] = z; arg[2] = z + {nx}; arg[3] = tauref; arg[4] = p;
  res[0] = t; res[1] = xi_dot; res[2] = th;
  {base}_controller_{mode}(arg, res, iw, w, 0);
  h = Ts / ({real})substeps;
  for (j = 0; j < substeps; ++j) {{
    arg[0] = &h; arg[1] = {meas}; arg[2] = t; arg[3] = z; arg[4] = z + {nx};
    arg[5] = z + {nx} + 6; arg[6] = cmd; arg[7] = p;
    res[0] = zn; res[1] = zn + {nx}; res[2] = zn + {nx} + 6;
{advance}  }}
  if (!odin_finite_{t}(t, 2) || !odin_finite_{t}(th, 3) || !odin_finite_{t}(z, {nz}))
    return ODIN_STEP_NONFINITE_RESULT;
"""

# one sub-step: the double build takes the RK4 step z+ of substep; the float build takes the
# increment dz = z+ - z (increment, computed without forming z+) and adds it both to z and to
# the period's increment d, so that a state near pi or 1e3 loses nothing of its small change:
# fl(z + dz) - z is off by up to half an ulp of z every sub-step, always the same way for a
# steady dz (a heading turning at a constant rate drifted 4e-6 rad/s that way)
_ADVANCE_D = """    {base}_substep_{mode}(arg, res, iw, w, 0);
    for (i = 0; i < {nz}; ++i) z[i] = zn[i];
"""
_ADVANCE_F = """    {base}_increment_{mode}(arg, res, iw, w, 0);
    for (i = 0; i < {nz}; ++i) {{ z[i] += zn[i]; d[i] += zn[i]; }}
"""

_TAIL = """  for (i = 0; i < 3; ++i) pre_next[i] = z[{nx} + 6 + i];
  for (i = 0; i < 2; ++i) tau[i] = t[i];
  for (i = 0; i < 3; ++i) tau_hat[i] = th[i];
  return ODIN_STEP_OK;
"""

# the step's limits and return codes, in the header and (the .c does not include it) the .c
_LIMITS_H = """
#define ODIN_SUBSTEPS_MAX_{BASE} {n_max}  /* largest substeps the step accepts */
#ifndef ODIN_SUBSTEPS_MAX
#define ODIN_SUBSTEPS_MAX {n_max}
#endif
{codes}"""

_STEP_H = """{limits}
#ifdef __cplusplus
extern "C" {{
#endif
{protos}
#ifdef __cplusplus
}}
#endif
"""

_PROTO = {
    "double": """int {base}_step_{mode}(casadi_real Ts, int substeps, const casadi_real* meas,
    const casadi_real* xi, const casadi_real* ref, const casadi_real* pre,
    const casadi_real* cmd, const casadi_real* p, casadi_real* tau, casadi_real* tau_hat,
    casadi_real* xi_next, casadi_real* ref_next, casadi_real* pre_next);
""",
    "float": """int {base}_observer_init_{mode}(const double* meas, const double* xi_init,
    const double* ref, const float* p, double* xi);
int {base}_step_{mode}(float Ts, int substeps, const double* meas, const double* xi,
    const double* ref, const float* pre, const float* cmd, const float* p, float* tau,
    float* tau_hat, double* xi_next, double* ref_next, float* pre_next);
"""}

# libm functions the generated code calls, and their float versions
_MATH = ("sin", "cos", "tan", "atan", "atan2", "tanh", "sqrt", "exp", "log", "pow", "fabs",
         "fmax", "fmin", "floor", "ceil", "fmod", "sinh", "cosh", "asinh", "acos", "asin")
_MATH_CALL = re.compile(r"(?<![\w.])(" + "|".join(_MATH) + r")\(")
_LITERAL = re.compile(r"(?<![\w.])(\d+\.\d*(?:[eE][+-]?\d+)?|\d+[eE][+-]?\d+)(?![\w.])")


def floatify(code):
    """CasADi's C with casadi_real = float made float throughout: every libm call its float
    version (sinf, tanhf, ...) and every floating constant a float constant (suffix F), so no
    value is promoted to double (-Wdouble-promotion). Comments and preprocessor lines are left
    alone."""
    out = []
    for line in code.split("\n"):
        s = line.lstrip()
        if s.startswith(("#", "/*", "*")):
            out.append(line)
            continue
        line = _MATH_CALL.sub(lambda m: m.group(1) + "f(", line)
        out.append(_LITERAL.sub(lambda m: m.group(1) + "F", line))
    return "\n".join(out)


def increment(rhs, name):
    """The increment dz = h/6 (k1 + 2 k2 + 2 k3 + k4) of one RK4 sub-step (the substep without
    its final z + dz).
    Stages as in derive/sampled.py substep: k1 = g(z), k2 = g(z + h/2 k1), k3 = g(z + h/2 k2),
    k4 = g(z + h k3) with g the controller-side right-hand side; outputs split like z = (xi,
    ref, pre). tests/test_standalone_c.py checks z + dz against substep."""
    meas, tau, xi, ref, pre, cmd, p = rhs.sx_in()
    h = ca.SX.sym("h")
    nx, nr = xi.numel(), ref.numel()
    z = ca.vertcat(xi, ref, pre)

    def g(zz):
        return ca.vertcat(*rhs(meas, tau, zz[:nx], zz[nx:nx + nr], zz[nx + nr:], cmd, p))

    k1 = g(z)
    k2 = g(z + h / 2 * k1)
    k3 = g(z + h / 2 * k2)
    k4 = g(z + h * k3)
    dz = h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function(name, [h, meas, tau, xi, ref, pre, cmd, p],
                       [dz[:nx], dz[nx:nx + nr], dz[nx + nr:]],
                       ["h", "meas", "tau", "xi", "ref", "pre", "cmd", "p"],
                       ["xi_inc", "ref_inc", "pre_inc"])


def _step_code(real, base, mode, built, p_names, xi_names):
    """The hand-written step of one mode and build, from the templates above."""
    ctl = built[f"controller_{mode}"]
    sub = (built[f"substep_{mode}"] if real == "double" else
           increment(built[f"ctlrhs_{mode}"], f"increment_{mode}"))
    nx = ctl.size1_in(1)
    fill = dict(base=base, mode=mode, nx=nx, nz=nx + 9, nm=ctl.size1_in(0), np=ctl.size1_in(4),
                sz_arg=max(f.sz_arg() for f in (ctl, sub)),
                sz_res=max(f.sz_res() for f in (ctl, sub)),
                sz_iw=max(1, max(f.sz_iw() for f in (ctl, sub))),
                sz_w=max(1, max(f.sz_w() for f in (ctl, sub))))
    if real == "double":
        body = _BODY.format(meas="meas", real="casadi_real", t="r",
                            advance=_ADVANCE_D.format(**fill), **fill)
        code = _STEP_D.format(body=body, tail=_TAIL.format(**fill), **fill)
        return _STEP_DOC.format(extra="") + code
    body = _BODY.format(meas="m_", real="float", t="f", advance=_ADVANCE_F.format(**fill),
                        **fill)
    origin = (f"  o[0] = ref[0];\n  o[1] = ref[1];\n"
              "  o[2] = 6.283185307179586 * floor(ref[2] * 0.15915494309189535 + 0.5);"
              "  /* 2 pi, 1/(2 pi) */\n"
              f"  for (i = 0; i < {nx}; ++i) s[i] = 0;\n"
              + "".join(f"  s[{xi_names.index(x)}] = (double)p[{p_names.index(k)}] * o[{j}];"
                        f"  /* {x} + {k} o */\n" for x, (k, j) in XI_SHIFT[mode].items()))
    code = _STEP_F.format(body=body, tail=_TAIL.format(**fill), origin=origin, **fill)
    cen = built[f"observer_centre_{mode}"]
    init = _INIT_F.format(**{**fill, "sz_arg": cen.sz_arg(), "sz_res": cen.sz_res(),
                             "sz_iw": max(1, cen.sz_iw()), "sz_w": max(1, cen.sz_w())},
                          origin=origin)
    return init + _STEP_DOC.format(extra=_FLOAT_DOC) + code


def write(sigma, folder, built, entries, header, generate, n_max):
    """odin_controller_<sigma>.c/.h (double, or casadi_real as defined) and
    odin_controller_<sigma>_float.c/.h (float throughout, positions double): observer_centre,
    controller, substep and the step, both modes."""
    files = []
    for real in ("double", "float"):
        base = f"odin_controller_{sigma}" + ("_float" if real == "float" else "")
        fns, ents, steps_c, protos = [], {}, [], []
        for mode in ("of", "sf"):
            for kind in ("observer_centre", "controller", "substep"):
                src = f"{kind}_{mode}"
                cname = f"{base}_{src}"
                fns.append(_renamed(built[src], cname))
                ents[cname] = entries[src]
            if real == "float":
                cen = entries[f"observer_centre_{mode}"]
                ins = dict(cen["inputs"])
                ents[f"{base}_observer_init_{mode}"] = {
                    "doc": "observer_centre in the step's relative coordinates, xi in double: "
                           "int f(meas, xi_init, ref, p, xi) with plain arrays (meas, xi_init, "
                           "ref, xi double, p float); returns 0, 2 or 3 like the step",
                    "inputs": [["meas", ins["meas"]], ["xi_init", ins["xi"]],
                               ["ref", dict(entries[f"step_{mode}"]["inputs"])["ref"]],
                               ["p", ins["p"]]],
                    "outputs": cen["outputs"]}
                cname = f"{base}_increment_{mode}"
                fns.append(increment(built[f"ctlrhs_{mode}"], cname))
                ents[cname] = {**entries[f"substep_{mode}"], "doc": increment.__doc__.split(
                    "\n")[0], "outputs": [[n.replace("_next", "_inc"), e] for n, e in
                                          entries[f"substep_{mode}"]["outputs"]]}
            p_names = dict(entries[f"controller_{mode}"]["inputs"])["p"]
            xi_names = dict(entries[f"controller_{mode}"]["inputs"])["xi"]
            steps_c.append(_step_code(real, base, mode, built, p_names, xi_names))
            protos.append(_PROTO[real].format(base=base, mode=mode))
            codes = ", ".join(f"{v} ({n})" for n, v, _ in STEP_CODES)
            ents[f"{base}_step_{mode}"] = {
                **entries[f"step_{mode}"],
                "doc": "the sampled-data step: int f(Ts, substeps, meas, xi, ref, pre, cmd, p, "
                       "tau, tau_hat, xi_next, ref_next, pre_next) with plain arrays in the order "
                       f"below, substeps an int in 1..ODIN_SUBSTEPS_MAX ({n_max}); returns "
                       f"{codes}, every output untouched unless 0"
                       + ("; float build: Ts, pre, cmd, p, tau, tau_hat, pre_next float, meas, "
                          "xi, ref, xi_next, ref_next double." if real == "float" else ".")}
        if real == "double":
            intro = [f"ODIN sampled-data controller, saturation sigma = {sigma}: output feedback "
                     "(_of,", "Section 5, measures eta) and state feedback (_sf, Section 4, "
                     "measures eta, nu).", "", *_call_convention()]
        else:
            intro = [f"ODIN sampled-data controller in float, saturation sigma = {sigma}: output "
                     "feedback (_of,", "Section 5, measures eta) and state feedback (_sf, "
                     "Section 4, measures eta, nu).",
                     "Float arithmetic throughout (float libm functions and constants; it "
                     "compiles with", "-Wdouble-promotion -Werror), for processors with a "
                     "single-precision FPU. The", "step keeps positions, headings and the "
                     "observer states carrying them in double (see", "the step below); one "
                     "build (this or the double one) per translation unit.", "",
                     *_call_convention("float")]
            intro = [l.replace("casadi_real is double unless defined otherwise before "
                               "inclusion (-Dcasadi_real=float).",
                               "casadi_real is float.") for l in intro]
        names = [f.name() for f in fns] + [f"{base}_{k}_{m}" for k in (
            ("observer_init", "step") if real == "float" else ("step",)) for m in ("of", "sf")]
        helpers = (_HELPERS_C.format(t="r", ty="casadi_real") if real == "double" else
                   _HELPERS_C.format(t="f", ty="float") + _HELPERS_F)
        limits = _LIMITS_H.format(BASE=base.upper(), n_max=n_max, codes=_CODES_H)
        extra_h = _STEP_H.format(limits=limits, protos="".join(protos))
        files += _write(folder, base, header, fns, ents, intro, generate, names,
                        limits + helpers + "".join(steps_c), extra_h,
                        real=real)
    return files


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
