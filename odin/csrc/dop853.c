/* Dormand-Prince 8(5,3) with dense output of order 7, driving a CasADi-generated function
 * through its C ABI (int f(const double **arg, double **res, long long *iw, double *w, int mem)).
 *
 * Method: E. Hairer, S. P. Norsett, G. Wanner, Solving Ordinary Differential Equations I,
 * 2nd ed., Springer 1993, Sec. II.5 and II.10 (the code DOP853): 12 stages of order 8, the
 * error estimate err = h ||e5||^2 / sqrt(||e5||^2 + 0.01 ||e3||^2) / sqrt(n) of the embedded
 * 5th and 3rd order formulas, 3 more stages for the dense output of order 7. The coefficients
 * below are Hairer's (dop853.f), as doubles. Step control as in SciPy's solve_ivp(method=
 * "DOP853"): factor = min(10, 0.9 err^(-1/8)) after an accepted step (at most 1 after a
 * rejection), max(0.2, 0.9 err^(-1/8)) after a rejected one; first step of each segment by
 * Hairer's rule (Sec. II.4); scale = atol + rtol max(|y|, |y_new|), RMS norm.
 * Stiffness test of DOP853 (Sec. IV.2): h |f(y_new) - f(y_12)| / |y_new - y_12| > 6.1 on 15
 * accepted steps without 6 non-stiff ones between them ends the run with ODIN_STIFF.
 *
 * Segments: the run is cut at tseg[0] < tseg[1] < ... < tseg[nseg]; on segment k the inputs
 * other than t and x are read from pseg + k * np_seg (input after input, in the function's
 * order), and the integrator restarts (new first step). nout_seg[k] output times of tout lie
 * in (tseg[k], tseg[k+1]]; the state at each is written to xout (n values per time).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

typedef long long odin_int;
typedef int (*odin_fn)(const double **arg, double **res, odin_int *iw, double *w, int mem);
typedef int (*odin_work_fn)(odin_int *sz_arg, odin_int *sz_res, odin_int *sz_iw,
                            odin_int *sz_w);

enum { ODIN_OK = 0, ODIN_MAX_STEPS = 1, ODIN_STEP_TOO_SMALL = 2, ODIN_FUNCTION_FAILED = 3,
       ODIN_STIFF = 4, ODIN_NO_MEMORY = 5, ODIN_BAD_INPUT = 6, ODIN_INTERRUPTED = 7 };
/* poll(): nonzero asks the run to stop (Ctrl-C); called every POLL_STEPS accepted steps */
typedef int (*odin_poll_fn)(void);
#define POLL_STEPS 32
/* stats: accepted steps, rejected steps, function evaluations, outputs written, stiff steps
 * flagged, entries written to hlog */
enum { ST_ACC, ST_REJ, ST_NFEV, ST_NOUT, ST_STIFF, ST_NHLOG, ST_LEN };

#define N_STAGES 12
#define SAFETY 0.9
#define MIN_FACTOR 0.2
#define MAX_FACTOR 10.0
#define STIFF_LIMIT 6.1

/* Hairer's DOP853 coefficients (dop853.f), rows of A hold the b of the 8th-order formula
 * (row 12) and the three dense-output stages (rows 13-15) */
static const double DP_C[16] = {0, 0.05260015195876773, 0.078900227938151601, 0.1183503419072274, 0.28164965809277259, 0.33333333333333331, 0.25, 0.30769230769230771, 0.6512820512820513, 0.59999999999999998, 0.8571428571428571, 1, 1, 0.10000000000000001, 0.20000000000000001, 0.77777777777777779};
static const double DP_A[16][16] = {
  {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0},
  {0.05260015195876773, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0},
  {0.0197250569845379, 0.059175170953613701, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0},
  {0.029587585476806851, 0, 0.088762756430420545, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0},
  {0.24136513415926669, 0, -0.88454947932828609, 0.92483400326179199, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0},
  {0.037037037037037035, 0, 0, 0.17082860872947386, 0.12546768756682242, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0},
  {0.037109375, 0, 0, 0.17025221101954405, 0.060216538980455959, -0.017578125, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0},
  {0.037092000118504789, 0, 0, 0.17038392571223998, 0.10726203044637328, -0.015319437748624402, 0.0082737891638140233, 0, 0, 0, 0, 0, 0, 0, 0, 0},
  {0.62411095871607569, 0, 0, -3.3608926294469414, -0.86821934684172597, 27.59209969944671, 20.154067550477894, -43.489884181069961, 0, 0, 0, 0, 0, 0, 0, 0},
  {0.47766253643826434, 0, 0, -2.4881146199716677, -0.59029082683684297, 21.230051448181193, 15.279233632882423, -33.288210968984863, -0.020331201708508627, 0, 0, 0, 0, 0, 0, 0},
  {-0.9371424300859873, 0, 0, 5.1863724288440638, 1.0914373489967295, -8.1497870107469268, -18.520065659996959, 22.739487099350505, 2.4936055526796523, -3.0467644718982196, 0, 0, 0, 0, 0, 0},
  {2.273310147516538, 0, 0, -10.534495466737249, -2.0008720582248625, -17.958931863118799, 27.94888452941996, -2.8589982771350235, -8.8728569335306293, 12.360567175794303, 0.64339274601576357, 0, 0, 0, 0, 0},
  {0.054293734116568765, 0, 0, 0, 0, 4.4503128927524092, 1.8915178993145003, -5.8012039600105849, 0.3111643669578199, -0.15216094966251609, 0.20136540080403034, 0.044710615727772587, 0, 0, 0, 0},
  {0.056167502283047954, 0, 0, 0, 0, 0, 0.25350021021662483, -0.2462390374708025, -0.12419142326381637, 0.15329179827876568, 0.0082010522956346907, 0.0075678976605456994, -0.0082979999999999998, 0, 0, 0},
  {0.031834648163502142, 0, 0, 0, 0, 0.028300909672366776, 0.053541988307438566, -0.054923748571390991, 0, 0, -0.00010834732869724932, 0.00038257109083565839, -0.00034046500868740456, 0.1413124436746325, 0, 0},
  {-0.42889630158379194, 0, 0, 0, 0, -4.697621415361164, 7.6834211960625991, 4.0689898183971103, 0.35672718745528109, 0, 0, 0, -0.0013990241651590145, 2.9475147891527724, -9.1509584721798696, 0}};
