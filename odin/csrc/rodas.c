/* RODAS: the stiffly accurate Rosenbrock method of order 4 with an embedded formula of order
 * 3 and dense output of order 3, driving a CasADi-generated function and its generated exact
 * Jacobian through their C ABI. For the stiff state-feedback loop (odin.integrate 'rodas').
 *
 * Method: E. Hairer, G. Wanner, Solving Ordinary Differential Equations II, 2nd ed.,
 * Springer 1996, Sec. IV.7 (Rosenbrock methods in the transformed form (7.25)-(7.26): no
 * matrix-vector product with J) and VI.3; Hairer's code RODAS (rodas.f, version of
 * October 28, 1996): coefficients of its ROCOE, METH = 1, as printed there (16 digits);
 * step control as there: err = RMS of the embedded difference over atol + rtol max(|y|,
 * |y_new|); h_new = h / max(1/6, min(5, err^(1/4) / 0.9)), with Gustafsson's predictive
 * controller after the first accepted step; after a rejection the step does not grow; a
 * rejected step keeps the Jacobian and f(t, y) of its start. First step of each segment by
 * Hairer's rule (Solving ODEs I, Sec. II.4) for order 4, as dop853's for order 8. A step of
 * at most 1.0001 h to the end of a segment is stretched to it (as RODAS does); any other is
 * the step a double can take from t, (t + h) - t (RODAS steps by h and stores t + h rounded,
 * a drift of up to ulp(t) / 2 a step; dop853 and SciPy's codes take t_new - t).
 *
 * One step from (t, y) with E = I / (h gamma) - J(t, y), LU-factored once:
 *   E u_i = f(t + c_i h, y + sum_{j<i} a_ij u_j) + sum_{j<i} (c_ij / h) u_j  (+ h d_i f_t),
 * i = 1..6, where stages 5 and 6 are evaluated at t + h and the arguments y + sum_j a_5j u_j
 * + u_5 (the embedded solution, order 3) and that + u_6 (the solution, order 4): the error
 * estimate is u_6. Dense output (rodas.f's CONTRO): y(t + s h) = (1 - s) y + s (y_new +
 * (1 - s) (q_1 + s q_2)), q_k = sum_{j<=5} d_kj u_j.
 * f_t: with autonomous = 0 it is a forward difference in t as in rodas.f (one more f);
 * the closed loops do not depend on t (their generated Jacobian's t column is structurally
 * zero), so odin.integrate passes autonomous = 1.
 *
 * It includes dop853.c (one translation unit, odin.integrate compiles this file) for the
 * helpers they share: rhs_t, rhs_inputs, rhs, all_finite, work_alloc/work_free, rms, the
 * ODIN_* codes and the poll.
 * The Jacobian function's inputs start with those of f (t, x, z, p, u, then its seeds of
 * zero size), so the segment's p is laid out the same; its output jx_out is J (CCS
 * sparsity colind/row, as CasADi's sparsity_out), scattered into a dense row-major matrix.
 */
#include "dop853.c"

enum { ODIN_SINGULAR = 8 };
/* statistics of a RODAS run */
enum { RS_ACC, RS_REJ, RS_NFEV, RS_NOUT, RS_NJAC, RS_NDEC, RS_NHLOG, RS_LEN };

/* h_new = h / fac with RO_FAC2 <= fac <= RO_FAC1: the step grows at most 6-fold and shrinks
 * at most 5-fold (rodas.f's FAC1 = 5, FAC2 = 1/6, SAFE = 0.9) */
#define RO_FAC1 5.0
#define RO_FAC2 (1.0 / 6.0)
#define RO_SAFE 0.9

