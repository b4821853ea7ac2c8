/* Times one evaluation of a generated function FN of generated/<sigma>/odin_<sigma>.c (the
 * closed-loop right-hand side ode_<mode>, its Jacobian jac_ode_<mode>, ...): reads the values
 * of every input (their nonzeros, in order) from stdin, calls FN N times, prints ns per call
 * and the a checksum of the first nonempty output. Built by bench/run.py with -DFN=<name> -Wall -Wextra
 * -Werror; the generated file is compiled like the runtime compiles it. */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include BENCH_HEADER

#define CAT(a, b) a##b
#define XCAT(a, b) CAT(a, b)
#define F_WORK XCAT(FN, _work)
#define F_N_IN XCAT(FN, _n_in)
#define F_N_OUT XCAT(FN, _n_out)
#define F_SP_IN XCAT(FN, _sparsity_in)
#define F_SP_OUT XCAT(FN, _sparsity_out)

static casadi_int nnz(const casadi_int *sp) {
  /* CasADi's compressed column format: nrow, ncol, then 1 for dense, else colind, row */
  casadi_int nrow = sp[0], ncol = sp[1];
  if (sp[2] == 1) return nrow * ncol;
  return sp[2 + ncol];   /* colind[ncol] */
}

static double now_ns(void) {
  struct timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return 1e9 * (double)ts.tv_sec + (double)ts.tv_nsec;
}

int main(int argc, char **argv) {
  long n = argc > 1 ? atol(argv[1]) : 1000000;
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  if (F_WORK(&sz_arg, &sz_res, &sz_iw, &sz_w)) return 1;
  const casadi_real **arg = calloc((size_t)sz_arg, sizeof(*arg));
  casadi_real **res = calloc((size_t)sz_res, sizeof(*res));
  casadi_int *iw = malloc(sizeof(*iw) * (size_t)(sz_iw > 0 ? sz_iw : 1));
  casadi_real *w = malloc(sizeof(*w) * (size_t)(sz_w > 0 ? sz_w : 1));
  casadi_int n_in = F_N_IN(), n_out = F_N_OUT();
  casadi_real *first = NULL;
  for (casadi_int i = 0; i < n_in; ++i) {
    casadi_int len = nnz(F_SP_IN(i));
    casadi_real *v = calloc((size_t)(len > 0 ? len : 1), sizeof(*v));
    for (casadi_int k = 0; k < len; ++k)
      if (scanf("%lf", &v[k]) != 1) return 2;
    arg[i] = len ? v : NULL;
    if (!first && len) first = v;
  }
  casadi_int len0 = 0, i0 = 0;   /* the first nonempty output feeds the checksum */
  for (casadi_int i = 0; i < n_out; ++i) {
    casadi_int len = nnz(F_SP_OUT(i));
    res[i] = len ? calloc((size_t)len, sizeof(casadi_real)) : NULL;
    if (len && !len0) { len0 = len; i0 = i; }
  }
  if (!len0) return 3;
  double sink = 0.0, t0 = now_ns();
  for (long k = 0; k < n; ++k) {
    if (first) first[0] += 1e-15;        /* keep the call from being hoisted */
    FN(arg, res, iw, w, 0);
    sink += res[i0][k % len0];
  }
  double t1 = now_ns();
  printf("%.3f\n%.17g\n", (t1 - t0) / (double)n, sink);
  return 0;
}