static const double DP_E3[13] = {-0.18980075407240762, 0, 0, 0, 0, 4.4503128927524092, 1.8915178993145003, -5.8012039600105849, -0.42268232132379191, -0.15216094966251609, 0.20136540080403034, 0.022651792198360821, 0};
static const double DP_E5[13] = {0.01312004499419488, 0, 0, 0, 0, -1.2251564463762044, -0.4957589496572502, 1.6643771824549864, -0.35032884874997366, 0.33417911871301748, 0.08192320648511571, -0.022355307863886294, 0};
static const double DP_D[4][16] = {
  {-8.4289382761090135, 0, 0, 0, 0, 0.56671495351937773, -3.0689499459498917, 2.3846676565120699, 2.1170345824450281, -0.87139158377797299, 2.2404374302607883, 0.63157877876946877, -0.088990336451333307, 18.148505520854727, -9.194632392478356, -4.4360363875948936},
  {10.427508642579134, 0, 0, 0, 0, 242.28349177525817, 165.20045171727028, -374.5467547226902, -22.113666853125306, 7.7334326684722638, -30.674084731089398, -9.3321305264302286, 15.697238121770845, -31.139403219565178, -9.3529243588444793, 35.816841486394082},
  {19.985053242002433, 0, 0, 0, 0, -387.03730874935178, -189.17813819516758, 527.80815920542364, -11.573902539959629, 6.8812326946963003, -1.0006050966910838, 0.77771377980534429, -2.7782057523535082, -60.196695231264123, 84.320405506677162, 11.992291136182789},
  {-25.69393346270375, 0, 0, 0, 0, -154.18974869023643, -231.5293791760455, 357.63911791061412, 93.405324183624316, -37.458323136451632, 104.0996495089623, 29.840293426660502, -43.533456590011141, 96.324553959188279, -39.177261675615441, -149.72683625798564}};

int odin_dop853_tableau(double *c, double *a, double *e3, double *e5, double *d) {
  /* the coefficients, for the test that checks their transcription */
  memcpy(c, DP_C, sizeof DP_C); memcpy(a, DP_A, sizeof DP_A);
  memcpy(e3, DP_E3, sizeof DP_E3); memcpy(e5, DP_E5, sizeof DP_E5);
  memcpy(d, DP_D, sizeof DP_D);
  return 0;
}

typedef struct {
  odin_fn f;
  int t_index, x_index, nx;
  const double **arg;
  double **res;
  odin_int *iw;
  double *w;
  double t;
  long nfev;
} rhs_t;

/* point the inputs other than t and x at the segment's values p (input after input) */
static void rhs_inputs(rhs_t *r, int n_in, const odin_int *in_sizes, const double *p) {
  for (int i = 0; i < n_in; ++i) {
    if (i == r->t_index) { r->arg[i] = &r->t; continue; }
    if (i == r->x_index) continue;
    r->arg[i] = in_sizes[i] ? p : NULL;
    p += in_sizes[i];
  }
}

static int all_finite(const double *v, int n) {
  for (int i = 0; i < n; ++i)
    if (!isfinite(v[i])) return 0;
  return 1;
}

static int rhs(rhs_t *r, double t, const double *x, double *out) {
  r->t = t;
  r->arg[r->x_index] = x;
  r->res[0] = out;
  r->nfev++;
  if (r->f(r->arg, r->res, r->iw, r->w, 0)) return 1;
  return !all_finite(out, r->nx);
}

/* The work arrays of a generated function of n_in inputs and n_out outputs (the sizes its
 * _work reports, at least n_in and n_out): ODIN_OK, ODIN_FUNCTION_FAILED (_work failed) or
 * ODIN_NO_MEMORY; the pointers start NULL, so work_free frees them in every case. */
static int work_alloc(odin_work_fn work, int n_in, int n_out, const double ***arg,
                      double ***res, odin_int **iw, double **w) {
  odin_int sz_arg = n_in, sz_res = n_out, sz_iw = 0, sz_w = 0;
  *arg = NULL; *res = NULL; *iw = NULL; *w = NULL;
  if (work && work(&sz_arg, &sz_res, &sz_iw, &sz_w)) return ODIN_FUNCTION_FAILED;
  if (sz_arg < n_in) sz_arg = n_in;
  if (sz_res < n_out) sz_res = n_out;
  *arg = calloc((size_t)sz_arg, sizeof **arg);
  *res = calloc((size_t)sz_res, sizeof **res);
  *iw = malloc(sizeof(odin_int) * (size_t)(sz_iw > 0 ? sz_iw : 1));
  *w = malloc(sizeof(double) * (size_t)(sz_w > 0 ? sz_w : 1));
  return (!*arg || !*res || !*iw || !*w) ? ODIN_NO_MEMORY : ODIN_OK;
}

