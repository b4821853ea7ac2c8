/* BDF: the variable-order (1 to 5), quasi-constant-step backward differentiation formulas
 * with Klopfenstein-Shampine's NDF modification, driving a CasADi-generated function and its
 * generated exact Jacobian through their C ABI. For the stiff state-feedback loop
 * (odin.integrate 'bdf').
 *
 * Method: L. F. Shampine, M. W. Reichelt, The MATLAB ODE Suite, SIAM J. Sci. Comput. 18
 * (1997) 1-22 (the NDFs, kappa = -0.1850, -1/9, -0.0823, -0.0415, 0, in backward
 * differences; the step changed by interpolation of the differences); the algorithm is
 * SciPy's scipy.integrate.BDF (scipy/integrate/_ivp/bdf.py), statement for statement, with an
 * exact Jacobian:
 * - the differences D[0..order+2] of the interpolating polynomial, predicted
 *   y_p = sum_{j<=order} D[j], psi = sum_{j=1..order} gamma_j D[j] / alpha_order, and the
 *   corrector solved by simplified Newton with the LU of I - c J, c = h / alpha_order: at
 *   most 4 iterations, stopped when the rate predicts divergence or a miss of the tolerance
 *   newton_tol = max(10 eps / rtol, min(0.03, rtol^(1/2))), converged when
 *   rate / (1 - rate) |dy| < newton_tol (RMS norms over atol + rtol |y_p|);
 * - a Newton failure with the Jacobian not current re-evaluates J at (t_new, y_p), else the
 *   step halves; the error |error_const_order d| (RMS over atol + rtol |y_new|) above 1 cuts
 *   the step by max(0.2, safety err^(-1/(order+1))), safety = 0.9 (2 * 4 + 1) / (2 * 4 +
 *   iterations);
 * - after order + 1 accepted steps of equal size the order moves to the one of k - 1, k,
 *   k + 1 whose error estimate allows the largest step, the step multiplied by at most 10,
 *   and the LU is formed anew (the Jacobian is kept: it is re-evaluated only when Newton
 *   fails with it);
 * - the first step by SciPy's select_initial_step (Hairer's rule, Solving ODEs I, Sec. II.4)
 *   for order 1; a step that would pass the end of a segment is cut to it (the differences
 *   rescaled); every segment starts at order 1 with its own Jacobian;
 * - the dense output of a step is BdfDenseOutput: the polynomial of the differences at its
 *   end (after the step's order and step changes, as SciPy evaluates it).
 * The LU and the solves are rodas.c's lu_factor and lu_solve (LAPACK's dgetf2 and dgetrs),
 * so the numbers follow SciPy's lu_factor/lu_solve to rounding.
 * Departures from SciPy: when t + h_abs rounds to a step other than h_abs, the differences
 * are rescaled to the step taken (SciPy integrates with the requested one, and fails near
 * large t: see the comment at the rescaling); a singular I - c J counts as a Newton failure
 * (SciPy's lu_factor only warns); the statistics, max_steps between outputs, the poll and
 * the codes are rodas.c's, a step too small after a failed evaluation or a singular matrix
 * is reported as such (codes 3 and 8).
 *
 * It includes rodas.c (one translation unit, odin.integrate compiles this file) for the
 * Jacobian (jac_t) and, through it, dop853.c's helpers.
 */
#include "rodas.c"

enum { BDF_MAX_ORDER = 5, BDF_NEWTON_MAXITER = 4 };
#define BDF_MIN_FACTOR 0.2
#define BDF_MAX_FACTOR 10.0

/* R (order + 1 x order + 1, row-major) of SciPy's compute_R: M[0][*] = 1, M[i][j] =
 * (i - 1 - factor j) / i for i, j >= 1, M[i][0] = 0 (i >= 1), R = cumprod of M down the
 * columns */