static const double RO_GAMMA = 0.25, RO_C2 = 0.386, RO_C3 = 0.21, RO_C4 = 0.63;
static const double RO_D[4] = {0.25, -0.1043, 0.1035, -0.3620000000000023e-01};
/* a_ij (rows 2..5), c_ij (rows 2..6), the dense-output d_kj (k = 1, 2; j = 1..5) */
static const double RO_A[6][5] = {
  {0, 0, 0, 0, 0},
  {1.544, 0, 0, 0, 0},
  {0.9466785280815826, 0.2557011698983284, 0, 0, 0},
  {3.314825187068521, 2.896124015972201, 0.9986419139977817, 0, 0},
  {1.221224509226641, 6.019134481288629, 12.53708332932087, -0.6878860361058950, 0},
  {0, 0, 0, 0, 0}};
static const double RO_CC[6][5] = {
  {0, 0, 0, 0, 0},
  {-5.6688, 0, 0, 0, 0},
  {-2.430093356833875, -0.2063599157091915, 0, 0, 0},
  {-0.1073529058151375, -9.594562251023355, -20.47028614809616, 0, 0},
  {7.496443313967647, -10.24680431464352, -33.99990352819905, 11.70890893206160, 0},
  {8.083246795921522, -7.981132988064893, -31.52159432874371, 16.31930543123136,
   -6.058818238834054}};
static const double RO_DD[2][5] = {
  {10.12623508344586, -7.487995877610167, -34.80091861555747, -7.992771707568823,
   1.025137723295662},
  {-0.6762803392801253, 6.087714651680015, 16.43084320892478, 24.76722511418386,
   -6.594389125716872}};

int odin_rodas_tableau(double *gamma_c, double *a, double *cc, double *d, double *dd) {
  /* gamma, c2, c3, c4; a (6 x 5), c (6 x 5), d1..d4, the dense d (2 x 5): for the test */
  gamma_c[0] = RO_GAMMA; gamma_c[1] = RO_C2; gamma_c[2] = RO_C3; gamma_c[3] = RO_C4;
  memcpy(a, RO_A, sizeof RO_A); memcpy(cc, RO_CC, sizeof RO_CC);
  memcpy(d, RO_D, sizeof RO_D); memcpy(dd, RO_DD, sizeof RO_DD);
  return 0;
}

/* the generated Jacobian: J (dense, row-major n x n) at (t, x) */
typedef struct {
  rhs_t r;                 /* its inputs and work arrays (r.res: every output) */
  int n_out, jx_out, nnz;
  const odin_int *colind, *row;
  double *nz;              /* the nonzeros of J */
  long njac;
} jac_t;

static int jac_open(jac_t *j, odin_fn f, odin_work_fn work, int n_in, int t_index, int x_index, int n_out, int jx_out, const odin_int *colind,
                    const odin_int *row, int n) {
  memset(j, 0, sizeof *j);
  j->r.f = f; j->r.t_index = t_index; j->r.x_index = x_index; j->r.nx = n;
  j->n_out = n_out; j->jx_out = jx_out; j->colind = colind; j->row = row;
  j->nnz = (int)colind[n];
  int code = work_alloc(work, n_in, n_out, &j->r.arg, &j->r.res, &j->r.iw, &j->r.w);
  j->nz = malloc(sizeof(double) * (size_t)(j->nnz > 0 ? j->nnz : 1));
  return code ? code : (j->nz ? ODIN_OK : ODIN_NO_MEMORY);
}

static void jac_close(jac_t *j) {
  work_free(j->r.arg, j->r.res, j->r.iw, j->r.w);
  free(j->nz);
}

static int jac_eval(jac_t *j, double t, const double *x, double *J, int n) {
  j->r.t = t;
  j->r.arg[j->r.x_index] = x;
  for (int k = 0; k < j->n_out; ++k) j->r.res[k] = NULL;
  j->r.res[j->jx_out] = j->nz;
  j->njac++;
  if (j->r.f(j->r.arg, j->r.res, j->r.iw, j->r.w, 0)) return 1;
  if (!all_finite(j->nz, j->nnz)) return 1;
  memset(J, 0, sizeof(double) * (size_t)n * (size_t)n);
  for (int c = 0; c < n; ++c)
    for (odin_int k = j->colind[c]; k < j->colind[c + 1]; ++k)
      J[(size_t)j->row[k] * (size_t)n + (size_t)c] = j->nz[k];
  return 0;
}