static void work_free(const double **arg, double **res, odin_int *iw, double *w) {
  free(arg); free(res); free(iw); free(w);
}

/* f and its work arrays (work_alloc); rhs_close frees them in every case */
static int rhs_open(rhs_t *r, odin_fn f, odin_work_fn work, int n_in, const odin_int *in_sizes,
                    int t_index, int x_index) {
  memset(r, 0, sizeof *r);
  r->f = f; r->t_index = t_index; r->x_index = x_index; r->nx = (int)in_sizes[x_index];
  return work_alloc(work, n_in, 1, &r->arg, &r->res, &r->iw, &r->w);
}

static void rhs_close(rhs_t *r) {
  work_free(r->arg, r->res, r->iw, r->w);
}

static double rms(const double *v, const double *scale, int n) {
  /* the quotients and squares a block at a time (vectorized), summed in order */
  double s = 0.0, q[16];
  for (int i0 = 0; i0 < n; i0 += 16) {
    const int m = n - i0 < 16 ? n - i0 : 16;
    for (int i = 0; i < m; ++i) { const double d = v[i0 + i] / scale[i0 + i]; q[i] = d * d; }
    for (int i = 0; i < m; ++i) s += q[i];
  }
  return sqrt(s / n);
}

/* y(t_old + x h) from the dense output F[0..6] of one step:
 * y_old + x (F0 + (1-x) (F1 + x (F2 + (1-x) (F3 + x (F4 + (1-x) (F5 + x F6)))))) */
static void dense(const double *restrict F, const double *restrict y_old, int n, double x,
                  double *restrict y) {
  const double x1 = 1.0 - x;
  const double *F0 = F, *F1 = F + n, *F2 = F + 2 * n, *F3 = F + 3 * n, *F4 = F + 4 * n,
               *F5 = F + 5 * n, *F6 = F + 6 * n;
  for (int i = 0; i < n; ++i)
    y[i] = ((((((F6[i] * x + F5[i]) * x1 + F4[i]) * x + F3[i]) * x1 + F2[i]) * x + F1[i]) * x1
            + F0[i]) * x + y_old[i];
}

/* The stage sums sum_j a_j K_j,i, one line per row of the tableau: the terms of the nonzero
 * coefficients with j ascending (the order of SciPy's dot product, so the same sums up to the
 * rounding of the library's dot), one pass over i. K points at the 16 stage rows. */
#define KI(j) K##j[i]
#define A_(s, j) (DP_A[s][j] * KI(j))
#define ROWS const double *restrict K0 = K, *restrict K1 = K + n, *restrict K2 = K + 2 * n, \
  *restrict K3 = K + 3 * n, *restrict K4 = K + 4 * n, *restrict K5 = K + 5 * n, \
  *restrict K6 = K + 6 * n, *restrict K7 = K + 7 * n, *restrict K8 = K + 8 * n, \
  *restrict K9 = K + 9 * n, *restrict K10 = K + 10 * n, *restrict K11 = K + 11 * n, \
  *restrict K12 = K + 12 * n, *restrict K13 = K + 13 * n, *restrict K14 = K + 14 * n, \
  *restrict K15 = K + 15 * n; \
  (void)K1; (void)K2; (void)K3; (void)K4; (void)K9; (void)K10; (void)K11; (void)K12; \
  (void)K13; (void)K14; (void)K15
#define STAGE(s, SUM) do { for (int i = 0; i < n; ++i) out[i] = y[i] + h * (SUM); } while (0)

/* stage s (1..15) argument y + h sum_{j < s} a_sj K_j into out */
static void stage_arg(int s, int n, double h, const double *restrict y, const double *K,
                      double *restrict out) {
  ROWS;
  switch (s) {
  case 1: STAGE(1, A_(1, 0)); break;
  case 2: STAGE(2, A_(2, 0) + A_(2, 1)); break;
  case 3: STAGE(3, A_(3, 0) + A_(3, 2)); break;
  case 4: STAGE(4, A_(4, 0) + A_(4, 2) + A_(4, 3)); break;
  case 5: STAGE(5, A_(5, 0) + A_(5, 3) + A_(5, 4)); break;
  case 6: STAGE(6, A_(6, 0) + A_(6, 3) + A_(6, 4) + A_(6, 5)); break;
  case 7: STAGE(7, A_(7, 0) + A_(7, 3) + A_(7, 4) + A_(7, 5) + A_(7, 6)); break;
  case 8: STAGE(8, A_(8, 0) + A_(8, 3) + A_(8, 4) + A_(8, 5) + A_(8, 6) + A_(8, 7)); break;
  case 9: STAGE(9, A_(9, 0) + A_(9, 3) + A_(9, 4) + A_(9, 5) + A_(9, 6) + A_(9, 7)
                 + A_(9, 8)); break;
  case 10: STAGE(10, A_(10, 0) + A_(10, 3) + A_(10, 4) + A_(10, 5) + A_(10, 6) + A_(10, 7)
                   + A_(10, 8) + A_(10, 9)); break;
  case 11: STAGE(11, A_(11, 0) + A_(11, 3) + A_(11, 4) + A_(11, 5) + A_(11, 6) + A_(11, 7)
                   + A_(11, 8) + A_(11, 9) + A_(11, 10)); break;
  case 12: STAGE(12, A_(12, 0) + A_(12, 5) + A_(12, 6) + A_(12, 7) + A_(12, 8) + A_(12, 9)
                   + A_(12, 10) + A_(12, 11)); break;
  case 13: STAGE(13, A_(13, 0) + A_(13, 6) + A_(13, 7) + A_(13, 8) + A_(13, 9) + A_(13, 10)
                   + A_(13, 11) + A_(13, 12)); break;
  case 14: STAGE(14, A_(14, 0) + A_(14, 5) + A_(14, 6) + A_(14, 7) + A_(14, 10) + A_(14, 11)
                   + A_(14, 12) + A_(14, 13)); break;
  case 15: STAGE(15, A_(15, 0) + A_(15, 5) + A_(15, 6) + A_(15, 7) + A_(15, 8) + A_(15, 12)
                   + A_(15, 13) + A_(15, 14)); break;
  default: break;
  }
}

