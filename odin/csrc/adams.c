/* Variable-step, variable-order Adams-Bashforth-Moulton PECE with local extrapolation, driving
 * a CasADi-generated function through its C ABI. For the non-stiff output-feedback loop
 * (odin.integrate 'adams').
 *
 * Method: L. F. Shampine, M. K. Gordon, Computer Solution of Ordinary Differential Equations:
 * the Initial Value Problem, Freeman 1975: the codes DE / STEP / INTRP (the same algorithm as
 * SLATEC's DDEABM / DSTEPS and MATLAB's ode113). The past derivatives are kept as modified
 * divided differences phi_i (n values each); psi, alpha, beta, sig, the integration
 * coefficients g (through v and w) follow STEP's blocks 1-4 statement for statement: orders
 * 1..12, a predictor of order k, the corrector of order k + 1 (local extrapolation), the error
 * estimates at orders k - 2, k - 1, k and k + 1 as if the step had been constant (gstr), the
 * order lowered or raised as there, the step doubled, kept or set to
 * h max(0.5, min(0.9, (eps/2 / erk)^(1/(k+1)))); after the third consecutive failure order 1
 * and from the fourth the step sqrt(eps/2 / erk) h; phase 1 (order and step raised on every
 * step until an estimate says otherwise) after each start. The first step is STEP's:
 * h = 0.25 sqrt(eps / ||f(t, y)||) unless the interval is shorter; compensated summation of the
 * predictor and corrector (phi_15, phi_16) when the tolerance is within 100x of the rounding
 * level, as there. Output at the sample times by INTRP (the interpolating polynomial of the
 * last step, kold + 1 differences).
 *
 * Error scale, as close to dop853's as the method allows: STEP requires the L2 norm of
 * (local error) / wt below eps; here eps = 1 and wt_l = sqrt(n) (atol + rtol |y_l|) with y at
 * the start of the step (DE's weights, set before each step), so the test is dop853's RMS
 * norm of the error over atol + rtol |y| (dop853 scales by max(|y|, |y_new|); the Adams
 * estimate is formed before y_new exists).
 *
 * Segments as odin_dop853_run: the run is cut at tseg[0] < ... < tseg[nseg], the inputs of
 * segment k come from pseg + k np_seg, the integrator restarts at each cut (order 1, new first
 * step), and no step crosses a cut: the step is limited to the distance to it (as DDEABM with
 * TSTOP; within 4 u |t| of it the state is extrapolated along f, as DE does).
 *
 * It includes dop853.c (one translation unit, odin.integrate compiles this file) for what they
 * share: rhs_t, rhs_inputs, rhs (non-finite results count as failures), work_alloc, the ODIN_*
 * codes, POLL_STEPS and the statistics layout ST_*. A failed or non-finite evaluation fails
 * the step (as an error-test failure: restore, halve); steps rejected below 10 ulp of t end
 * the run with ODIN_FUNCTION_FAILED (or ODIN_STEP_TOO_SMALL when f did not fail).
 * ST_STIFF counts DE's stiffness indicator: accepted steps after 50 consecutive steps at order
 * <= 4; with detect_stiff, a run that exceeds max_steps while it is set ends with ODIN_STIFF
 * (DE's iflag 5) instead of ODIN_MAX_STEPS.
 */
#include "dop853.c"
#include <float.h>

#define AB_KMAX 12
/* twou, fouru: 2 u and 4 u, u the unit roundoff (DBL_EPSILON / 2) */
#define AB_TWOU DBL_EPSILON
#define AB_FOURU (2.0 * DBL_EPSILON)

/* 1 / i (as 1.0 / i computes it: a correctly rounded quotient), for INTRP */
static const double AB_INV[14] = {0, 1.0 / 1, 1.0 / 2, 1.0 / 3, 1.0 / 4, 1.0 / 5, 1.0 / 6,
                                  1.0 / 7, 1.0 / 8, 1.0 / 9, 1.0 / 10, 1.0 / 11, 1.0 / 12,
                                  1.0 / 13};
/* STEP's constants: 2^(k+1) and the error constants of the constant-step formulas */
static const double AB_TWO[14] = {0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0, 256.0, 512.0,
                                  1024.0, 2048.0, 4096.0, 8192.0};