static void bdf_R(int order, double factor, double *R) {
  const int m = order + 1;
  for (int j = 0; j < m; ++j) R[j] = 1.0;
  for (int i = 1; i < m; ++i)
    for (int j = 0; j < m; ++j) {
      const double Mij = j == 0 ? 0.0 : ((double)(i - 1) - factor * (double)j) / (double)i;
      R[i * m + j] = R[(i - 1) * m + j] * Mij;
    }
}

/* D[0..order] <- (R U)^T D[0..order] (SciPy's change_D), n components each; U is R at
 * factor 1 of the order, Us[order] (bdf_U); W: scratch of 2 (MAX_ORDER + 1)^2 +
 * (MAX_ORDER + 1) n. Each new difference is summed over k in ascending order from 0.0, the
 * components AB-vectorized (the loop over them innermost). */
static void bdf_change_D(double *D, int order, double factor, int n, const double *U,
                         double *W) {
  const int m = order + 1;
  const size_t N = (size_t)n;
  double *R = W, *RU = R + m * m, *Dn = RU + m * m;
  bdf_R(order, factor, R);
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < m; ++j) {
      double s = 0.0;
      for (int k = 0; k < m; ++k) s += R[i * m + k] * U[k * m + j];
      RU[i * m + j] = s;
    }
  for (int j = 0; j < m; ++j) {
    double *restrict dn = Dn + (size_t)j * N;
    for (size_t c = 0; c < N; ++c) dn[c] = 0.0;
    for (int k = 0; k < m; ++k) {
      const double a = RU[k * m + j];
      const double *restrict dk = D + (size_t)k * N;
      for (size_t c = 0; c < N; ++c) dn[c] += a * dk[c];
    }
  }
  memcpy(D, Dn, sizeof(double) * (size_t)m * N);
}

/* U of every order (bdf_R at factor 1), Us + order (MAX_ORDER + 1)^2 */
static void bdf_U(double *Us) {
  const int M = (BDF_MAX_ORDER + 1) * (BDF_MAX_ORDER + 1);
  for (int order = 0; order <= BDF_MAX_ORDER; ++order) bdf_R(order, 1.0, Us + order * M);
}

/* A = I - c J (J row-major; A column-major, n * n + n doubles), LU-factored (rodas.c's
 * lu_factor, LAPACK's dgetf2): 1 when a pivot is zero or not finite */
static int bdf_lu(int n, const double *restrict J, double c, double *restrict A,
                  int *restrict piv) {
  for (int col = 0; col < n; ++col)
    for (int r = 0; r < n; ++r)
      A[(size_t)col * n + r] = (r == col ? 1.0 : 0.0) - c * J[(size_t)r * n + col];
  return lu_factor(n, A, piv);
}

/* the dense output of BdfDenseOutput at time s from a step ending at t with size h, order
 * and differences D */
static void bdf_dense(int n, int order, double t, double h, const double *D, double s,
                      double *out) {
  double p[BDF_MAX_ORDER];
  double acc = 1.0;
  for (int j = 0; j < order; ++j) {
    acc *= (s - (t - h * (double)j)) / (h * (double)(1 + j));
    p[j] = acc;
  }
  for (int i = 0; i < n; ++i) {
    double y = 0.0;
    for (int j = 1; j <= order; ++j) y += D[(size_t)j * (size_t)n + i] * p[j - 1];
    out[i] = y + D[i];
  }
}