/* the 12 stages from K[0] = f(t, y): y_new = y + h sum_j b_j K_j, K[12] = f(t + h, y_new);
 * y12 keeps the argument of the 12th stage (for the stiffness test). 1: f failed. */
static int dp_step(rhs_t *r, int n, double t, double h, const double *y, double *K,
                   double *ys, double *y12, double *y_new) {
  for (int s = 1; s <= N_STAGES; ++s) {     /* stage s = 12 is y_new (row 12 of A holds b) */
    double *out = s < N_STAGES ? ys : y_new;
    stage_arg(s, n, h, y, K, out);
    if (s == N_STAGES - 1) memcpy(y12, ys, sizeof(double) * (size_t)n);
    if (rhs(r, t + (s < N_STAGES ? DP_C[s] : 1.0) * h, out, K + s * n)) return 1;
  }
  return 0;
}

/* err = h ||e5||^2 / sqrt((||e5||^2 + 0.01 ||e3||^2) n) of the step, with the scale
 * atol + rtol max(|y|, |y_new|) */
static double dp_error(int n, double h_abs, const double *K, const double *y,
                       const double *y_new, double rtol, double atol) {
  ROWS;
  double e5 = 0.0, e3 = 0.0;
  for (int i = 0; i < n; ++i) {
    const double inv = 1.0 / (atol + fmax(fabs(y[i]), fabs(y_new[i])) * rtol);
    const double a5 = (DP_E5[0] * KI(0) + DP_E5[5] * KI(5) + DP_E5[6] * KI(6)
                       + DP_E5[7] * KI(7) + DP_E5[8] * KI(8) + DP_E5[9] * KI(9)
                       + DP_E5[10] * KI(10) + DP_E5[11] * KI(11)) * inv;
    const double a3 = (DP_E3[0] * KI(0) + DP_E3[5] * KI(5) + DP_E3[6] * KI(6)
                       + DP_E3[7] * KI(7) + DP_E3[8] * KI(8) + DP_E3[9] * KI(9)
                       + DP_E3[10] * KI(10) + DP_E3[11] * KI(11)) * inv;
    e5 += a5 * a5; e3 += a3 * a3;
  }
  return (e5 == 0.0 && e3 == 0.0) ? 0.0 : h_abs * e5 / sqrt((e5 + 0.01 * e3) * n);
}

#define D_(m, j) (DP_D[m][j] * KI(j))
#define DROW(m) (D_(m, 0) + D_(m, 5) + D_(m, 6) + D_(m, 7) + D_(m, 8) + D_(m, 9) + D_(m, 10) \
                 + D_(m, 11) + D_(m, 12) + D_(m, 13) + D_(m, 14) + D_(m, 15))

/* the 3 more stages K[13..15] of the dense output of the step (t, y) -> (t + h, y_new).
 * 1: f failed. */
static int dp_dense_stages(rhs_t *r, int n, double t, double h, const double *y, double *K,
                           double *ys) {
  for (int s = N_STAGES + 1; s < 16; ++s) {
    stage_arg(s, n, h, y, K, ys);
    if (rhs(r, t + DP_C[s] * h, ys, K + s * n)) return 1;
  }
  return 0;
}

/* F[0..6] of the interpolant of order 7 (Hairer, Sec. II.6) from the 16 stages:
 * F0 = y_new - y, F1 = h K0 - F0, F2 = 2 F0 - h (K12 + K0), F(3+m) = h sum_j d_mj K_j */
static void dp_dense_coefficients(int n, double h, const double *y, const double *y_new,
                                  const double *K, double *F) {
  ROWS;
  double *restrict F0 = F, *restrict F1 = F + n, *restrict F2 = F + 2 * n,
         *restrict F3 = F + 3 * n, *restrict F4 = F + 4 * n, *restrict F5 = F + 5 * n,
         *restrict F6 = F + 6 * n;
  for (int i = 0; i < n; ++i) {
    const double dy = y_new[i] - y[i];
    F0[i] = dy;
    F1[i] = h * KI(0) - dy;
    F2[i] = 2 * dy - h * (KI(12) + KI(0));
    F3[i] = DROW(0) * h;
    F4[i] = DROW(1) * h;
    F5[i] = DROW(2) * h;
    F6[i] = DROW(3) * h;
  }
}