static const double AB_GSTR[14] = {0, 0.5, 0.0833, 0.0417, 0.0264, 0.0188, 0.0143, 0.0114,
                                   0.00936, 0.00789, 0.00679, 0.00592, 0.00524, 0.00468};

/* The state of STEP between calls; arrays indexed from 1 as in the Fortran */
typedef struct {
  int n, np, k, kold, ns, ifail, phase1, nornd, start;   /* np: n rounded up to AB_V */
  double h, hold, xold, eps, rtol;
  int to_end;          /* the step was limited to end the segment at xend */
  double h_end, xend;
  double psi[AB_KMAX + 1], alpha[AB_KMAX + 1], beta[AB_KMAX + 1], sig[AB_KMAX + 2],
         v[AB_KMAX + 1], w[AB_KMAX + 2], g[AB_KMAX + 2];
  double *phi;      /* 17 columns of np: PHI(l, i) = phi[i np + l], i = 1..16; every vector
                     * np long, its entries n..np-1 zero throughout */
  double *p, *yp, *iwt, *ynew;
} ab_t;

#define PHI(s, i) ((s)->phi + (size_t)(i) * (size_t)(s)->np)
/* the inner loops run over AB_V components at a time (the vectors padded with zeros), as
 * vectors of the compiler's vector extension (GCC and Clang) */
#define AB_V 4
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wpsabi"   /* static inline helpers: no ABI is crossed */
#endif
typedef double ab_v __attribute__((vector_size(AB_V * sizeof(double))));
typedef double ab_v2 __attribute__((vector_size(2 * sizeof(double))));
static inline ab_v ab_ld(const double *p) { ab_v v; memcpy(&v, p, sizeof v); return v; }
#define ab_st(p, v) do { const ab_v ab_st_ = (v); memcpy((p), &ab_st_, sizeof ab_st_); } while (0)
static inline double ab_sum(const ab_v *v) {
  double s = 0.0;
  for (int m = 0; m < AB_V; ++m) s += (*v)[m];
  return s;
}

/* rhs (dop853.c) with the test for non-finite results over the padded vector at once:
 * 0 x is 0 for every finite x and NaN otherwise. 1: f failed or a result is not finite. */
static int ab_rhs(rhs_t *r, int np, double t, const double *x, double *out) {
  r->t = t;
  r->arg[r->x_index] = x;
  r->res[0] = out;
  r->nfev++;
  if (r->f(r->arg, r->res, r->iw, r->w, 0)) return 1;
  ab_v z = {0};
  for (int l0 = 0; l0 < np; l0 += AB_V) z += 0.0 * ab_ld(out + l0);
  return !(ab_sum(&z) == 0.0);
}

/* The short triangular recurrences of the coefficients run scalar: vectorized, each pass
 * reloads what the one before stored, off by one element, and stalls on store forwarding */
#if defined(__GNUC__) && !defined(__clang__)
#define AB_SCALAR __attribute__((optimize("no-tree-vectorize")))
#else
#define AB_SCALAR
#endif

/* STEP's block 1 where the coefficients change (k >= ns): psi, alpha, beta, sig and the
 * integration coefficients g through v and w */
static AB_SCALAR void ab_coefficients(ab_t *s, int k, int ns, double h) {
  const int kp1 = k + 1, kp2 = k + 2, nsp1 = ns + 1;
  s->beta[ns] = 1.0;
  s->alpha[ns] = 1.0 / ns;
  double temp1 = h * ns;
  s->sig[nsp1] = 1.0;
  for (int i = nsp1; i <= k; ++i) {
    const double temp2 = s->psi[i - 1];
    s->psi[i - 1] = temp1;
    s->beta[i] = s->beta[i - 1] * s->psi[i - 1] / temp2;
    temp1 = temp2 + h;
    s->alpha[i] = h / temp1;
    s->sig[i + 1] = i * s->alpha[i] * s->sig[i];
  }
  s->psi[k] = temp1;
  /* g through v and w */
  if (ns <= 1) {
    for (int iq = 1; iq <= k; ++iq) { s->v[iq] = 1.0 / (iq * (iq + 1)); s->w[iq] = s->v[iq]; }
  } else {
    if (k > s->kold) {     /* the order was raised: the diagonal part of v */
      s->v[k] = 1.0 / (k * kp1);
      for (int j = 1; j <= ns - 2; ++j) {
        const int i = k - j;
        s->v[i] -= s->alpha[j + 1] * s->v[i + 1];
      }
    }
    const int limit1 = kp1 - ns;
    const double temp5 = s->alpha[ns];
    for (int iq = 1; iq <= limit1; ++iq) { s->v[iq] -= temp5 * s->v[iq + 1]; s->w[iq] = s->v[iq]; }
    s->g[nsp1] = s->w[1];
  }
  for (int i = ns + 2; i <= kp1; ++i) {
    const int limit2 = kp2 - i;
    const double temp6 = s->alpha[i - 1];
    for (int iq = 1; iq <= limit2; ++iq) s->w[iq] -= temp6 * s->w[iq + 1];
    s->g[i] = s->w[1];
  }
}

