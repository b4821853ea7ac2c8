/* ODIN controller FMU: the output-feedback sampled-data controller of
 * generated/<sigma>/odin_controller_<sigma>.c behind FMI 2.0 co-simulation.
 *
 * Inputs: the measured eta = (x, y, psi) and the reference commands tau_ud_cmd, tau_rd (or,
 * with reference_internal, the schedule parameters tau_ud0, tau_rd_before,
 * tau_rd_switch_time, tau_rd_after). At fmi2ExitInitializationMode the parameters are checked
 * (positivity, bounds (8), beta >= 2, (10), (47)), the observers start at the centre of their
 * bounds from the inputs' eta, and the outputs hold the control of the first sample.
 * substeps is in 1..ODIN_SUBSTEPS_MAX (the generated step's limit, from the manifest).
 * fmi2DoStep(t, h) needs h = n Ts with n whole, n <= ODIN_SAMPLES_PER_STEP_MAX: it takes the
 * n samples t, t + Ts, ... with the
 * inputs held over the step, and leaves in the outputs the control held from the last sample
 * on (a zero-order hold: the outputs change at doStep, never between). A master that sets
 * eta(t_k), steps the controller and then hands tau to the plant for [t_k, t_k + Ts) runs the
 * loop of odin.sampled without delay; a Jacobi master adds one sample of delay.
 */
#include ODIN_CONTROLLER_HEADER

static fmi2Status check_reference(Instance* x, double tau_ud, const double* p) {
  /* (10): |tau_ud| > ||tau_El^max||; (47): ||(k21 + tau_Eu^max, k22 + tau_Ev^max)|| < |tau_ud| */
  double eu = fmax(fabs(p[6]), fabs(p[7])), ev = fmax(fabs(p[8]), fabs(p[9]));
  double n10 = hypot(eu, ev), n47 = hypot(p[16] + eu, p[17] + ev);
  if (!(fabs(tau_ud) > n10))
    ERRF(x, "condition (10) fails: |tau_ud| = %.6g N is not > ||tau_El^max|| = %.6g N",
         fabs(tau_ud), n10);
  if (!(n47 < fabs(tau_ud)))
    ERRF(x, "condition (47) fails: ||(k21 + %.6g, k22 + %.6g)|| = %.6g N >= |tau_ud| = "
         "%.6g N", eu, ev, n47, fabs(tau_ud));
  return fmi2OK;
}

static void params(const Instance* x, double* p) {
  int k;
  for (k = 0; k < NP; ++k) p[k] = x->d.r[P_VRS[k]];
}

static void mission_commands(const Instance* x, double* out);

static void commands(const Instance* x, double t, double* cmd) {
  const double* r = x->d.r;
  if (x->d.b[VB_mission_internal]) {   /* a mission's guidance (mission_model.c) */
    mission_commands(x, cmd);
  } else if (x->d.b[VB_reference_internal]) {
    cmd[0] = r[VR_tau_ud0];
    cmd[2] = t >= r[VR_tau_rd_switch_time] - 1e-9 * r[VR_Ts] ? r[VR_tau_rd_after]
                                                              : r[VR_tau_rd_before];
  } else {
    cmd[0] = r[VR_tau_ud_cmd];
    cmd[2] = r[VR_tau_rd];
  }
  cmd[1] = r[VR_omega_ud];
}

static void publish(Instance* x) {
  ModelState* m = &x->d.ms;
  double* r = x->d.r;
  r[VR_tau_u] = m->tau[0]; r[VR_tau_r] = m->tau[1];
  r[VR_tau_hat_Eu] = m->tau_hat[0]; r[VR_tau_hat_Ev] = m->tau_hat[1];
  r[VR_tau_hat_Er] = m->tau_hat[2];
  r[VR_Xhat21] = m->xi[2]; r[VR_Xhat22] = m->xi[3]; r[VR_r_hat] = m->xi[5];
  r[VR_x_d] = m->ref[0]; r[VR_y_d] = m->ref[1]; r[VR_psi_d] = m->ref[2];
}

#include "mission_model.c"   /* the guidance of a mission (mission_internal) */