/* The LU of an n x n matrix A (column-major, in place) as LAPACK's dgetf2 factors it: partial
 * pivoting (piv), the column below the pivot scaled by the pivot's reciprocal; A holds n * n + n
 * doubles, the reciprocals of U's diagonal after the factors. 1 when a pivot is zero or not
 * finite. odin's implicit integrators (rodas, bdf) share it. */
static int lu_factor(int n, double *restrict A, int *restrict piv) {
  double *restrict inv = A + (size_t)n * n;
  for (int j = 0; j < n; ++j) {
    double *Aj = A + (size_t)j * n;
    int p = j;
    double big = fabs(Aj[j]);
    for (int i = j + 1; i < n; ++i)
      if (fabs(Aj[i]) > big) { big = fabs(Aj[i]); p = i; }
    piv[j] = p;
    if (big == 0.0 || !isfinite(big)) return 1;
    if (p != j)
      for (int k = 0; k < n; ++k) {
        double *Ak = A + (size_t)k * n;
        const double s = Ak[j]; Ak[j] = Ak[p]; Ak[p] = s;
      }
    inv[j] = 1.0 / Aj[j];
    for (int i = j + 1; i < n; ++i) Aj[i] *= inv[j];
    for (int k = j + 1; k < n; ++k) {
      double *restrict Ak = A + (size_t)k * n;
      const double a = Ak[j];
      if (a != 0.0)
        for (int i = j + 1; i < n; ++i) Ak[i] -= Aj[i] * a;
    }
  }
  return 0;
}

/* b <- A^-1 b from lu_factor's factors, in dgetrs's order: the row swaps, then the unit lower
 * and the upper triangle, each as reference dtrsm's column sweeps (no dependent reductions),
 * the upper one multiplying by the diagonal's reciprocals. The sweeps take four columns at a
 * time: their four solved values stay in registers and each remaining b_i is loaded and stored
 * once for the four (every b_i still receives the columns' products one at a time, in the
 * column order of the plain sweep, so the result is the same to the bit). */
static void lu_solve(int n, const double *restrict A, const int *restrict piv,
                     double *restrict b) {
  const double *restrict inv = A + (size_t)n * n;
  const size_t N = (size_t)n;
  for (int k = 0; k < n; ++k)
    if (piv[k] != k) { const double s = b[k]; b[k] = b[piv[k]]; b[piv[k]] = s; }
  int k = 0;
  for (; k + 4 <= n; k += 4) {
    const double *c0 = A + (size_t)k * N, *c1 = c0 + N, *c2 = c1 + N, *c3 = c2 + N;
    const double x0 = b[k];
    const double x1 = b[k + 1] - x0 * c0[k + 1];
    const double x2 = (b[k + 2] - x0 * c0[k + 2]) - x1 * c1[k + 2];
    const double x3 = ((b[k + 3] - x0 * c0[k + 3]) - x1 * c1[k + 3]) - x2 * c2[k + 3];
    b[k + 1] = x1; b[k + 2] = x2; b[k + 3] = x3;
    for (int i = k + 4; i < n; ++i)
      b[i] = (((b[i] - x0 * c0[i]) - x1 * c1[i]) - x2 * c2[i]) - x3 * c3[i];
  }
  for (; k < n; ++k) {
    const double bk = b[k];
    const double *restrict Ak = A + (size_t)k * N;
    for (int i = k + 1; i < n; ++i) b[i] -= bk * Ak[i];
  }
  k = n - 1;
  for (; k >= 3; k -= 4) {
    const double *c3 = A + (size_t)k * N, *c2 = c3 - N, *c1 = c2 - N, *c0 = c1 - N;
    const double x3 = b[k] * inv[k];
    const double x2 = (b[k - 1] - x3 * c3[k - 1]) * inv[k - 1];
    const double x1 = ((b[k - 2] - x3 * c3[k - 2]) - x2 * c2[k - 2]) * inv[k - 2];
    const double x0 = (((b[k - 3] - x3 * c3[k - 3]) - x2 * c2[k - 3]) - x1 * c1[k - 3])
                      * inv[k - 3];
    b[k] = x3; b[k - 1] = x2; b[k - 2] = x1; b[k - 3] = x0;
    for (int i = 0; i < k - 3; ++i)
      b[i] = (((b[i] - x3 * c3[i]) - x2 * c2[i]) - x1 * c1[i]) - x0 * c0[i];
  }
  for (; k >= 0; --k) {
    const double bk = b[k] * inv[k];
    const double *restrict Ak = A + (size_t)k * N;
    b[k] = bk;
    for (int i = 0; i < k; ++i) b[i] -= bk * Ak[i];
  }
}

