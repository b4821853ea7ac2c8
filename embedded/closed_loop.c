/* Host closed loop for the long-mission float measurement (embedded/drift.py): the controller
 * step (output feedback, sigma = tanh) every Ts against the plant (7) in double (M RK4 steps a
 * period), commands piecewise constant from a schedule. Builds:
 *   default         the double step (odin_controller_tanh.c)
 *   -DODIN_FLOAT    the float build (odin_controller_tanh_float.c: float arithmetic, positions
 *                   and the states carrying them double, relative coordinates)
 *   -Dcasadi_real=float with odin_controller_tanh.c: every state in float (the naive build)
 * Input on stdin, whitespace separated (hexadecimal floats welcome): Ts substeps M n every,
 * p[32], env[3], x0[6], xi0[6], ref0[6], pre0[3], the number of schedule rows, then rows
 * "k tau_ud_cmd omega_ud tau_rd" (in force from sample k on, k increasing, the first 0).
 * Output: "k x y psi x_d y_d psi_d tau_u tau_r" every `every` samples and at the last; exit
 * status 1 with a message when the step returns an error. */
#include <stdio.h>
#include <stdlib.h>

#include "plant_period.h"
#ifdef ODIN_FLOAT
#include "odin_controller_tanh_float.h"
#define STEP odin_controller_tanh_float_step_of
typedef float lo_t;
typedef double hi_t;
#else
#include "odin_controller_tanh.h"
#define STEP odin_controller_tanh_step_of
typedef casadi_real lo_t;
typedef casadi_real hi_t;
#endif

static double rd(void) {
  double v;
  if (scanf("%lf", &v) != 1) { fprintf(stderr, "closed_loop: input ends early\n"); exit(2); }
  return v;
}

int main(void) {
  double Ts, p[32], env[3], x[6], tau_d[2], cmd_d[3] = {0, 0, 0};
  hi_t meas[3], xi[6], ref[6], xi1[6], ref1[6];
  lo_t pf[32], pre[3], cmd[3], tau[2], tau_hat[3], pre1[3];
  long n, every, k, nsched, s, next_k, i;
  int substeps, M, code;
  Ts = rd(); substeps = (int)rd(); M = (int)rd(); n = (long)rd(); every = (long)rd();
  for (i = 0; i < 32; ++i) { p[i] = rd(); pf[i] = (lo_t)p[i]; }
  for (i = 0; i < 3; ++i) env[i] = rd();
  for (i = 0; i < 6; ++i) x[i] = rd();
  for (i = 0; i < 6; ++i) xi[i] = (hi_t)rd();
  for (i = 0; i < 6; ++i) ref[i] = (hi_t)rd();
  for (i = 0; i < 3; ++i) pre[i] = (lo_t)rd();
  nsched = (long)rd();
  s = 0;
  next_k = nsched > 0 ? (long)rd() : n + 1;
  for (k = 0; k <= n; ++k) {
    while (s < nsched && k >= next_k) {
      for (i = 0; i < 3; ++i) cmd_d[i] = rd();
      ++s;
      next_k = s < nsched ? (long)rd() : n + 1;
    }
    for (i = 0; i < 3; ++i) { meas[i] = (hi_t)x[i]; cmd[i] = (lo_t)cmd_d[i]; }
    code = STEP((lo_t)Ts, substeps, meas, xi, ref, pre, cmd, pf, tau, tau_hat, xi1, ref1, pre1);
    if (code != 0) {
      fprintf(stderr, "closed_loop: the step returned %d at sample %ld\n", code, k);
      return 1;
    }
    if (k % every == 0 || k == n)
      printf("%ld %.17g %.17g %.17g %.17g %.17g %.17g %.9g %.9g\n", k, x[0], x[1], x[2],
             (double)ref[0], (double)ref[1], (double)ref[2], (double)tau[0], (double)tau[1]);
    if (k == n) break;
    for (i = 0; i < 2; ++i) tau_d[i] = (double)tau[i];
    plant_period(Ts, M, x, tau_d, p, env);
    for (i = 0; i < 6; ++i) { xi[i] = xi1[i]; ref[i] = ref1[i]; }
    for (i = 0; i < 3; ++i) pre[i] = pre1[i];
  }
  return 0;
}
