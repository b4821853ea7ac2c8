/* Mission guidance of the reference vehicle of (9): the C twin of odin/mission.py.
 *
 * odin_guidance_step: the guidance law at one sample, beside the controller step: from the
 * reference state (x_d, y_d, psi_d, u_d, v_d, r_d) and the active leg, the held inputs of (9):
 * the tau_ud prefilter command d_l U_leg and tau_rd = T tanh(k_psi wrap(psi_los - psi_d) / T),
 * psi_los = pi_p - beta_d - atan(y_e / Delta) (Fossen's lookahead-based LOS with the crab
 * angle beta_d = atan2(v_d, u_d) compensated); on the loiter (leg = n_wp - 1) the constant
 * loiter tau_rd. odin_guidance_switch advances the leg while the reference is inside the
 * acceptance circle of the leg's end.
 *
 * odin_guidance_run: the whole mission: at t_k = k T_g the switch, the deadline check and the
 * law, then (9) and the prefilter (s + omega)^3 tau_ud = omega^3 tau_ud_cmd over the period by
 * nsub RK4 steps with the inputs held (the sampled controller's own scheme).
 *
 * C99, libm only, no heap: every array is the caller's. Waypoints at most ODIN_GUIDANCE_MAX_WP.
 *
 * Arithmetic: odin_greal, double unless ODIN_GUIDANCE_FLOAT is defined, then float throughout
 * (float libm functions and constants: it compiles with -Wdouble-promotion -Wconversion
 * -Werror, for a single-precision FPU such as the Cortex-M4F's; docs/embedded.md). The double build is the
 * one odin.guidance_c and the controller FMU use; its arithmetic does not depend on the macro.
 * With ODIN_GUIDANCE_DECLARATIONS_ONLY defined, only the types and prototypes (a driver that
 * links this file compiled on its own).
 */
#ifndef ODIN_GUIDANCE_C
#define ODIN_GUIDANCE_C
#include <math.h>

#ifdef ODIN_GUIDANCE_FLOAT
typedef float odin_greal;
#define GF(fn) fn##f /* the float libm function */
#define GK(c) c##f   /* a float constant */
#else
typedef double odin_greal;
#define GF(fn) fn
#define GK(c) c
#endif

#define ODIN_GUIDANCE_MAX_WP 64
#define NZ 9

/* Vehicle and reference-model parameters. */
typedef struct {
    odin_greal m, J, d_l, d_r, omega_ud;
} odin_vehicle;

/* Guidance settings (odin.mission.settings). */
typedef struct {
    odin_greal acceptance_radius; /* R_a, m */
    odin_greal lookahead;         /* Delta, m */
    odin_greal tau_rd_max;        /* T, N m */
    odin_greal heading_gain;      /* k_psi, N m/rad */
    odin_greal loiter_tau_rd;     /* N m, signed */
    odin_greal period;            /* T_g, s */
    int substeps;                 /* RK4 steps per period */
} odin_guidance_cfg;

int odin_guidance_switch(const odin_greal *z, int leg, const odin_greal *wp, int n_wp,
                         odin_greal Ra);
void odin_guidance_step(const odin_greal *z, int leg, const odin_greal *wp, int n_wp,
                        const odin_greal *tau_cmd, const odin_guidance_cfg *c, odin_greal *cmd,
                        odin_greal *tau_rd);
void odin_guidance_period(odin_greal *z, odin_greal c, odin_greal trd, const odin_vehicle *v,
                          odin_greal Tg, int nsub);
int odin_guidance_run(const odin_vehicle *v, const odin_greal *wp, int n_wp,
                      const odin_greal *tau_cmd, const odin_greal *deadline,
                      const odin_guidance_cfg *c, int loiter_steps, const odin_greal *z0,
                      int n_max, odin_greal *Z, int *LEG, odin_greal *CMD, odin_greal *TRD,
                      int *K_REACH, int *out);

#ifndef ODIN_GUIDANCE_DECLARATIONS_ONLY

static const odin_greal PI = GK(3.14159265358979323846);

static odin_greal wrap(odin_greal a)
{
    odin_greal two_pi = GK(2.0) * PI;
    odin_greal b = GF(fmod)(a + PI, two_pi);
    if (b < GK(0.0))
        b += two_pi;
    return b - PI;
}

int odin_guidance_switch(const odin_greal *z, int leg, const odin_greal *wp, int n_wp,
                         odin_greal Ra)
{
    while (leg < n_wp - 1) {
        odin_greal dx = z[0] - wp[2 * (leg + 1)], dy = z[1] - wp[2 * (leg + 1) + 1];
        if (!(GF(sqrt)(dx * dx + dy * dy) <= Ra))   /* a NaN distance is outside */
            break;
        leg++;
    }
    return leg;
}