/* E = fac I - J (J row-major; E column-major, n * n + n doubles), LU-factored: 1 when
 * singular */
static int ro_decompose(int n, const double *restrict J, double fac, double *restrict E,
                        int *restrict piv) {
  for (int col = 0; col < n; ++col)
    for (int r = 0; r < n; ++r)
      E[(size_t)col * n + r] = (r == col ? fac : 0.0) - J[(size_t)r * n + col];
  return lu_factor(n, E, piv);
}

/* The six stages of one step of size h from (t, y) given dy1 = f(t, y), the LU of E, and
 * fx = f_t (NULL: autonomous): U (6 rows of n) and y_new; ys, dy scratch. 1: f failed. */
static int ro_stages(rhs_t *r, int n, double t, double h, const double *restrict y,
                     const double *restrict dy1, const double *E, const int *piv,
                     const double *fx, double *restrict U, double *restrict y_new,
                     double *restrict ys, double *restrict dy) {
  const double cs[6] = {0.0, RO_C2, RO_C3, RO_C4, 1.0, 1.0};   /* stage times / h */
  for (int s = 0; s < 6; ++s) {
    double *u = U + (size_t)s * (size_t)n;
    const double *fs = dy1;
    if (s > 0) {
      /* argument of stage s: y + sum_{j<s} a_sj u_j (stage 5: + u_4 as well; stage 6: the
       * embedded solution + u_5 computed below) */
      if (s <= 4) {
        for (int i = 0; i < n; ++i) {
          double a = y[i];
          for (int j = 0; j < s; ++j) a += RO_A[s][j] * U[(size_t)j * (size_t)n + i];
          ys[i] = a;
        }
      } else {
        for (int i = 0; i < n; ++i) ys[i] += U[4 * (size_t)n + i];   /* embedded + u_5 */
      }
      if (rhs(r, t + cs[s] * h, ys, dy)) return 1;
      fs = dy;
    }
    for (int i = 0; i < n; ++i) {
      double a = fs[i];
      for (int j = 0; j < s; ++j) a += (RO_CC[s][j] / h) * U[(size_t)j * (size_t)n + i];
      if (fx && s < 4) a += h * RO_D[s] * fx[i];
      u[i] = a;
    }
    lu_solve(n, E, piv, u);
  }
  for (int i = 0; i < n; ++i) y_new[i] = ys[i] + U[5 * (size_t)n + i];
  return 0;
}

/* y(t + s h) from the step (t, y) -> (t + h, y_new) with stages U */
static void ro_dense(int n, double s, const double *restrict y, const double *restrict y_new,
                     const double *restrict U, double *restrict out) {
  const double s1 = 1.0 - s;
  for (int i = 0; i < n; ++i) {
    double q1 = 0.0, q2 = 0.0;
    for (int j = 0; j < 5; ++j) {
      const double u = U[(size_t)j * (size_t)n + i];
      q1 += RO_DD[0][j] * u; q2 += RO_DD[1][j] * u;
    }
    out[i] = s1 * y[i] + s * (y_new[i] + s1 * (q1 + s * q2));
  }
}