/* One step of STEP from (x, y) with the weights 1/wt in s->iwt: 0 a step was taken (x, y
 * advanced; s->h the next step), 1 f failed on every try down to the smallest step
 * (min_step), 2 the step fell below min_step otherwise, 3 the tolerance is below the rounding
 * level. rejected counts the failed tries. On s->start, yp must hold f(x, y). */
static int ab_step(ab_t *s, rhs_t *r, double *x, double *y, double min_step, long *rejected) {
  const int n = s->n, np = s->np;
  const double *iwt = s->iwt;
  double *p = s->p, *yp = s->yp;
  int failed = 0;
  /* block 0: the tolerance against the rounding level; first step */
  const double p5eps = 0.5 * s->eps;
  /* with wt_l >= sqrt(n) rtol |y_l|, ||y / wt|| <= 1 / rtol: for rtol >= 4 twou the test
   * below cannot fail, and round is needed only to choose the summation at a start */
  double round = 0.0;
  if (s->start || s->rtol < 4.0 * AB_TWOU) {
    ab_v rv = {0};
    for (int l0 = 0; l0 < np; l0 += AB_V) {
      const ab_v q = ab_ld(y + l0) * ab_ld(iwt + l0);
      rv += q * q;
    }
    round = AB_TWOU * sqrt(ab_sum(&rv));
    if (p5eps < round) return 3;
  }
  s->g[1] = 1.0; s->g[2] = 0.5; s->sig[1] = 1.0;
  if (s->start) {
    ab_v sv = {0};
    for (int l0 = 0; l0 < np; l0 += AB_V) {
      const ab_v ypv = ab_ld(yp + l0), q = ypv * ab_ld(iwt + l0);
      ab_st(PHI(s, 1) + l0, ypv);
      ab_st(PHI(s, 2) + l0, (ab_v){0});
      sv += q * q;
    }
    const double sum = sqrt(ab_sum(&sv));
    double absh = fabs(s->h);
    if (s->eps < 16.0 * sum * s->h * s->h) absh = 0.25 * sqrt(s->eps / sum);
    s->h = fmax(absh, min_step);
    s->hold = 0.0; s->k = 1; s->kold = 0; s->start = 0; s->phase1 = 1; s->nornd = 1;
    if (p5eps <= 100.0 * round) {
      s->nornd = 0;
      memset(PHI(s, 15), 0, sizeof(double) * (size_t)n);
    }
  }
  s->ifail = 0;
  for (;;) {
    /* block 1: the coefficients of this step (only those that change with h) */
    const int k = s->k, kp1 = k + 1, kp2 = k + 2, km1 = k - 1, km2 = k - 2;
    const double h = s->h;
    if (h != s->hold) s->ns = 0;
    if (s->ns <= s->kold) s->ns++;
    const int ns = s->ns, nsp1 = ns + 1;
    if (k >= ns) ab_coefficients(s, k, ns, h);
    /* block 2: phi to phi star, predict, evaluate, estimate the errors. One pass over the
     * components, AB_V at a time: phi_i* = beta_i phi_i (i > ns), p = sum_i g_i phi_i* and
     * phi_i = sum_{m >= i} phi_m* (i = k down to 1, STEP's order of operations); phi_{k+2}
     * = phi_{k+1}, phi_{k+1} = 0 */
    double bsc[AB_KMAX + 2];
    for (int i = 1; i <= k; ++i) bsc[i] = 1.0;
    for (int i = nsp1; i <= k; ++i) bsc[i] = s->beta[i];
    const double *g = s->g;
    for (int l0 = 0; l0 < np; l0 += AB_V) {
      ab_v acc = {0}, pp = {0};
      for (int i = k; i >= 1; --i) {
        double *ph = PHI(s, i) + l0;
        const ab_v v = bsc[i] * ab_ld(ph);
        pp += g[i] * v;
        acc += v;
        ab_st(ph, acc);
      }
      double *pk1 = PHI(s, kp1) + l0, *pk2 = PHI(s, kp2) + l0;
      ab_st(pk2, ab_ld(pk1));
      ab_st(pk1, (ab_v){0});
      const ab_v yv = ab_ld(y + l0);
      if (s->nornd) {
        ab_st(p + l0, yv + h * pp);
      } else {
        double *p15 = PHI(s, 15) + l0, *p16 = PHI(s, 16) + l0;
        const ab_v tau = h * pp - ab_ld(p15), pv = yv + tau;
        ab_st(p + l0, pv);
        ab_st(p16, (pv - yv) - tau);
      }
    }
    s->xold = *x;
    const double xnew = (s->to_end && h == s->h_end) ? s->xend : *x + h;
    const double absh = fabs(h);
    failed = ab_rhs(r, np, xnew, p, yp);
    double erkm2 = 0.0, erkm1 = 0.0, erk = 0.0, err = NAN;
    int knew = k;
    double *ynew = s->ynew;
    const double temp1 = h * g[kp1];
    if (!failed) {
      /* the estimates at orders k - 2, k - 1, k (sums of AB_V partial sums) and, for the
       * corrector below, ynew = p + h g_{k+1} (f(p) - phi_1) */
      const double *phi1 = PHI(s, 1), *phik = PHI(s, k), *phikm1 = PHI(s, km1 > 0 ? km1 : 1),
                   *p16 = PHI(s, 16);
      ab_v e2 = {0}, e1 = {0}, e0 = {0};
      for (int l0 = 0; l0 < np; l0 += AB_V) {
        const ab_v temp3 = ab_ld(iwt + l0), temp4 = ab_ld(yp + l0) - ab_ld(phi1 + l0);
        const ab_v q2 = (ab_ld(phikm1 + l0) + temp4) * temp3,
                   q1 = (ab_ld(phik + l0) + temp4) * temp3, q0 = temp4 * temp3;
        e2 += q2 * q2; e1 += q1 * q1; e0 += q0 * q0;
        if (s->nornd) ab_st(ynew + l0, ab_ld(p + l0) + temp1 * temp4);
        else ab_st(ynew + l0, temp1 * temp4 - ab_ld(p16 + l0));     /* rho */
      }
      erkm2 = ab_sum(&e2); erkm1 = ab_sum(&e1); erk = ab_sum(&e0);
      if (km2 > 0) erkm2 = absh * s->sig[km1] * AB_GSTR[km2] * sqrt(erkm2);
      if (km2 >= 0) erkm1 = absh * s->sig[k] * AB_GSTR[km1] * sqrt(erkm1);
      const double temp5 = absh * sqrt(erk);
      err = temp5 * (g[k] - g[kp1]);
      erk = temp5 * s->sig[kp1] * AB_GSTR[k];
      if (km2 > 0) { if (fmax(erkm1, erkm2) <= erk) knew = km1; }
      else if (km2 == 0) { if (erkm1 <= 0.5 * erk) knew = km1; }
    }
    if (err <= s->eps) {        /* false for NaN: a failed evaluation fails the step */
      /* block 4: correct (above) and evaluate */
      if (!s->nornd) {
        double *p15 = PHI(s, 15);
        for (int l = 0; l < n; ++l) {
          const double rho = ynew[l];
          ynew[l] = p[l] + rho;
          p15[l] = (ynew[l] - p[l]) - rho;
        }
      }
      failed = ab_rhs(r, np, xnew, ynew, yp);
      if (!failed) {
        s->kold = k;
        s->hold = h;
        *x = xnew;
        /* the differences for the next step (phi_{k+1} = f(ynew) - phi_1, phi_{k+2} =
         * phi_{k+1} - phi_{k+2}, phi_i += phi_{k+1}), the estimate at order k + 1, y = ynew,
         * in one pass */
        ab_v e3 = {0};
        for (int l0 = 0; l0 < np; l0 += AB_V) {
          double *pk1 = PHI(s, kp1) + l0, *pk2 = PHI(s, kp2) + l0;
          const ab_v e = ab_ld(yp + l0) - ab_ld(PHI(s, 1) + l0), d = e - ab_ld(pk2);
          ab_st(pk1, e);
          ab_st(pk2, d);
          const ab_v q = d * ab_ld(iwt + l0);
          e3 += q * q;
          ab_st(y + l0, ab_ld(ynew + l0));
          for (int i = 1; i <= k; ++i) {
            double *ph = PHI(s, i) + l0;
            ab_st(ph, ab_ld(ph) + e);
          }
        }
        /* the order for the next step: the estimate at k + 1 unless in phase 1, the order
         * already lowered, or the step not constant long enough */
        double erkp1 = 0.0;
        int kn = k, decided = 0;
        if (knew == km1 || k == AB_KMAX) s->phase1 = 0;
        if (s->phase1) { kn = kp1; erk = 0.0; decided = 1; /* erk unused in phase 1 */ }
        else if (knew == km1) { kn = km1; erk = erkm1; decided = 1; }
        else if (kp1 > ns) decided = 1;
        if (!decided) {
          erkp1 = ab_sum(&e3);
          erkp1 = absh * AB_GSTR[kp1] * sqrt(erkp1);
          if (k == 1) {
            if (erkp1 < 0.5 * erk) { kn = kp1; erk = erkp1; }
          } else if (erkm1 <= fmin(erk, erkp1)) {
            kn = km1; erk = erkm1;
          } else if (!(erkp1 >= erk || k == AB_KMAX)) {
            kn = kp1; erk = erkp1;
          }
        }
        s->k = kn;
        /* the step for the next step */
        double hnew = h + h;
        if (!s->phase1 && !(p5eps >= erk * AB_TWO[kn + 1])) {
          hnew = h;
          if (!(p5eps >= erk)) {
            const double rr = pow(p5eps / erk, 1.0 / (kn + 1));
            hnew = absh * fmax(0.5, fmin(0.9, rr));
            hnew = fmax(hnew, min_step);
          }
        }
        s->h = hnew;
        return 0;
      }
    }
    /* block 3: the step failed; restore phi and psi, halve (order 1 on the third failure,
     * the optimal step from the fourth) */
    ++*rejected;
    s->phase1 = 0;
    for (int i = 1; i <= k; ++i) {
      const double tb = 1.0 / s->beta[i];
      double *ph = PHI(s, i);
      const double *ph1 = PHI(s, i + 1);
      for (int l = 0; l < n; ++l) ph[l] = tb * (ph[l] - ph1[l]);
    }
    for (int i = 2; i <= k; ++i) s->psi[i - 1] = s->psi[i] - h;
    s->ifail++;
    double temp2 = 0.5;
    if (s->ifail > 3 && !failed && p5eps < 0.25 * erk) temp2 = sqrt(p5eps / erk);
    if (s->ifail >= 3) knew = 1;
    s->h = temp2 * h;
    s->k = knew;
    s->ns = 0;
    if (fabs(s->h) < min_step) return failed ? 1 : 2;
  }
}

