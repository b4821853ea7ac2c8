/* Mission guidance inside the ODIN controller FMU (included by controller_model.c).
 *
 * With the parameter mission_internal true, the reference (9) of the controller is steered
 * along the waypoints wp_x_i, wp_y_i (i < n_waypoints <= ODIN_GUIDANCE_MAX_WP = 64) by the
 * guidance of odin/csrc/guidance.c (docs/missions.md), evaluated at every controller sample on
 * the controller's own reference state: leg i from waypoint i to i+1 at leg_speed_i (the tau_ud
 * prefilter command d_l leg_speed_i), LOS heading with lookahead, tau_rd =
 * tau_rd_max tanh(heading_gain wrap(psi_los - psi_d) / tau_rd_max), then after the last
 * waypoint the constant loiter_tau_rd. The inputs tau_ud_cmd, tau_rd, the schedule parameters
 * and the initial reference parameters x_d0 .. r_d0, tau_ud0 are then not used: the reference
 * starts at waypoint 0, heading along leg 0, at rest, with tau_ud = leg 0's command.
 * odin.mission.fmu_parameters(scenario, mission) gives every value; odin.mission checks the
 * mission's geometry, this file the conditions the controller itself needs.
 */
#include "guidance.c"

static void mission_arrays(const Instance* x, double* wp, double* cmd, int n) {
  const double* r = x->d.r;
  int k;
  for (k = 0; k < n; ++k) {
    wp[2 * k] = r[VR_wp_x_0 + k];
    wp[2 * k + 1] = r[VR_wp_y_0 + k];
    if (k < n - 1) cmd[k] = r[VR_d_l] * r[VR_leg_speed_0 + k];
  }
}

static void mission_cfg(const Instance* x, odin_guidance_cfg* c) {
  const double* r = x->d.r;
  c->acceptance_radius = r[VR_acceptance_radius];
  c->lookahead = r[VR_lookahead];
  c->tau_rd_max = r[VR_guidance_tau_rd_max];
  c->heading_gain = r[VR_heading_gain];
  c->loiter_tau_rd = r[VR_loiter_tau_rd];
  c->period = r[VR_Ts];
  c->substeps = 1;
}

/* at initialization: check the mission, start the reference at waypoint 0 */
static fmi2Status mission_init(Instance* x) {
  ModelState* m = &x->d.ms;
  const double* r = x->d.r;
  double wp[2 * ODIN_GUIDANCE_MAX_WP], cmd[ODIN_GUIDANCE_MAX_WP], p[NP];
  int n = (int)x->d.i[VI_n_waypoints], k;
  fmi2Status s;
  if (n < 2 || n > ODIN_GUIDANCE_MAX_WP)
    ERRF(x, "n_waypoints must lie in [2, %d]: got %d", ODIN_GUIDANCE_MAX_WP, n);
  mission_arrays(x, wp, cmd, n);
  for (k = 0; k < 2 * n; ++k)   /* at most ODIN_MAX_MAGNITUDE, as odin sim refuses */
    if (!isfinite(wp[k]) || fabs(wp[k]) > ODIN_MAX_MAGNITUDE)
      ERRF(x, "waypoint %d must be finite and at most %g m in magnitude: got (%g, %g)", k / 2,
           ODIN_MAX_MAGNITUDE, wp[k - k % 2], wp[k - k % 2 + 1]);
  for (k = 0; k + 1 < n; ++k)   /* a negative speed flew the legs backwards, away */
    if (!(r[VR_leg_speed_0 + k] > 0) || !(r[VR_leg_speed_0 + k] <= ODIN_MAX_MAGNITUDE))
      ERRF(x, "leg_speed_%d must be positive and at most %g: got %g m/s", k,
           ODIN_MAX_MAGNITUDE, r[VR_leg_speed_0 + k]);
  for (k = 0; k + 1 < n; ++k)
    if (hypot(wp[2 * k + 2] - wp[2 * k], wp[2 * k + 3] - wp[2 * k + 1]) < 1e-9)
      ERRF(x, "waypoint %d (%g, %g) repeats waypoint %d: a leg of length %g m, below 1e-9 m",
           k + 1, wp[2 * k + 2], wp[2 * k + 3], k,
           hypot(wp[2 * k + 2] - wp[2 * k], wp[2 * k + 3] - wp[2 * k + 1]));
  {
    const char* names[4] = {"acceptance_radius", "lookahead", "guidance_tau_rd_max",
                            "heading_gain"};
    const double vals[4] = {r[VR_acceptance_radius], r[VR_lookahead],
                            r[VR_guidance_tau_rd_max], r[VR_heading_gain]};
    for (k = 0; k < 4; ++k)
      if (!(vals[k] > 0) || !(vals[k] <= ODIN_MAX_MAGNITUDE))
        ERRF(x, "%s must be positive and at most %g: got %g", names[k], ODIN_MAX_MAGNITUDE,
             vals[k]);
  }
  if (!isfinite(r[VR_loiter_tau_rd]) || !(fabs(r[VR_loiter_tau_rd]) <= r[VR_guidance_tau_rd_max]))
    ERRF(x, "loiter_tau_rd must be finite with |loiter_tau_rd| <= guidance_tau_rd_max = %g N m:"
         " got %g N m", r[VR_guidance_tau_rd_max], r[VR_loiter_tau_rd]);
  params(x, p);
  for (k = 0; k + 1 < n; ++k) {   /* (10) and (47) on every leg's surge command */
    s = check_reference(x, cmd[k], p);
    if (s != fmi2OK) return s;
  }
  m->ref[0] = wp[0]; m->ref[1] = wp[1]; m->ref[2] = atan2(wp[3] - wp[1], wp[2] - wp[0]);
  m->ref[3] = 0; m->ref[4] = 0; m->ref[5] = 0;
  m->pre[0] = cmd[0]; m->pre[1] = 0; m->pre[2] = 0;
  m->leg = 0;
  return fmi2OK;
}

/* at each sample, before the commands: the leg from the reference's position */
static void mission_switch(Instance* x) {
  double wp[2 * ODIN_GUIDANCE_MAX_WP], cmd[ODIN_GUIDANCE_MAX_WP];
  int n = (int)x->d.i[VI_n_waypoints];
  if (!x->d.b[VB_mission_internal]) return;
  mission_arrays(x, wp, cmd, n);
  x->d.ms.leg = odin_guidance_switch(x->d.ms.ref, x->d.ms.leg, wp, n,
                                     x->d.r[VR_acceptance_radius]);
}

/* the held inputs of (9) at this sample: (tau_ud_cmd, -, tau_rd) */
static void mission_commands(const Instance* x, double* out) {
  double wp[2 * ODIN_GUIDANCE_MAX_WP], cmd[ODIN_GUIDANCE_MAX_WP], c, trd;
  odin_guidance_cfg g;
  int n = (int)x->d.i[VI_n_waypoints];
  mission_arrays(x, wp, cmd, n);
  mission_cfg(x, &g);
  odin_guidance_step(x->d.ms.ref, x->d.ms.leg, wp, n, cmd, &g, &c, &trd);
  out[0] = c;
  out[2] = trd;
}