/* The same interpolant at one theta straight from the stages, without F:
 * y + w_dy (y_new - y) + sum_j w_j K_j, where (dense's Horner form expanded) the coefficient
 * of F_m is c_m = theta^a (1 - theta)^b: c0 = th, c1 = th s, c2 = th^2 s, c3 = th^2 s^2,
 * c4 = th^3 s^2, c5 = th^3 s^3, c6 = th^4 s^3 (s = 1 - th); so w_dy = c0 - c1 + 2 c2,
 * w_j = h sum_m c_(3+m) d_mj, plus h (c1 - c2) for K0 and -h c2 for K12. Cheaper than F for
 * a few samples in a step (DIRECT_MAX). */
static void dense_direct(int n, double h, double th, const double *restrict y,
                         const double *restrict y_new, const double *K, double *restrict out) {
  ROWS;
  const double s1 = 1.0 - th;
  const double c0 = th, c1 = th * s1, c2 = c1 * th, c3 = c2 * s1, c4 = c3 * th, c5 = c4 * s1,
               c6 = c5 * th;
  double w[16];
  for (int j = 0; j < 16; ++j)
    w[j] = h * (c3 * DP_D[0][j] + c4 * DP_D[1][j] + c5 * DP_D[2][j] + c6 * DP_D[3][j]);
  w[0] += h * (c1 - c2);
  w[12] -= h * c2;
  const double wd = c0 - c1 + 2 * c2;
  for (int i = 0; i < n; ++i)
    out[i] = y[i] + wd * (y_new[i] - y[i])
             + (w[0] * KI(0) + w[5] * KI(5) + w[6] * KI(6) + w[7] * KI(7) + w[8] * KI(8)
                + w[9] * KI(9) + w[10] * KI(10) + w[11] * KI(11) + w[12] * KI(12)
                + w[13] * KI(13) + w[14] * KI(14) + w[15] * KI(15));
}

/* samples inside one step up to which dense_direct is used (above, F once and dense: about
 * 50 products per element for F against 14 per sample, 7 per sample with F) */
#define DIRECT_MAX 5