/* y + hi_j sum_i g_i,j phi_i for the outputs j < m into the rows of yout; M >= m lanes
 * accumulated (a constant where it is inlined: the accumulators stay in registers) */
static inline __attribute__((always_inline)) void
ab_intrp_sum(const ab_t *s, int ki, const ab_v *g, ab_v hi, const double *restrict y, int m,
             const int M, double *restrict yout) {
  const int n = s->n;
  for (int l0 = 0; l0 < n; l0 += AB_V) {     /* AB_V components at a time */
    ab_v acc[AB_V] = {{0}};
    for (int i = ki; i >= 1; --i) {
      const ab_v ph = ab_ld(PHI(s, i) + l0);
      for (int j = 0; j < M; ++j) acc[j] += g[i][j] * ph;
    }
    const ab_v yv = ab_ld(y + l0);
    for (int j = 0; j < m; ++j) {
      const ab_v v = yv + hi[j] * acc[j];
      double *o = yout + (size_t)j * (size_t)n + l0;
      if (l0 + AB_V <= n) ab_st(o, v);
      else for (int c = 0; c < n - l0; ++c) o[c] = v[c];
    }
  }
}

/* INTRP: the solution at m <= AB_V output times xo[0..m-1] of the last step (x, y after
 * it; kold + 1 differences) into the rows of yout (n values each). Each output is a lane of
 * the vectors of the coefficient recurrence, so m of them cost about one. */