int odin_bdf_run(odin_fn f, odin_work_fn work, int n_in, const odin_int *in_sizes,
                 int t_index, int x_index, odin_fn jf, odin_work_fn jwork, int jn_in,
                 const odin_int *jin_sizes, int jn_out, int jx_out, const odin_int *colind,
                 const odin_int *row, int autonomous, int nseg, const double *tseg,
                 const double *pseg, long np_seg, const int *nout_seg, const double *tout,
                 double *x, double *xout, double rtol, double atol, long max_steps,
                 long *stats, double *hlog, long nhlog, odin_poll_fn poll) {
  (void)autonomous;   /* the BDF needs no f_t */
  if (n_in < 1 || x_index < 0 || x_index >= n_in || t_index >= n_in || nseg < 1
      || jx_out < 0 || jx_out >= jn_out)
    return ODIN_BAD_INPUT;
  const int n = (int)in_sizes[x_index];
  const int nd = BDF_MAX_ORDER + 3;
  const size_t sw = 2 * (BDF_MAX_ORDER + 1) * (BDF_MAX_ORDER + 1)
                    + (size_t)(BDF_MAX_ORDER + 1) * (size_t)n;
  rhs_t r;
  jac_t jc;
  double *mem = malloc(sizeof(double) * ((size_t)n * (nd + 11) + 2 * (size_t)n * (size_t)n
                                         + sw));
  int *piv = malloc(sizeof(int) * (size_t)(n > 0 ? n : 1));
  int opened = rhs_open(&r, f, work, n_in, in_sizes, t_index, x_index);
  int jopened = jac_open(&jc, jf, jwork, jn_in, t_index, x_index, jn_out, jx_out,
                         colind, row, n);
  if (opened || jopened || !mem || !piv) {
    rhs_close(&r); jac_close(&jc); free(mem); free(piv);
    return opened ? opened : jopened ? jopened : ODIN_NO_MEMORY;
  }
  double *D = mem, *y = D + (size_t)nd * n, *y_new = y + n, *yp = y_new + n, *psi = yp + n,
         *d = psi + n, *fv = d + n, *dy = fv + n, *scale = dy + n, *y1 = scale + n,
         *f1 = y1 + n, *J = f1 + n, *A = J + (size_t)n * (size_t)n,
         *W = A + (size_t)n * (size_t)n + n;
  /* SciPy's constants: gamma_k = sum_{j<=k} 1/j, alpha_k = (1 - kappa_k) gamma_k,
   * error_const_k = kappa_k gamma_k + 1/(k + 1) */
  const double kappa[BDF_MAX_ORDER + 1] = {0, -0.1850, -1.0 / 9.0, -0.0823, -0.0415, 0};
  double gam[BDF_MAX_ORDER + 1], alpha[BDF_MAX_ORDER + 1], econst[BDF_MAX_ORDER + 2];
  gam[0] = 0.0;
  for (int k = 1; k <= BDF_MAX_ORDER; ++k) gam[k] = gam[k - 1] + 1.0 / (double)k;
  for (int k = 0; k <= BDF_MAX_ORDER; ++k) {
    alpha[k] = (1.0 - kappa[k]) * gam[k];
    econst[k] = kappa[k] * gam[k] + 1.0 / (double)(k + 1);
  }
  econst[BDF_MAX_ORDER + 1] = 1.0 / (double)(BDF_MAX_ORDER + 2);  /* kappa, gamma: 0 there */
  enum { UM = (BDF_MAX_ORDER + 1) * (BDF_MAX_ORDER + 1) };
  double Us[(BDF_MAX_ORDER + 1) * UM];
  bdf_U(Us);
  const double eps = 2.220446049250313e-16;
  const double newton_tol = fmax(10 * eps / rtol, fmin(0.03, sqrt(rtol)));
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
    if (rhs(&r, t, y, fv)) { code = ODIN_FUNCTION_FAILED; break; }
    double h_abs;   /* select_initial_step, order 1 */
    if (first_step(&r, n, t, tb - t, y, fv, 1, rtol, atol, scale, y1, f1, &h_abs)) {
      code = ODIN_FUNCTION_FAILED;
      break;
    }
    if (jac_eval(&jc, t, y, J, n)) { code = ODIN_FUNCTION_FAILED; break; }
    memcpy(D, y, sizeof(double) * (size_t)n);
    for (int i = 0; i < n; ++i) D[(size_t)n + i] = fv[i] * h_abs;
    int order = 1, n_equal = 0, lu_ok = 0;   /* lu_ok: SciPy's LU is not None */
    while (t < tb) {
      const double min_step = 10 * fabs(nextafter(t, INFINITY) - t);
      if (max_steps > 0 && since_out >= max_steps) { code = ODIN_MAX_STEPS; break; }
      if (h_abs < min_step) {
        bdf_change_D(D, order, min_step / h_abs, n, Us + order * UM, W);
        h_abs = min_step;
        n_equal = 0;
      }
      int current_jac = 0, accepted = 0, n_iter = 0, why = 0;   /* why: last failure */
      double t_new = t, h = h_abs, err_norm = 0.0;
      while (!accepted) {
        if (h_abs < min_step) {
          code = why == 1 ? ODIN_FUNCTION_FAILED : why == 2 ? ODIN_SINGULAR
                                                            : ODIN_STEP_TOO_SMALL;
          break;
        }
        h = h_abs;
        t_new = t + h;
        if (t_new - tb > 0) {
          t_new = tb;
          bdf_change_D(D, order, fabs(t_new - t) / h_abs, n, Us + order * UM, W);
          n_equal = 0;
          lu_ok = 0;
        } else if (t_new - t != h_abs) {
          /* the step a double can take from t, t_new - t, is not h_abs (|t| large against
           * h_abs): the differences rescaled to it, so the polynomial's spacing is the step
           * taken. SciPy keeps them at h_abs; then d carries (t_new - t - h_abs) f, up to
           * ulp(t) |f| / 2 whatever the step, and where that exceeds atol the error test
           * fails at every step size ("Required step size is less than spacing between
           * numbers"; tests/test_bdf.py: a rotation started at t = 1e5) */
          bdf_change_D(D, order, (t_new - t) / h_abs, n, Us + order * UM, W);
        }
        h = t_new - t;
        h_abs = fabs(h);
        /* y_p = sum_j D_j and psi = sum_{j>=1} gamma_j D_j / alpha, each summed over j in
         * ascending order from 0.0 (the components innermost) */
        for (int i = 0; i < n; ++i) { yp[i] = 0.0; psi[i] = 0.0; }
        for (int j = 0; j <= order; ++j) {
          const double *restrict Dj = D + (size_t)j * n;
          for (int i = 0; i < n; ++i) yp[i] += Dj[i];
        }
        for (int j = 1; j <= order; ++j) {
          const double *restrict Dj = D + (size_t)j * n;
          const double gj = gam[j];
          for (int i = 0; i < n; ++i) psi[i] += Dj[i] * gj;
        }
        for (int i = 0; i < n; ++i) {
          scale[i] = atol + rtol * fabs(yp[i]);
          psi[i] = psi[i] / alpha[order];
        }
        const double c = h / alpha[order];
        int converged = 0;
        for (;;) {
          int singular = 0;
          if (!lu_ok) {
            if (bdf_lu(n, J, c, A, piv)) singular = 1;
            else { lu_ok = 1; st[RS_NDEC]++; }
          }
          if (!singular) {
            /* solve_bdf_system */
            memcpy(y_new, yp, sizeof(double) * (size_t)n);
            memset(d, 0, sizeof(double) * (size_t)n);
            double dy_norm_old = -1.0;
            converged = 0;
            int kk;
            for (kk = 0; kk < BDF_NEWTON_MAXITER; ++kk) {
              if (rhs(&r, t_new, y_new, fv)) { why = 1; break; }
              for (int i = 0; i < n; ++i) dy[i] = c * fv[i] - psi[i] - d[i];
              lu_solve(n, A, piv, dy);
              const double dy_norm = rms(dy, scale, n);
              const double rate = dy_norm_old < 0 ? -1.0 : dy_norm / dy_norm_old;
              if (rate >= 0 && (rate >= 1 || pow(rate, BDF_NEWTON_MAXITER - kk) / (1 - rate)
                                * dy_norm > newton_tol))
                break;
              for (int i = 0; i < n; ++i) { y_new[i] += dy[i]; d[i] += dy[i]; }
              if (dy_norm == 0 || (rate >= 0 && rate / (1 - rate) * dy_norm < newton_tol)) {
                converged = 1;
                break;
              }
              dy_norm_old = dy_norm;
            }
            n_iter = kk + 1;
          } else {
            lu_ok = 0;
            why = 2;
          }
          if (converged) break;
          if (current_jac) break;
          if (jac_eval(&jc, t_new, yp, J, n)) { code = ODIN_FUNCTION_FAILED; break; }
          lu_ok = 0;
          current_jac = 1;
        }
        if (code != ODIN_OK) break;
        if (!converged) {
          h_abs *= 0.5;
          bdf_change_D(D, order, 0.5, n, Us + order * UM, W);
          n_equal = 0;
          lu_ok = 0;
          st[RS_REJ]++;
          continue;
        }
        const double safety = 0.9 * (2 * BDF_NEWTON_MAXITER + 1)
                              / (double)(2 * BDF_NEWTON_MAXITER + n_iter);
        for (int i = 0; i < n; ++i) {
          scale[i] = atol + rtol * fabs(y_new[i]);
          dy[i] = econst[order] * d[i];
        }
        err_norm = rms(dy, scale, n);
        if (!(err_norm <= 1)) {      /* a NaN estimate rejects the step */
          const double factor = fmax(BDF_MIN_FACTOR, safety * pow(err_norm,
                                                                 -1.0 / (order + 1)));
          h_abs *= factor;
          bdf_change_D(D, order, factor, n, Us + order * UM, W);
          n_equal = 0;
          st[RS_REJ]++;
          /* SciPy keeps the LU here, that of the larger step's c: Newton converged, so the
           * next try iterates with it */
        } else {
          accepted = 1;
          why = 0;
          ++n_equal;
          /* the differences: D^{j+1} y_n = D^j y_n - D^j y_{n-1}; d = D^{order+1} y_n */
          const size_t o = (size_t)order;
          for (int i = 0; i < n; ++i) {
            D[(o + 2) * n + i] = d[i] - D[(o + 1) * n + i];
            D[(o + 1) * n + i] = d[i];
          }
          for (int j = order; j >= 0; --j)
            for (int i = 0; i < n; ++i) D[(size_t)j * n + i] += D[(size_t)(j + 1) * n + i];
          if (n_equal >= order + 1) {
            double em = INFINITY, ep = INFINITY;
            if (order > 1) {
              for (int i = 0; i < n; ++i) dy[i] = econst[order - 1] * D[o * n + i];
              em = rms(dy, scale, n);
            }
            if (order < BDF_MAX_ORDER) {
              for (int i = 0; i < n; ++i) dy[i] = econst[order + 1] * D[(o + 2) * n + i];
              ep = rms(dy, scale, n);
            }
            const double norms[3] = {em, err_norm, ep};
            double best = -1.0;
            int arg = 0;
            for (int q = 0; q < 3; ++q) {
              /* error_norms ** (-1 / (order - 1 + q)): inf for a zero norm, 0 for inf */
              const double fq = pow(norms[q], -1.0 / (double)(order + q));
              if (fq > best) { best = fq; arg = q; }
            }
            order += arg - 1;
            const double factor = fmin(BDF_MAX_FACTOR, safety * best);
            h_abs *= factor;
            bdf_change_D(D, order, factor, n, Us + order * UM, W);
            n_equal = 0;
            lu_ok = 0;
          }
        }
      }
      if (code != ODIN_OK) break;
      st[RS_ACC]++;
      ++since_out;
      if (poll && st[RS_ACC] % POLL_STEPS == 0 && poll()) code = ODIN_INTERRUPTED;
      if (hlog && st[RS_NHLOG] < nhlog) hlog[st[RS_NHLOG]++] = h;
      while (iout < last_out && tout[iout] <= t_new) {
        double *xo = xout + (size_t)iout * (size_t)n;
        if (tout[iout] == t_new) memcpy(xo, y_new, sizeof(double) * (size_t)n);
        else bdf_dense(n, order, t_new, h_abs, D, tout[iout], xo);
        ++iout;
        since_out = 0;
      }
      t = t_new;
      memcpy(y, y_new, sizeof(double) * (size_t)n);
      if (code != ODIN_OK) break;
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