/* The first step of a segment by Hairer's rule (Solving ODEs I, Sec. II.4; SciPy's
 * select_initial_step) for a method of the given order, from (t, y) with f0 = f(t, y), at most
 * len: *h; 1 when f fails. scale, y1, f1: scratch of n. */
static int first_step(rhs_t *r, int n, double t, double len, const double *y,
                      const double *f0, int order, double rtol, double atol, double *scale,
                      double *y1, double *f1, double *h) {
  for (int i = 0; i < n; ++i) scale[i] = atol + fabs(y[i]) * rtol;
  double d0 = rms(y, scale, n), d1 = rms(f0, scale, n), h0;
  h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
  if (h0 > len) h0 = len;
  for (int i = 0; i < n; ++i) y1[i] = y[i] + h0 * f0[i];
  if (rhs(r, t + h0, y1, f1)) return 1;
  for (int i = 0; i < n; ++i) f1[i] -= f0[i];
  double d2 = rms(f1, scale, n) / h0, h1;
  if (d1 <= 1e-15 && d2 <= 1e-15) h1 = fmax(1e-6, h0 * 1e-3);
  else h1 = pow(0.01 / fmax(d1, d2), 1.0 / (double)(order + 1));
  *h = fmin(fmin(100 * h0, h1), len);
  return 0;
}

/* f_t at (t, y) by a forward difference (rodas.f): fx = (f(t + d, y) - dy1) / d */
static int ro_ft(rhs_t *r, int n, double t, const double *y, const double *dy1, double *fx) {
  const double d = sqrt(1e-16 * fmax(1e-5, fabs(t)));
  if (rhs(r, t + d, y, fx)) return 1;
  for (int i = 0; i < n; ++i) fx[i] = (fx[i] - dy1[i]) / d;
  return 0;
}

