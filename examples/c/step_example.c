/* Sampled-data ODIN controller against the ODIN plant, in plain C.
 *
 * The controller (output feedback, saturation function tanh) runs every Ts seconds on the measured
 * eta = (x, y, psi) and holds its controls; the plant (7) with the Section 6 loads is
 * integrated over each period by M steps of classical RK4 (odin_plant_rk4). Parameters: the
 * fast preset (Section 6 vehicle, bounds and loads, K2 = 600 I), the Section 6 reference
 * (tau_ud = 10 m, tau_rd = 1.33 J from t = 12 s) and initial state, the observers started at
 * the centre of their bounds.
 *
 * Build (from the repository root):
 *   cc -std=c99 -Wall -Wextra -pedantic -Werror -Igenerated -Igenerated/tanh \
 *      examples/c/step_example.c generated/tanh/odin_controller_tanh.c \
 *      generated/odin_plant.c -lm -o step_example
 * Run: ./step_example [Ts s = 0.05] [controller substeps = 5] [plant RK4 steps M = 50]
 *                     [t_final s = 20] [print every s = 1]
 * Prints t, eta, nu, tau_u, tau_r and the load estimates at the chosen samples.
 */
#include <stdio.h>
#include <stdlib.h>
#include <math.h>

#include "odin_controller_tanh.h"
#include "odin_plant.h"

int main(int argc, char** argv) {
  const double Ts = argc > 1 ? atof(argv[1]) : 0.05;
  const int substeps = argc > 2 ? atoi(argv[2]) : 5;
  const int M = argc > 3 ? atoi(argv[3]) : 50;
  const double t_final = argc > 4 ? atof(argv[4]) : 20.0;
  const double every = argc > 5 ? atof(argv[5]) : 1.0;
  const double m = 125.0 + 62.5, J = 8.0 + 4.0;
  /* p in the order of the header's p: vehicle, bounds (8), gains, Lyapunov weights */
  const casadi_real p[32] = {
    125.0, 62.5, 8.0, 4.0, 468.0, 30.0,                  /* m_RB m_A J_RB J_A d_l d_r */
    0.5 * m, 1.5 * m, 0.2 * m, 0.8 * m, 0.5 * J, 1.5 * J, /* tau_E{u,v,r}_{min,max} */
    2.0, 2.0, 0.5, 0.5, 600.0, 600.0, 4.0, 8.0,          /* beta_u1 beta_r1 k11 k12 k21 k22 k3 k4 */
    5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0,         /* kEl1 kEl2 kEr k1El1 k1El2 k2El1 k2El2 k1Er k2Er */
    1.0, 1.0, 1.0};                                      /* rho1 rho2 rho3 */
  const casadi_real env[3] = {2.0 * m / 3.0, m / 3.0, 2.0 * J / 3.0}; /* true loads, N, N, N m */
  casadi_real x[6] = {-5.0, 5.0, 0.5, 0.0, 0.0, 0.0};  /* x y psi u v r */
  casadi_real xi[6] = {0, 0, 0, 0, 0, 0}, ref[6] = {0, 0, 0, 0, 0, 0};
  casadi_real pre[3] = {10.0 * m, 0.0, 0.0};          /* tau_ud, its two derivatives */
  casadi_real cmd[3] = {10.0 * m, 1.0, 0.0};           /* tau_ud_cmd, omega_ud, tau_rd */
  casadi_real tau[2], tau_hat[3], xi1[6], ref1[6], pre1[3], xn[6], h;
  const casadi_real* arg[odin_plant_rk4_SZ_ARG];
  casadi_real* res[odin_plant_rk4_SZ_RES];
  long k, n, stride;
  int i, j;
  int code;
  /* checked as doubles before the conversions to long (an out-of-range cast is undefined) */
  if (!(Ts > 0) || substeps < 1 || substeps > ODIN_SUBSTEPS_MAX || M < 1 ||
      !(t_final >= 0) || !(t_final / Ts <= 1e9) || !(every >= Ts) || !(every / Ts <= 1e9)) {
    fprintf(stderr, "usage: step_example [Ts>0] [substeps in 1..%d] [M>=1] "
            "[t_final in 0..1e9 Ts] [every in Ts..1e9 Ts]\n", ODIN_SUBSTEPS_MAX);
    return 2;
  }
  n = (long)floor(t_final / Ts * (1 + 1e-12));
  stride = (long)floor(every / Ts + 0.5);
  /* observer initialization: every estimate at the centre of its bounds */
  arg[0] = x; arg[1] = xi; arg[2] = p; res[0] = xi1;
  odin_controller_tanh_observer_centre_of(arg, res, 0, 0, 0);
  for (i = 0; i < 6; ++i) xi[i] = xi1[i];
  printf("t x y psi u v r tau_u tau_r tau_hat_Eu tau_hat_Ev tau_hat_Er\n");
  for (k = 0; k <= n; ++k) {
    const double t = k * Ts;
    cmd[2] = t >= 12.0 - 1e-9 * Ts ? 1.33 * J : 0.0;
    code = odin_controller_tanh_step_of(Ts, substeps, x, xi, ref, pre, cmd, p, tau, tau_hat,
                                        xi1, ref1, pre1);
    if (code != ODIN_STEP_OK) {
      fprintf(stderr, "the step returned %d at t = %g s (1: bad Ts or substeps, 2: a non-finite "
              "input, 3: a non-finite result)\n", code, t);
      return code == ODIN_STEP_BAD_PERIOD ? 2 : 1;
    }
    if (k % stride == 0)
      printf("%.3f %.12e %.12e %.12e %.12e %.12e %.12e %.12e %.12e %.12e %.12e %.12e\n", t,
             x[0], x[1], x[2], x[3], x[4], x[5], tau[0], tau[1], tau_hat[0], tau_hat[1],
             tau_hat[2]);
    if (k == n) break;
    h = Ts / M;
    for (j = 0; j < M; ++j) {  /* plant over [t_k, t_k + Ts), controls held */
      arg[0] = &h; arg[1] = x; arg[2] = tau; arg[3] = p; arg[4] = env; res[0] = xn;
      odin_plant_rk4(arg, res, 0, 0, 0);
      for (i = 0; i < 6; ++i) x[i] = xn[i];
    }
    for (i = 0; i < 6; ++i) { xi[i] = xi1[i]; ref[i] = ref1[i]; }
    for (i = 0; i < 3; ++i) pre[i] = pre1[i];
  }
  return 0;
}
