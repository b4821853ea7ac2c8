/* ODIN plant FMU: the reduced model (7) with constant earth-fixed loads tau_E (parameters),
 * from generated/odin_plant.c. fmi2DoStep(t, h) integrates with the inputs tau_u, tau_r held
 * by ceil(h / h_plant) equal steps of classical RK4, at most ODIN_PLANT_STEPS_MAX per step and
 * h_plant >= ODIN_H_PLANT_MIN (odin/fmu.py), else fmi2Error (fourth order; with the default
 * h_plant = 1 ms and the time constants m/d_l = J/d_r = 0.4 s of Section 6 its error over a
 * 60-s run is below 1e-9 m). Outputs: eta and nu at the communication point.
 */
#include "odin_plant.h"

static void plant_params(const Instance* x, double* p) {
  int k;
  for (k = 0; k < NP; ++k) p[k] = P_VRS[k] >= 0 ? x->d.r[P_VRS[k]] : 0.0;
}

static void publish(Instance* x) {
  int k;
  for (k = 0; k < 6; ++k) x->d.r[STATE_VRS[k]] = x->d.ms.x[k];
}

static fmi2Status model_init(Instance* x) {
  int k;
  double p[NP];
  plant_params(x, p);
  /* beyond ODIN_MAX_MAGNITUDE (odin.params.MAX_MAGNITUDE) odin sim refuses a number: the
   * states would follow it to 1e300 with fmi2OK */
  for (k = 0; k < NP; ++k)
    if (P_VRS[k] >= 0 && (!isfinite(p[k]) || !(p[k] > 0) || p[k] > ODIN_MAX_MAGNITUDE))
      ERRF(x, "parameter %s must be positive, finite and at most %g: got %g",
           NAME_R[P_VRS[k]], ODIN_MAX_MAGNITUDE, p[k]);
  for (k = 0; k < 3; ++k)
    if (!isfinite(x->d.r[ENV_VRS[k]]) || fabs(x->d.r[ENV_VRS[k]]) > ODIN_MAX_MAGNITUDE)
      ERRF(x, "load %s must be finite and at most %g in magnitude: got %g", NAME_R[ENV_VRS[k]],
           ODIN_MAX_MAGNITUDE, x->d.r[ENV_VRS[k]]);
  if (!(x->d.r[VR_h_plant] >= ODIN_H_PLANT_MIN) || !isfinite(x->d.r[VR_h_plant]))
    ERRF(x, "h_plant must be finite and at least %g s: got %g s", ODIN_H_PLANT_MIN,
         x->d.r[VR_h_plant]);
  for (k = 0; k < 6; ++k) {
    x->d.ms.x[k] = x->d.r[INIT_VRS[k]];
    if (!isfinite(x->d.ms.x[k]) || fabs(x->d.ms.x[k]) > ODIN_MAX_MAGNITUDE)
      ERRF(x, "initial state %s must be finite and at most %g in magnitude: got %g",
           NAME_R[INIT_VRS[k]], ODIN_MAX_MAGNITUDE, x->d.ms.x[k]);
  }
  publish(x);
  return fmi2OK;
}

static fmi2Status model_step(Instance* x, double t, double h) {
  double p[NP], env[3], tau[2], xn[6], hs;
  const casadi_real* arg[odin_plant_rk4_SZ_ARG];
  casadi_real* res[odin_plant_rk4_SZ_RES];
  double steps = ceil(h / x->d.r[VR_h_plant] - 1e-9);
  long j, n;
  int k;
  /* checked as a double before the conversion (an out-of-range cast is undefined) */
  if (!(steps <= ODIN_PLANT_STEPS_MAX))
    ERRF(x, "fmi2DoStep: step %g s needs %.3g RK4 steps of h_plant = %g s, more than %d; "
         "take shorter communication steps or a larger h_plant", h, steps,
         x->d.r[VR_h_plant], ODIN_PLANT_STEPS_MAX);
  n = (long)steps;
  plant_params(x, p);
  for (k = 0; k < 3; ++k) env[k] = x->d.r[ENV_VRS[k]];
  tau[0] = x->d.r[VR_tau_u]; tau[1] = x->d.r[VR_tau_r];
  if (n < 1) n = 1;
  hs = h / (double)n;
  for (j = 0; j < n; ++j) {
    arg[0] = &hs; arg[1] = x->d.ms.x; arg[2] = tau; arg[3] = p; arg[4] = env; res[0] = xn;
    odin_plant_rk4(arg, res, 0, 0, 0);
    for (k = 0; k < 6; ++k) x->d.ms.x[k] = xn[k];
  }
  for (k = 0; k < 6; ++k)
    if (!isfinite(x->d.ms.x[k])) ERRF(x, "the plant state is not finite after t = %g s", t);
  publish(x);
  return fmi2OK;
}