static void ab_intrp(const ab_t *s, double x, const double *restrict y, const double *xo,
                     int m, double *restrict yout) {
  const int ki = s->kold + 1;
  ab_v hi = {0}, w[AB_KMAX + 3], g[AB_KMAX + 3];
  for (int j = 0; j < m; ++j) hi[j] = xo[j] - x;     /* lanes m..AB_V-1: hi = 0, unused */
  for (int i = 1; i <= ki; ++i) w[i] = (ab_v){0} + AB_INV[i];
  g[1] = (ab_v){0} + 1.0;
  double term = 0.0;
  for (int j = 2; j <= ki; ++j) {
    const double psijm1 = s->psi[j - 1];
    /* gamma = (hi + term) / psi_{j-1}, eta = hi / psi_{j-1}: for one or two outputs the
     * two quotients share one division of a vector as wide as they need (the division unit
     * is the bottleneck here; each lane's quotient is the same to the bit) */
    ab_v gamma, eta;
    if (m == 1) {
      const ab_v2 q = (ab_v2){hi[0] + term, hi[0]} / psijm1;
      gamma = (ab_v){q[0], 0, 0, 0};
      eta = (ab_v){q[1], 0, 0, 0};
    } else if (m == 2) {
      const ab_v q = (ab_v){hi[0] + term, hi[1] + term, hi[0], hi[1]} / psijm1;
      gamma = (ab_v){q[0], q[1], 0, 0};
      eta = (ab_v){q[2], q[3], 0, 0};
    } else {
      gamma = (hi + term) / psijm1;
      eta = hi / psijm1;
    }
    for (int i = 1; i <= ki + 1 - j; ++i) w[i] = gamma * w[i] - eta * w[i + 1];
    g[j] = w[1];
    term = psijm1;
  }
  if (m == 1) ab_intrp_sum(s, ki, g, hi, y, 1, 1, yout);
  else if (m == 2) ab_intrp_sum(s, ki, g, hi, y, 2, 2, yout);
  else ab_intrp_sum(s, ki, g, hi, y, m, AB_V, yout);
}