void odin_guidance_step(const odin_greal *z, int leg, const odin_greal *wp, int n_wp,
                        const odin_greal *tau_cmd, const odin_guidance_cfg *c, odin_greal *cmd,
                        odin_greal *tau_rd)
{
    odin_greal xa, ya, xb, yb, pi_p, y_e, beta, e;
    if (leg >= n_wp - 1) {
        *cmd = tau_cmd[n_wp - 2];
        *tau_rd = c->loiter_tau_rd;
        return;
    }
    xa = wp[2 * leg];
    ya = wp[2 * leg + 1];
    xb = wp[2 * leg + 2];
    yb = wp[2 * leg + 3];
    pi_p = GF(atan2)(yb - ya, xb - xa);
    y_e = -(z[0] - xa) * GF(sin)(pi_p) + (z[1] - ya) * GF(cos)(pi_p);
    beta = z[3] > GK(0.0) ? GF(atan2)(z[4], z[3]) : GK(0.0);
    e = wrap(pi_p - beta - GF(atan)(y_e / c->lookahead) - z[2]);
    *cmd = tau_cmd[leg];
    *tau_rd = c->tau_rd_max * GF(tanh)(c->heading_gain * e / c->tau_rd_max);
}

static void rhs(const odin_greal *z, odin_greal c, odin_greal trd, const odin_vehicle *v,
                odin_greal *f)
{
    odin_greal cs = GF(cos)(z[2]), sn = GF(sin)(z[2]), w = v->omega_ud;
    f[0] = z[3] * cs - z[4] * sn;
    f[1] = z[3] * sn + z[4] * cs;
    f[2] = z[5];
    f[3] = (v->m * z[4] * z[5] - v->d_l * z[3] + z[6]) / v->m;
    f[4] = (-v->m * z[3] * z[5] - v->d_l * z[4]) / v->m;
    f[5] = (-v->d_r * z[5] + trd) / v->J;
    f[6] = z[7];
    f[7] = z[8];
    f[8] = w * w * w * (c - z[6]) - GK(3.0) * w * w * z[7] - GK(3.0) * w * z[8];
}

void odin_guidance_period(odin_greal *z, odin_greal c, odin_greal trd, const odin_vehicle *v,
                          odin_greal Tg, int nsub)
{
    odin_greal h = Tg / (odin_greal)nsub, k1[NZ], k2[NZ], k3[NZ], k4[NZ], y[NZ];
    int s, i;
    for (s = 0; s < nsub; s++) {
        rhs(z, c, trd, v, k1);
        for (i = 0; i < NZ; i++)
            y[i] = z[i] + h / 2 * k1[i];
        rhs(y, c, trd, v, k2);
        for (i = 0; i < NZ; i++)
            y[i] = z[i] + h / 2 * k2[i];
        rhs(y, c, trd, v, k3);
        for (i = 0; i < NZ; i++)
            y[i] = z[i] + h * k3[i];
        rhs(y, c, trd, v, k4);
        for (i = 0; i < NZ; i++)
            z[i] = z[i] + h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
    }
}

/* Returns 0 done (loiter complete), 1 a leg's deadline passed (out[1] = the leg),
 * 2 n_max samples without finishing, 3 bad input. out[0] = samples written.
 * Z: n_max x 9 reference states at t_k; LEG, CMD, TRD: the leg and the held inputs on
 * [t_k, t_k+1); K_REACH[i]: the sample at which waypoint i+1's circle was entered. */
int odin_guidance_run(const odin_vehicle *v, const odin_greal *wp, int n_wp,
                      const odin_greal *tau_cmd, const odin_greal *deadline,
                      const odin_guidance_cfg *c, int loiter_steps, const odin_greal *z0,
                      int n_max, odin_greal *Z, int *LEG, odin_greal *CMD, odin_greal *TRD,
                      int *K_REACH, int *out)
{
    odin_greal z[NZ], t_leg0 = GK(0.0), cmd, trd;
    int k, i, leg = 0, loiter_left = -1, n_legs = n_wp - 1;
    out[0] = 0;
    out[1] = 0;
    if (n_wp < 2 || n_wp > ODIN_GUIDANCE_MAX_WP || c->substeps < 1 || !(c->period > 0))
        return 3;
    for (i = 0; i < NZ; i++)
        z[i] = z0[i];
    for (k = 0; k < n_max; k++) {
        odin_greal t = (odin_greal)k * c->period;
        int was = leg;
        leg = odin_guidance_switch(z, leg, wp, n_wp, c->acceptance_radius);
        for (i = was; i < leg; i++)
            K_REACH[i] = k;
        if (leg > was) {
            t_leg0 = t;
            if (leg == n_legs)
                loiter_left = loiter_steps;
        }
        if (leg < n_legs && t - t_leg0 > deadline[leg]) {
            out[1] = leg;
            return 1;
        }
        if (loiter_left == 0) {
            for (i = 0; i < NZ; i++)
                Z[NZ * k + i] = z[i];
            out[0] = k + 1;
            out[1] = leg;
            return 0;
        }
        if (loiter_left > 0)
            loiter_left--;
        odin_guidance_step(z, leg, wp, n_wp, tau_cmd, c, &cmd, &trd);
        for (i = 0; i < NZ; i++)
            Z[NZ * k + i] = z[i];
        LEG[k] = leg;
        CMD[k] = cmd;
        TRD[k] = trd;
        out[0] = k + 1;
        odin_guidance_period(z, cmd, trd, v, c->period, c->substeps);
    }
    out[1] = leg;
    return 2;
}
#endif /* ODIN_GUIDANCE_DECLARATIONS_ONLY */
#endif /* ODIN_GUIDANCE_C */