/* one sample at time t: the control from the measurement, states to t + Ts */
static fmi2Status sample(Instance* x, double t) {
  ModelState* m = &x->d.ms;
  double p[NP], cmd[3], meas[3], xi1[6], ref1[6], pre1[3];
  int k;
  params(x, p);
  mission_switch(x);
  commands(x, t, cmd);
  if (!x->d.b[VB_reference_internal] && !x->d.b[VB_mission_internal]) {
    fmi2Status s = check_reference(x, cmd[0], p);
    if (s != fmi2OK) return s;
    /* the prefilter starts at tau_ud0: a command of the other sign takes tau_ud through 0,
       where (10) fails (the reference reversed) */
    if (!(cmd[0] * x->d.r[VR_tau_ud0] > 0))
      ERRF(x, "tau_ud_cmd = %g N at t = %g s has the other sign than tau_ud0 = %g N, where "
           "the reference starts: tau_ud may not change sign ((10) fails on the way)",
           cmd[0], t, x->d.r[VR_tau_ud0]);
  }
  meas[0] = x->d.r[VR_x]; meas[1] = x->d.r[VR_y]; meas[2] = x->d.r[VR_psi];
  switch (ODIN_STEP(x->d.r[VR_Ts], x->d.i[VI_substeps], meas, m->xi, m->ref, m->pre, cmd, p,
                    m->tau, m->tau_hat, xi1, ref1, pre1)) {
    case ODIN_STEP_OK:
      break;
    case ODIN_STEP_NONFINITE_INPUT:
      ERRF(x, "the controller step got a NaN or infinite input at t = %g s (measurement "
           "x = %g, y = %g, psi = %g, the commands or a parameter)", t, meas[0], meas[1],
           meas[2]);
    case ODIN_STEP_NONFINITE_RESULT:
      ERRF(x, "the controller step's result is NaN or infinite at t = %g s (the loop "
           "diverged)", t);
    default:
      ERRF(x, "the controller step rejected Ts = %g s or substeps = %d", x->d.r[VR_Ts],
           (int)x->d.i[VI_substeps]);
  }
  for (k = 0; k < 6; ++k) {
    m->xi[k] = xi1[k];
    m->ref[k] = ref1[k];
  }
  for (k = 0; k < 3; ++k) m->pre[k] = pre1[k];
  for (k = 0; k < 2; ++k)
    if (!isfinite(m->tau[k]))
      ERRF(x, "the control is not finite at t = %g s (the loop diverged)", t);
  m->samples += 1;
  return fmi2OK;
}