int odin_rodas_run(odin_fn f, odin_work_fn work, int n_in, const odin_int *in_sizes,
                   int t_index, int x_index, odin_fn jf, odin_work_fn jwork, int jn_in,
                   const odin_int *jin_sizes, int jn_out, int jx_out, const odin_int *colind,
                   const odin_int *row, int autonomous, int nseg, const double *tseg,
                   const double *pseg, long np_seg, const int *nout_seg, const double *tout,
                   double *x, double *xout, double rtol, double atol, long max_steps,
                   long *stats, double *hlog, long nhlog, odin_poll_fn poll) {
  if (n_in < 1 || x_index < 0 || x_index >= n_in || t_index >= n_in || nseg < 1
      || jx_out < 0 || jx_out >= jn_out)
    return ODIN_BAD_INPUT;
  const int n = (int)in_sizes[x_index];
  rhs_t r;
  jac_t jc;
  double *mem = malloc(sizeof(double) * ((size_t)n * (6 + 9) + 2 * (size_t)n * (size_t)n));
  int *piv = malloc(sizeof(int) * (size_t)(n > 0 ? n : 1));
  int opened = rhs_open(&r, f, work, n_in, in_sizes, t_index, x_index);
  int jopened = jac_open(&jc, jf, jwork, jn_in, t_index, x_index, jn_out, jx_out,
                         colind, row, n);
  if (opened || jopened || !mem || !piv) {
    rhs_close(&r); jac_close(&jc); free(mem); free(piv);
    return opened ? opened : jopened ? jopened : ODIN_NO_MEMORY;
  }
  double *U = mem, *y = U + 6 * n, *y_new = y + n, *ys = y_new + n, *dy = ys + n,
         *dy1 = dy + n, *fx = dy1 + n, *scale = fx + n, *tmp = scale + n,
         *J = tmp + n, *E = J + (size_t)n * (size_t)n;
  long *st = stats;
  for (int i = 0; i < RS_LEN; ++i) st[i] = 0;
  int code = ODIN_OK;
  long iout = 0, since_out = 0;
  memcpy(y, x, sizeof(double) * (size_t)n);

  for (int k = 0; k < nseg && code == ODIN_OK; ++k) {
    rhs_inputs(&r, n_in, in_sizes, pseg + (size_t)k * (size_t)np_seg);
    rhs_inputs(&jc.r, jn_in, jin_sizes, pseg + (size_t)k * (size_t)np_seg);
    double t = tseg[k];
    const double tb = tseg[k + 1];
    const long last_out = iout + nout_seg[k];
    if (rhs(&r, t, y, dy1)) { code = ODIN_FUNCTION_FAILED; break; }
    double h;   /* first step: Hairer's rule, order 4 */
    if (first_step(&r, n, t, tb - t, y, dy1, 4, rtol, atol, scale, ys, tmp, &h)) {
      code = ODIN_FUNCTION_FAILED;
      break;
    }
    int reject = 0, fresh = 1, nsing = 0, failed = 0;   /* fresh: dy1, J are those of (t, y) */
    long nacc_seg = 0;
    double hacc = h, erracc = 1.0;
    while (t < tb) {
      const double min_step = 10 * fabs(nextafter(t, INFINITY) - t);
      /* steps rejected down to 10 ulp because f failed or was not finite: say that */
      if (h < min_step) { code = failed ? ODIN_FUNCTION_FAILED : ODIN_STEP_TOO_SMALL; break; }
      if (max_steps > 0 && since_out >= max_steps) { code = ODIN_MAX_STEPS; break; }
      int last = 0;
      if (t + h * 1.0001 >= tb) { h = tb - t; last = 1; }
      else h = (t + h) - t;   /* the step a double can take from t, so t + h is the time of
                               * y_new (Hairer's code steps by h and labels it t + h: their
                               * difference, up to ulp(t) / 2 a step, drifts with |t|) */
      if (fresh) {
        if (jac_eval(&jc, t, y, J, n)) { code = ODIN_FUNCTION_FAILED; break; }
        if (!autonomous && ro_ft(&r, n, t, y, dy1, fx)) { code = ODIN_FUNCTION_FAILED; break; }
        fresh = 0;
      }
      if (ro_decompose(n, J, 1.0 / (h * RO_GAMMA), E, piv)) {
        if (++nsing >= 5) { code = ODIN_SINGULAR; break; }
        h *= 0.5; reject = 1;
        continue;
      }
      st[RS_NDEC]++;
      failed = ro_stages(&r, n, t, h, y, dy1, E, piv, autonomous ? NULL : fx, U, y_new, ys,
                         dy);
      double err = NAN;
      if (!failed) {
        double s = 0.0;
        for (int i = 0; i < n; ++i) {
          const double sk = atol + rtol * fmax(fabs(y[i]), fabs(y_new[i]));
          const double q = U[5 * (size_t)n + i] / sk;
          s += q * q;
        }
        err = sqrt(s / n);
        if (!isfinite(err)) { err = NAN; failed = 1; }
      }
      double fac = isnan(err) ? 1.0 / RO_FAC2 : fmax(RO_FAC2, fmin(RO_FAC1, pow(err, 0.25) / RO_SAFE));
      double hnew = h / fac;
      if (err <= 1.0) {      /* false for NaN: a failed evaluation is a rejected step */
        ++nacc_seg;
        if (nacc_seg > 1) {  /* Gustafsson's predictive controller */
          double fg = (hacc / h) * pow(err * err / erracc, 0.25) / RO_SAFE;
          fg = fmax(RO_FAC2, fmin(RO_FAC1, fg));
          fac = fmax(fac, fg);
          hnew = h / fac;
        }
        hacc = h;
        erracc = fmax(1e-2, err);
        st[RS_ACC]++;
        ++since_out;
        if (poll && st[RS_ACC] % POLL_STEPS == 0 && poll()) code = ODIN_INTERRUPTED;
        if (hlog && st[RS_NHLOG] < nhlog) hlog[st[RS_NHLOG]++] = h;
        const double t_new = last ? tb : t + h;
        while (iout < last_out && tout[iout] <= t_new) {
          double *xo = xout + (size_t)iout * (size_t)n;
          if (tout[iout] == t_new) memcpy(xo, y_new, sizeof(double) * (size_t)n);
          else ro_dense(n, (tout[iout] - t) / h, y, y_new, U, xo);
          ++iout;
          since_out = 0;
        }
        t = t_new;
        memcpy(y, y_new, sizeof(double) * (size_t)n);
        if (hnew > tb - tseg[k]) hnew = tb - tseg[k];
        if (reject && hnew > h) hnew = h;
        reject = 0;
        nsing = 0;
        h = hnew;
        if (code != ODIN_OK) break;
        if (t < tb) {
          if (rhs(&r, t, y, dy1)) { code = ODIN_FUNCTION_FAILED; break; }
          fresh = 1;
        }
      } else {
        reject = 1;
        st[RS_REJ]++;
        h = hnew;
      }
    }
    if (code == ODIN_OK && iout != last_out) code = ODIN_BAD_INPUT;   /* tout outside segment */
  }
  memcpy(x, y, sizeof(double) * (size_t)n);
  st[RS_NOUT] = iout;
  st[RS_NFEV] = r.nfev;
  st[RS_NJAC] = jc.njac;
  rhs_close(&r); jac_close(&jc); free(mem); free(piv);
  return code;
}