/* The arguments and semantics of odin_dop853_run (segments, outputs, codes, stats ST_*,
 * hlog: the accepted step sizes), by the Adams PECE method above. */
int odin_adams_run(odin_fn f, odin_work_fn work, int n_in, const odin_int *in_sizes,
                   int t_index, int x_index, int nseg, const double *tseg, const double *pseg,
                   long np_seg, const int *nout_seg, const double *tout, double *x,
                   double *xout, double rtol, double atol, long max_steps, int detect_stiff,
                   long *stats, double *hlog, long nhlog, odin_poll_fn poll) {
  if (n_in < 1 || x_index < 0 || x_index >= n_in || t_index >= n_in || nseg < 1)
    return ODIN_BAD_INPUT;
  const int n = (int)in_sizes[x_index];
  rhs_t r;
  const int np = (n + AB_V - 1) / AB_V * AB_V;
  double *mem = calloc((size_t)(np > 0 ? np : AB_V) * (17 + 5), sizeof(double));   /* zeros */
  int opened = rhs_open(&r, f, work, n_in, in_sizes, t_index, x_index);
  if (opened || !mem) {
    rhs_close(&r); free(mem);
    return opened ? opened : ODIN_NO_MEMORY;
  }
  ab_t s;
  memset(&s, 0, sizeof s);
  s.n = n; s.np = np; s.rtol = rtol;
  s.phi = mem;
  s.p = mem + 17 * (size_t)np; s.yp = s.p + np; s.iwt = s.yp + np; s.ynew = s.iwt + np;
  double *y = s.ynew + np;
  const double sqrt_n = sqrt((double)n);
  long *st = stats;
  for (int i = 0; i < ST_LEN; ++i) st[i] = 0;
  int code = ODIN_OK;
  long iout = 0, since_out = 0, kle4 = 0;
  memcpy(y, x, sizeof(double) * (size_t)n);
  /* a state that is not finite fails as in the other integrators (f may be finite there) */
  if (!all_finite(y, n)) code = ODIN_FUNCTION_FAILED;

  for (int k = 0; k < nseg && code == ODIN_OK; ++k) {
    rhs_inputs(&r, n_in, in_sizes, pseg + (size_t)k * (size_t)np_seg);
    double t = tseg[k];
    const double tb = tseg[k + 1];
    const long last_out = iout + nout_seg[k];
    if (rhs(&r, t, y, s.yp)) { code = ODIN_FUNCTION_FAILED; break; }
    s.start = 1; s.eps = 1.0; s.h = tb - t;
    kle4 = 0;
    while (t < tb) {
      if (tb - t <= AB_FOURU * fabs(t)) {      /* DE: close enough, extrapolate along f */
        for (int l = 0; l < n; ++l) y[l] += (tb - t) * s.yp[l];
        t = tb;
        if (!all_finite(y, n)) { code = ODIN_FUNCTION_FAILED; break; }
        while (iout < last_out && tout[iout] <= t) {
          memcpy(xout + (size_t)iout * (size_t)n, y, sizeof(double) * (size_t)n);
          ++iout;
          since_out = 0;
        }
        break;
      }
      /* max_steps accepted steps between two output times, as CVODES' mxstep */
      if (max_steps > 0 && since_out >= max_steps) {
        code = (detect_stiff && kle4 >= 50) ? ODIN_STIFF : ODIN_MAX_STEPS;
        break;
      }
      const double min_step = fmax(10 * fabs(nextafter(t, INFINITY) - t), AB_FOURU * fabs(t));
      s.to_end = 0;
      if (s.h >= tb - t) { s.h = tb - t; s.to_end = 1; s.h_end = s.h; s.xend = tb; }
      for (int l = 0; l < n; ++l) s.iwt[l] = 1.0 / (sqrt_n * (atol + rtol * fabs(y[l])));
      const int rc = ab_step(&s, &r, &t, y, min_step, &st[ST_REJ]);
      if (rc) {   /* 3, a tolerance below the rounding level (rtol < 4 twou): bad input */
        code = rc == 1 ? ODIN_FUNCTION_FAILED : rc == 2 ? ODIN_STEP_TOO_SMALL : ODIN_BAD_INPUT;
        break;
      }
      st[ST_ACC]++;
      ++since_out;
      if (poll && st[ST_ACC] % POLL_STEPS == 0 && poll()) code = ODIN_INTERRUPTED;
      if (hlog && st[ST_NHLOG] < nhlog) hlog[st[ST_NHLOG]++] = s.hold;
      ++kle4;
      if (s.kold > 4) kle4 = 0;
      if (kle4 >= 50) st[ST_STIFF]++;
      while (iout < last_out && tout[iout] <= t) {
        double *xo = xout + (size_t)iout * (size_t)n;
        int m = 0;          /* the outputs inside the step, up to AB_V at a time */
        while (m < AB_V && iout + m < last_out && tout[iout + m] < t) ++m;
        if (m) {
          ab_intrp(&s, t, y, tout + iout, m, xo);
          iout += m;
        } else {            /* at the step's end */
          memcpy(xo, y, sizeof(double) * (size_t)n);
          ++iout;
        }
        since_out = 0;
      }
      if (code != ODIN_OK) break;
    }
    if (code == ODIN_OK && iout != last_out) code = ODIN_BAD_INPUT;   /* tout outside segment */
  }
  memcpy(x, y, sizeof(double) * (size_t)n);
  st[ST_NOUT] = iout;
  st[ST_NFEV] = r.nfev;
  rhs_close(&r); free(mem);
  return code;
}

/* nrun independent runs of odin_adams_run, as odin_dop853_batch (the Monte Carlo) */
int odin_adams_batch(odin_fn f, odin_work_fn work, int n_in, const odin_int *in_sizes,
                     int t_index, int x_index, int nseg, const double *tseg,
                     const double *psegs, long np_seg, const int *nout_seg,
                     const double *tout, long nout, int nrun, double *x0s, double *xouts,
                     double rtol, double atol, long max_steps, int detect_stiff, long *stats,
                     int *codes, odin_poll_fn poll) {
  return batch_of(odin_adams_run, f, work, n_in, in_sizes, t_index, x_index, nseg, tseg,
                  psegs, np_seg, nout_seg, tout, nout, nrun, x0s, xouts, rtol, atol,
                  max_steps, detect_stiff, stats, codes, poll);
}