static fmi2Status model_init(Instance* x) {
  ModelState* m = &x->d.ms;
  const double* r = x->d.r;
  double p[NP], xi0[6], meas[3];
  const casadi_real* arg[3];
  casadi_real* res[1];
  fmi2Status s;
  int k;
  params(x, p);
  for (k = 0; k < NP; ++k) {
    int bound = k >= 6 && k < 12;   /* the bounds (8) may have either sign */
    if (!isfinite(p[k]) || (!bound && !(p[k] > 0)))
      ERRF(x, "parameter %s must be %s and finite: got %g", NAME_R[P_VRS[k]],
           bound ? "a number" : "positive", p[k]);
    if (fabs(p[k]) > ODIN_MAX_MAGNITUDE)   /* odin.params.MAX_MAGNITUDE, as odin sim refuses */
      ERRF(x, "parameter %s must be at most %g in magnitude: got %g", NAME_R[P_VRS[k]],
           ODIN_MAX_MAGNITUDE, p[k]);
  }
  for (k = 6; k < 12; k += 2)
    if (!(p[k] < p[k + 1]))
      ERRF(x, "bounds (8): %s < %s fails: %g >= %g", NAME_R[P_VRS[k]], NAME_R[P_VRS[k + 1]],
           p[k], p[k + 1]);
  if (p[12] < 2 || p[13] < 2)
    ERRF(x, "Lemma 3.3 needs beta_u1, beta_r1 >= 2: got %g, %g", p[12], p[13]);
  if (!(r[VR_Ts] > 0) || !isfinite(r[VR_Ts]))
    ERRF(x, "Ts must be positive and finite: got %g s", r[VR_Ts]);
  if (r[VR_Ts] > ODIN_MAX_MAGNITUDE)   /* Ts = 1e300 read "the loop diverged" */
    ERRF(x, "Ts must be at most %g s: got %g s", ODIN_MAX_MAGNITUDE, r[VR_Ts]);
  if (x->d.i[VI_substeps] < 1 || x->d.i[VI_substeps] > ODIN_SUBSTEPS_MAX)
    ERRF(x, "substeps must be in 1..%d (the generated step's limit): got %d",
         ODIN_SUBSTEPS_MAX, (int)x->d.i[VI_substeps]);
  if (!(r[VR_omega_ud] > 0) || !isfinite(r[VR_omega_ud]))
    ERRF(x, "omega_ud must be positive: got %g 1/s", r[VR_omega_ud]);
  if (r[VR_omega_ud] > ODIN_MAX_MAGNITUDE)
    ERRF(x, "omega_ud must be at most %g 1/s: got %g 1/s", ODIN_MAX_MAGNITUDE,
         r[VR_omega_ud]);
  {  /* the schedule and the initial reference and estimates: a NaN switch time never
        switched, a NaN start was only named as "a NaN input" */
    const int vr[12] = {VR_tau_rd_before, VR_tau_rd_switch_time, VR_tau_rd_after, VR_x_d0,
                        VR_y_d0, VR_psi_d0, VR_u_d0, VR_v_d0, VR_r_d0, VR_Xhat21_0,
                        VR_Xhat22_0, VR_r_hat0};
    for (k = 0; k < 12; ++k) {
      if (!isfinite(r[vr[k]]))
        ERRF(x, "parameter %s must be finite: got %g%s", NAME_R[vr[k]], r[vr[k]],
             k == 1 ? " (a switch time of 1e300 s: no switch)" : "");
      if (k != 1 && fabs(r[vr[k]]) > ODIN_MAX_MAGNITUDE)
        ERRF(x, "parameter %s must be at most %g in magnitude: got %g", NAME_R[vr[k]],
             ODIN_MAX_MAGNITUDE, r[vr[k]]);
    }
  }
  s = check_reference(x, r[VR_tau_ud0], p);
  if (s != fmi2OK) return s;
  meas[0] = r[VR_x]; meas[1] = r[VR_y]; meas[2] = r[VR_psi];
  for (k = 0; k < 3; ++k)
    if (!isfinite(meas[k])) ERRF(x, "input %s is %g at initialization", NAME_R[VR_x + k],
                                 meas[k]);
  m->xi[0] = 0; m->xi[1] = 0; m->xi[2] = r[VR_Xhat21_0]; m->xi[3] = r[VR_Xhat22_0];
  m->xi[4] = 0; m->xi[5] = r[VR_r_hat0];
  arg[0] = meas; arg[1] = m->xi; arg[2] = p; res[0] = xi0;
  ODIN_CENTRE(arg, res, 0, 0, 0);   /* observer initialization: estimates at the centre */
  for (k = 0; k < 6; ++k) m->xi[k] = xi0[k];
  m->ref[0] = r[VR_x_d0]; m->ref[1] = r[VR_y_d0]; m->ref[2] = r[VR_psi_d0];
  m->ref[3] = r[VR_u_d0]; m->ref[4] = r[VR_v_d0]; m->ref[5] = r[VR_r_d0];
  m->pre[0] = r[VR_tau_ud0]; m->pre[1] = 0; m->pre[2] = 0;
  m->samples = 0;
  if (x->d.b[VB_mission_internal]) {   /* the reference starts at waypoint 0 */
    s = mission_init(x);
    if (s != fmi2OK) return s;
  }
  {  /* the first sample's control, without advancing: what the plant gets first */
    ModelState keep = *m;
    s = sample(x, x->d.time);
    if (s != fmi2OK) return s;
    keep.tau[0] = m->tau[0]; keep.tau[1] = m->tau[1];
    for (k = 0; k < 3; ++k) keep.tau_hat[k] = m->tau_hat[k];
    *m = keep;
  }
  publish(x);
  return fmi2OK;
}

static fmi2Status model_step(Instance* x, double t, double h) {
  double Ts = x->d.r[VR_Ts], n = h / Ts;
  long k, nk;
  /* checked as a double before the conversion (an out-of-range cast is undefined) */
  if (!(n <= ODIN_SAMPLES_PER_STEP_MAX + 0.5))
    ERRF(x, "fmi2DoStep: step %g s is %.3g controller periods Ts = %g s, more than %d in one "
         "call; take shorter communication steps", h, n, Ts, ODIN_SAMPLES_PER_STEP_MAX);
  nk = (long)floor(n + 0.5);
  if (nk < 1 || fabs(n - (double)nk) > 1e-9 * n)
    ERRF(x, "fmi2DoStep: step %.17g s is not a whole number of controller periods "
         "Ts = %.17g s", h, Ts);
  for (k = 0; k < nk; ++k) {
    fmi2Status s = sample(x, t + (double)k * Ts);
    if (s != fmi2OK) return s;
  }
  publish(x);
  return fmi2OK;
}