int odin_dop853_run(odin_fn f, odin_work_fn work, int n_in, const odin_int *in_sizes,
                    int t_index, int x_index, int nseg, const double *tseg,
                    const double *pseg, long np_seg, const int *nout_seg, const double *tout,
                    double *x, double *xout, double rtol, double atol, long max_steps,
                    int detect_stiff, long *stats, double *hlog, long nhlog,
                    odin_poll_fn poll) {
  if (n_in < 1 || x_index < 0 || x_index >= n_in || t_index >= n_in || nseg < 1)
    return ODIN_BAD_INPUT;
  const int n = (int)in_sizes[x_index];
  rhs_t r;
  double *mem = malloc(sizeof(double) * (size_t)n * (16 + 7 + 6));
  int opened = rhs_open(&r, f, work, n_in, in_sizes, t_index, x_index);
  if (opened || !mem) {
    rhs_close(&r); free(mem);
    return opened ? opened : ODIN_NO_MEMORY;
  }
  double *K = mem, *F = K + 16 * n, *y = F + 7 * n, *y_new = y + n, *ys = y_new + n,
         *y12 = ys + n, *scale = y12 + n, *tmp = scale + n;
  long *st = stats;
  for (int i = 0; i < ST_LEN; ++i) st[i] = 0;
  int code = ODIN_OK, iasti = 0, nonsti = 0;
  long iout = 0, since_out = 0;
  memcpy(y, x, sizeof(double) * (size_t)n);

  for (int k = 0; k < nseg && code == ODIN_OK; ++k) {
    rhs_inputs(&r, n_in, in_sizes, pseg + (size_t)k * (size_t)np_seg);
    double t = tseg[k];
    const double tb = tseg[k + 1];
    long last_out = iout + nout_seg[k];
    if (rhs(&r, t, y, K)) { code = ODIN_FUNCTION_FAILED; break; }   /* K[0] = f(t, y) */
    /* first step, Hairer's rule (Sec. II.4, as SciPy's select_initial_step, order 7) */
    double h_abs;
    {
      for (int i = 0; i < n; ++i) scale[i] = atol + fabs(y[i]) * rtol;
      double d0 = rms(y, scale, n), d1 = rms(K, scale, n), h0;
      h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
      if (h0 > tb - t) h0 = tb - t;
      for (int i = 0; i < n; ++i) ys[i] = y[i] + h0 * K[i];
      if (rhs(&r, t + h0, ys, tmp)) { code = ODIN_FUNCTION_FAILED; break; }
      for (int i = 0; i < n; ++i) tmp[i] -= K[i];
      double d2 = rms(tmp, scale, n) / h0, h1;
      if (d1 <= 1e-15 && d2 <= 1e-15) h1 = fmax(1e-6, h0 * 1e-3);
      else h1 = pow(0.01 / fmax(d1, d2), 1.0 / 8.0);
      h_abs = fmin(fmin(100 * h0, h1), tb - t);
    }
    while (t < tb) {
      const double min_step = 10 * fabs(nextafter(t, INFINITY) - t);
      if (h_abs < min_step) h_abs = min_step;
      int rejected = 0, accepted = 0, failed = 0;
      double h = 0.0, t_new = t;
      while (!accepted) {
        /* steps rejected down to 10 ulp because f failed or was not finite: say that */
        if (h_abs < min_step) { code = failed ? ODIN_FUNCTION_FAILED : ODIN_STEP_TOO_SMALL; break; }
        /* max_steps accepted steps between two output times, as CVODES' mxstep */
        if (max_steps > 0 && since_out >= max_steps) { code = ODIN_MAX_STEPS; break; }
        t_new = t + h_abs;
        if (t_new > tb) t_new = tb;
        h = t_new - t;
        h_abs = fabs(h);
        failed = dp_step(&r, n, t, h, y, K, ys, y12, y_new);
        const double err = failed ? NAN : dp_error(n, h_abs, K, y, y_new, rtol, atol);
        if (err < 1.0) {     /* false for NaN: a failed evaluation is a rejected step */
          double factor = err == 0.0 ? MAX_FACTOR : fmin(MAX_FACTOR, SAFETY * pow(err, -1.0 / 8.0));
          if (rejected && factor > 1.0) factor = 1.0;
          h_abs *= factor;
          accepted = 1;
        } else {
          double factor = SAFETY * pow(err, -1.0 / 8.0);
          h_abs *= (factor > MIN_FACTOR) ? factor : MIN_FACTOR;   /* NaN: MIN_FACTOR */
          rejected = 1;
          st[ST_REJ]++;
        }
      }
      if (code != ODIN_OK) break;
      st[ST_ACC]++;
      ++since_out;
      if (poll && st[ST_ACC] % POLL_STEPS == 0 && poll()) code = ODIN_INTERRUPTED;
      if (hlog && st[ST_NHLOG] < nhlog) hlog[st[ST_NHLOG]++] = h;
      if (detect_stiff) {
        double num = 0.0, den = 0.0;
        for (int i = 0; i < n; ++i) {
          double a = K[N_STAGES * n + i] - K[(N_STAGES - 1) * n + i], b = y_new[i] - y12[i];
          num += a * a; den += b * b;
        }
        if (den > 0.0 && h_abs > 0.0 && fabs(h) * sqrt(num / den) > STIFF_LIMIT) {
          nonsti = 0;
          st[ST_STIFF]++;
          if (++iasti >= 15) code = ODIN_STIFF;
        } else if (nonsti < 6 && ++nonsti == 6) {   /* counts to 6, no further: no overflow */
          iasti = 0;
        }
      }
      /* outputs in (t, t_new]: those inside from the dense output */
      if (iout < last_out && tout[iout] <= t_new) {
        long inside = 0;
        while (iout + inside < last_out && tout[iout + inside] < t_new) ++inside;
        if (inside && dp_dense_stages(&r, n, t, h, y, K, ys)) {
          code = ODIN_FUNCTION_FAILED;
          break;
        }
        if (inside > DIRECT_MAX) dp_dense_coefficients(n, h, y, y_new, K, F);
        while (iout < last_out && tout[iout] <= t_new) {
          double *xo = xout + (size_t)iout * (size_t)n;
          const double th = (tout[iout] - t) / h;
          if (tout[iout] == t_new) memcpy(xo, y_new, sizeof(double) * (size_t)n);
          else if (inside > DIRECT_MAX) dense(F, y, n, th, xo);
          else dense_direct(n, h, th, y, y_new, K, xo);
          ++iout;
          since_out = 0;
        }
      }
      t = t_new;
      memcpy(y, y_new, sizeof(double) * (size_t)n);
      memcpy(K, K + N_STAGES * n, sizeof(double) * (size_t)n);   /* FSAL */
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

/* a whole run with odin_dop853_run's arguments (odin_adams_run has the same) */
typedef int (*odin_run_fn)(odin_fn, odin_work_fn, int, const odin_int *, int, int, int,
                           const double *, const double *, long, const int *, const double *,
                           double *, double *, double, double, long, int, long *, double *,
                           long, odin_poll_fn);

/* nrun independent runs of ``run`` (same segments and output times; x0s, psegs, xouts,
 * stats and codes hold one block per run), for the Monte Carlo; stops at a Ctrl-C. */
static int batch_of(odin_run_fn run, odin_fn f, odin_work_fn work, int n_in,
                    const odin_int *in_sizes, int t_index, int x_index, int nseg,
                    const double *tseg, const double *psegs, long np_seg,
                    const int *nout_seg, const double *tout, long nout, int nrun,
                    double *x0s, double *xouts, double rtol, double atol, long max_steps,
                    int detect_stiff, long *stats, int *codes, odin_poll_fn poll) {
  const long n = (long)in_sizes[x_index];
  int worst = ODIN_OK;
  for (int k = 0; k < nrun; ++k) {
    codes[k] = run(f, work, n_in, in_sizes, t_index, x_index, nseg, tseg,
                   psegs + (size_t)k * (size_t)nseg * (size_t)np_seg, np_seg, nout_seg, tout,
                   x0s + (size_t)k * (size_t)n, xouts + (size_t)k * (size_t)nout * (size_t)n,
                   rtol, atol, max_steps, detect_stiff, stats + (size_t)k * ST_LEN, NULL, 0,
                   poll);
    if (codes[k] != ODIN_OK) worst = codes[k];
    if (codes[k] == ODIN_INTERRUPTED) break;
  }
  return worst;
}

/* nrun independent runs of odin_dop853_run (batch_of) */
int odin_dop853_batch(odin_fn f, odin_work_fn work, int n_in, const odin_int *in_sizes,
                      int t_index, int x_index, int nseg, const double *tseg,
                      const double *psegs, long np_seg, const int *nout_seg,
                      const double *tout, long nout, int nrun, double *x0s, double *xouts,
                      double rtol, double atol, long max_steps, int detect_stiff, long *stats,
                      int *codes, odin_poll_fn poll) {
  return batch_of(odin_dop853_run, f, work, n_in, in_sizes, t_index, x_index, nseg, tseg,
                  psegs, np_seg, nout_seg, tout, nout, nrun, x0s, xouts, rtol, atol,
                  max_steps, detect_stiff, stats, codes, poll);
}

/* y_j = g(x_j, p_k(j)) at samples j = 0..nsamp-1 of a generated function g: x_j is row j of
 * X (the input x_index), the other inputs come from segment seg[j] of pseg (as in
 * odin_dop853_run); the outputs of g, one after the other, fill row j of out (row_len
 * values). Diagnostics and cost at every output sample, in one C call. */
int odin_eval_samples(odin_fn g, odin_work_fn work, int n_in, const odin_int *in_sizes,
                      int x_index, int n_out, const odin_int *out_sizes, long nsamp,
                      const double *X, const double *pseg, long np_seg, const int *seg,
                      double *out, long row_len) {
  const double **arg;
  double **res, *w;
  odin_int *iw;
  int code = work_alloc(work, n_in, n_out, &arg, &res, &iw, &w);
  if (code == ODIN_FUNCTION_FAILED) return code;
  const long nx = (long)in_sizes[x_index];
  for (long j = 0; j < nsamp && code == ODIN_OK; ++j) {
    const double *p = pseg + (size_t)seg[j] * (size_t)np_seg;
    for (int i = 0; i < n_in; ++i) {
      if (i == x_index) arg[i] = X + (size_t)j * (size_t)nx;
      else { arg[i] = in_sizes[i] ? p : NULL; p += in_sizes[i]; }
    }
    double *o = out + (size_t)j * (size_t)row_len;
    for (int i = 0; i < n_out; ++i) { res[i] = out_sizes[i] ? o : NULL; o += out_sizes[i]; }
    if (g(arg, res, iw, w, 0)) code = ODIN_FUNCTION_FAILED;
  }
  work_free(arg, res, iw, w);
  return code;
}


/* One step of size h from (t, x) with the inputs p, without step control: x becomes the
 * solution of order 8 at t + h, dense_out (n values) the dense output at t + theta h through
 * F (dense), direct_out the same through dense_direct.
 * For the tests of the orders (tests/test_integrator.py). */
int odin_dop853_step(odin_fn f, odin_work_fn work, int n_in, const odin_int *in_sizes,
                     int t_index, int x_index, const double *p, double t, double h, double *x,
                     double theta, double *dense_out, double *direct_out) {
  const int n = (int)in_sizes[x_index];
  rhs_t r;
  double *mem = malloc(sizeof(double) * (size_t)n * (16 + 7 + 4));
  int code = rhs_open(&r, f, work, n_in, in_sizes, t_index, x_index);
  if (code == ODIN_OK && !mem) code = ODIN_NO_MEMORY;
  if (code == ODIN_OK) rhs_inputs(&r, n_in, in_sizes, p);
  if (code == ODIN_OK) {
    double *K = mem, *F = K + 16 * n, *ys = F + 7 * n, *y12 = ys + n, *y_new = y12 + n,
           *y = y_new + n;
    memcpy(y, x, sizeof(double) * (size_t)n);
    if (rhs(&r, t, y, K) || dp_step(&r, n, t, h, y, K, ys, y12, y_new) ||
        dp_dense_stages(&r, n, t, h, y, K, ys)) {
      code = ODIN_FUNCTION_FAILED;
    } else {
      dp_dense_coefficients(n, h, y, y_new, K, F);
      dense(F, y, n, theta, dense_out);
      dense_direct(n, h, theta, y, y_new, K, direct_out);
      memcpy(x, y_new, sizeof(double) * (size_t)n);
    }
  }
  rhs_close(&r); free(mem);
  return code;
}


/* The sampled-data loop of odin.sampled in one C call: at t_k = k Ts the generated step
 * function step(Ts, substeps, meas, xi, ref, pre, cmd_k, p) -> (tau, tau_hat, xi', ref', pre')
 * reads the measurement meas = x_plant[i_meas] and gives the control held on [t_k, t_k + Ts);
 * the plant f(x, tau, p, env) is integrated over the period by odin_dop853_run (one segment,
 * restarted every period). Z ((K + 1) x nz, row 0 given) holds z = (x_plant[6], xi[nxi],
 * ref[6], pre[3]) and, with delay, the control of the previous sample (2), which the plant
 * then receives; TAU (K x 2) the control applied on each period. step_in/out_sizes: the
 * step's input and output sizes; plant_in_sizes those of the plant (x, tau, p, env).
 * done: the periods completed; stats (ST_LEN) the plant integrator's totals.
 * The departures of odin.departures that need no change of the plant's equations (NULL:
 * none): pp the plant's own parameters (model error; else p); err ((K + 1) x 6, in the order
 * x, y, psi, u, v, r) added to the measurement at each sample; limits = (tau_u_max,
 * tau_r_max, rate_u_max Ts, rate_r_max Ts, rate on/off): the control saturated (an infinite
 * limit leaves it unchanged), then with the rate on a = a_prev + sat(tau - a_prev, rate Ts),
 * a_prev carried as the last 2 entries of z (not with delay); TC (K x 2) receives the
 * commanded control, TAU the applied one. */
int odin_sampled_run(odin_fn step, odin_work_fn step_work, const odin_int *step_in_sizes,
                     const odin_int *step_out_sizes, odin_fn plant, odin_work_fn plant_work,
                     const odin_int *plant_in_sizes, long K, double Ts, double substeps,
                     const double *cmd, const double *p, const double *env, const int *i_meas,
                     int delay, double *Z, double *TAU, double rtol, double atol,
                     long max_steps, long *stats, long *done, odin_poll_fn poll,
                     const double *pp, const double *err, const double *limits, double *TC) {
  enum { S_TS, S_SUB, S_MEAS, S_XI, S_REF, S_PRE, S_CMD, S_P, S_NIN };
  enum { O_TAU, O_HAT, O_XI, O_REF, O_PRE, O_NOUT };
  const int nmeas = (int)step_in_sizes[S_MEAS], nxi = (int)step_in_sizes[S_XI];
  const long np = (long)plant_in_sizes[2], nenv = (long)plant_in_sizes[3];
  const int rate = limits && limits[4] != 0.0;
  const long nz = 6 + nxi + 6 + 3 + (delay ? 2 : 0) + (rate ? 2 : 0);
  if (step_in_sizes[S_REF] != 6 || step_in_sizes[S_PRE] != 3 || step_out_sizes[O_TAU] != 2 ||
      step_out_sizes[O_XI] != nxi || plant_in_sizes[0] != 6 || plant_in_sizes[1] != 2 ||
      step_in_sizes[S_P] != np || (delay && limits))
    return ODIN_BAD_INPUT;
  const double **arg;
  double **res, *w;
  odin_int *iw;
  int code = work_alloc(step_work, S_NIN, O_NOUT, &arg, &res, &iw, &w);
  if (code == ODIN_FUNCTION_FAILED) return code;
  double *buf = malloc(sizeof(double) * (size_t)(nmeas + 3 + 2 + 2 + np + nenv + 6));
  long k = 0;
  for (int i = 0; i < ST_LEN; ++i) stats[i] = 0;
  if (!buf) code = ODIN_NO_MEMORY;
  double *meas = buf, *hat = meas + nmeas, *tau = hat + 3, *pseg = tau + 2,
         *xp = pseg + 2 + np + nenv;
  if (code == ODIN_OK) {
    memcpy(pseg + 2, pp ? pp : p, sizeof(double) * (size_t)np);
    memcpy(pseg + 2 + np, env, sizeof(double) * (size_t)nenv);
  }
  const double tseg[2] = {0.0, Ts};
  const int nout0 = 0;
  for (k = 0; k < K && code == ODIN_OK; ++k) {
    const double *z = Z + (size_t)k * (size_t)nz;
    double *z1 = Z + (size_t)(k + 1) * (size_t)nz;
    for (int j = 0; j < nmeas; ++j)
      meas[j] = err ? z[i_meas[j]] + err[6 * k + i_meas[j]] : z[i_meas[j]];
    arg[S_TS] = &Ts; arg[S_SUB] = &substeps; arg[S_MEAS] = meas; arg[S_XI] = z + 6;
    arg[S_REF] = z + 6 + nxi; arg[S_PRE] = z + 12 + nxi; arg[S_CMD] = cmd + 3 * k;
    arg[S_P] = p;
    res[O_TAU] = tau; res[O_HAT] = step_out_sizes[O_HAT] == 3 ? hat : NULL;
    res[O_XI] = z1 + 6; res[O_REF] = z1 + 6 + nxi; res[O_PRE] = z1 + 12 + nxi;
    if (step(arg, res, iw, w, 0) || !all_finite(tau, 2)) { code = ODIN_FUNCTION_FAILED; break; }
    double a[2];
    const double *applied = delay ? z + 15 + nxi : tau;
    if (limits) {        /* as odin.departures.period_function, operation for operation */
      for (int i = 0; i < 2; ++i) {
        const double sat = isinf(limits[i]) ? tau[i] : fmin(fmax(tau[i], -limits[i]), limits[i]);
        if (rate) {
          const double prev = z[nz - 2 + i], d = sat - prev, r = limits[2 + i];
          a[i] = prev + (isinf(r) ? d : fmin(fmax(d, -r), r));
        } else {
          a[i] = sat;
        }
      }
      applied = a;
    }
    if (TC) { TC[2 * k] = tau[0]; TC[2 * k + 1] = tau[1]; }
    pseg[0] = applied[0]; pseg[1] = applied[1];
    TAU[2 * k] = applied[0]; TAU[2 * k + 1] = applied[1];
    memcpy(xp, z, sizeof(double) * 6);
    long st[ST_LEN];
    code = odin_dop853_run(plant, plant_work, 4, plant_in_sizes, -1, 0, 1, tseg, pseg,
                           2 + np + nenv, &nout0, NULL, xp, NULL, rtol, atol, max_steps, 0,
                           st, NULL, 0, NULL);
    for (int i = 0; i < ST_LEN; ++i) stats[i] += st[i];
    if (code != ODIN_OK) break;
    memcpy(z1, xp, sizeof(double) * 6);
    if (delay) { z1[15 + nxi] = tau[0]; z1[16 + nxi] = tau[1]; }
    if (rate) { z1[nz - 2] = a[0]; z1[nz - 1] = a[1]; }
    if (!all_finite(z1, (int)nz)) { code = ODIN_FUNCTION_FAILED; break; }
    if (poll && (k + 1) % 64 == 0 && poll()) { code = ODIN_INTERRUPTED; ++k; break; }
  }
  *done = k;
  work_free(arg, res, iw, w); free(buf);
  return code;
}
