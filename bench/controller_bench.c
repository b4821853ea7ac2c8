/* Times one controller evaluation (observer update and control law, controller_of of
 * generated/<sigma>/odin_<sigma>.c): reads the input values from stdin in the order of the
 * manifest, calls the generated function N times, prints ns per call and the outputs.
 * Built by bench/run.py with -Wall -Wextra -Werror (the generated file itself is compiled
 * like the runtime compiles it). */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include BENCH_HEADER

#define N_IN 5
#define N_OUT 3

static double now_ns(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return 1e9 * (double)ts.tv_sec + (double)ts.tv_nsec;
}

int main(int argc, char **argv) {
  long n = argc > 1 ? atol(argv[1]) : 1000000;
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  if (controller_of_work(&sz_arg, &sz_res, &sz_iw, &sz_w)) return 1;
  const casadi_real **arg = malloc(sizeof(*arg) * (size_t)sz_arg);
  casadi_real **res = malloc(sizeof(*res) * (size_t)sz_res);
  casadi_int *iw = malloc(sizeof(*iw) * (size_t)(sz_iw > 0 ? sz_iw : 1));
  casadi_real *w = malloc(sizeof(*w) * (size_t)(sz_w > 0 ? sz_w : 1));
  static casadi_real in[N_IN][64], out[N_OUT][64];
  for (int i = 0; i < N_IN; ++i) {
    casadi_int len = controller_of_sparsity_in(i)[0];
    for (casadi_int k = 0; k < len; ++k)
      if (scanf("%lf", &in[i][k]) != 1) return 2;
    arg[i] = in[i];
  }
  for (int i = 0; i < N_OUT; ++i) res[i] = out[i];
  int mem = controller_of_checkout();
  static casadi_real first[N_OUT][64];
  controller_of(arg, res, iw, w, mem);   /* the outputs at the given inputs, printed below */
  for (int i = 0; i < N_OUT; ++i)
    for (int k = 0; k < 64; ++k) first[i][k] = out[i][k];
  double sink = 0.0;
  double t0 = now_ns();
  for (long k = 0; k < n; ++k) {
    in[0][0] += 1e-12;               /* keep the call from being hoisted */
    controller_of(arg, res, iw, w, mem);
    sink += out[0][0];
  }
  double t1 = now_ns();
  controller_of_release(mem);
  printf("%.3f\n", (t1 - t0) / (double)n);
  for (int i = 0; i < N_OUT; ++i) {
    casadi_int len = controller_of_sparsity_out(i)[0];
    for (casadi_int k = 0; k < len; ++k) printf("%.17g ", first[i][k]);
    printf("\n");
  }
  fprintf(stderr, "checksum %g\n", sink);
  free(arg); free(res); free(iw); free(w);
  return 0;
}