/* One step of size h from (t, x) with inputs p, without step control (for the tests):
 * y_new (order 4), the embedded solution (order 3) and the dense output at t + theta h. */
int odin_rodas_step(odin_fn f, odin_work_fn work, int n_in, const odin_int *in_sizes,
                    int t_index, int x_index, odin_fn jf, odin_work_fn jwork, int jn_in,
                    const odin_int *jin_sizes, int jn_out, int jx_out, const odin_int *colind,
                    const odin_int *row, int autonomous, const double *p, double t, double h,
                    const double *x, double theta, double *y_new, double *y_emb,
                    double *y_dense) {
  const int n = (int)in_sizes[x_index];
  rhs_t r;
  jac_t jc;
  double *mem = malloc(sizeof(double) * ((size_t)n * 12 + 2 * (size_t)n * (size_t)n));
  int *piv = malloc(sizeof(int) * (size_t)(n > 0 ? n : 1));
  int opened = rhs_open(&r, f, work, n_in, in_sizes, t_index, x_index);
  int jopened = jac_open(&jc, jf, jwork, jn_in, t_index, x_index, jn_out, jx_out,
                         colind, row, n);
  int code = opened ? opened : jopened ? jopened : (!mem || !piv) ? ODIN_NO_MEMORY : ODIN_OK;
  if (code == ODIN_OK) {
    double *U = mem, *ys = U + 6 * n, *dy = ys + n, *dy1 = dy + n, *fx = dy1 + n,
           *J = fx + n, *E = J + (size_t)n * (size_t)n;
    rhs_inputs(&r, n_in, in_sizes, p);
    rhs_inputs(&jc.r, jn_in, jin_sizes, p);
    if (rhs(&r, t, x, dy1) || jac_eval(&jc, t, x, J, n)
        || (!autonomous && ro_ft(&r, n, t, x, dy1, fx)))
      code = ODIN_FUNCTION_FAILED;
    else if (ro_decompose(n, J, 1.0 / (h * RO_GAMMA), E, piv))
      code = ODIN_SINGULAR;
    else if (ro_stages(&r, n, t, h, x, dy1, E, piv, autonomous ? NULL : fx, U, y_new, ys, dy))
      code = ODIN_FUNCTION_FAILED;
    else {
      for (int i = 0; i < n; ++i) y_emb[i] = y_new[i] - U[5 * (size_t)n + i];
      ro_dense(n, theta, x, y_new, U, y_dense);
    }
  }
  rhs_close(&r); jac_close(&jc); free(mem); free(piv);
  return code;
}
