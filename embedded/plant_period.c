/* One sample period of the plant (7) for the host closed loop (closed_loop.c): M classical RK4
 * steps of odin_plant_rk4, controls and loads held, always in double (its own translation unit,
 * whatever precision the controller is built in). */
#include "odin_plant.h"
#include "plant_period.h"

void plant_period(double Ts, int M, double* x, const double* tau, const double* p,
                  const double* env) {
  const casadi_real* arg[odin_plant_rk4_SZ_ARG];
  casadi_real* res[odin_plant_rk4_SZ_RES];
  casadi_real xn[6], h = Ts / M;
  int i, j;
  for (j = 0; j < M; ++j) {
    arg[0] = &h; arg[1] = x; arg[2] = tau; arg[3] = p; arg[4] = env; res[0] = xn;
    odin_plant_rk4(arg, res, 0, 0, 0);
    for (i = 0; i < 6; ++i) x[i] = xn[i];
  }
}
