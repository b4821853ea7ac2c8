/* The embedded check's driver: the controller step (output feedback, sigma = tanh) on the
 * scripted input of script.h, for the host and for a Cortex-M target under QEMU.
 *
 * Each step k feeds the scripted measurement meas_k and command cmd_k to
 * odin_controller_tanh[_float]_step_of with the controller's own states of the previous step,
 * and prints one line "S k code" and the 20 results (tau, tau_hat, xi, ref, pre next) as the
 * 16 hexadecimal digits of their IEEE double (float results widened, exactly), so a port's
 * outputs can be compared bit for bit. Built with -DODIN_FLOAT, the float build.
 * With -DODIN_TARGET (Cortex-M): each step is timed with SysTick (processor clock; under QEMU
 * -icount its ticks count instructions, calibrated below on a loop of known length), its stack
 * use measured by painting the STACK_WINDOW bytes below the caller's stack pointer and finding
 * the lowest word the step overwrote; lines "T k ticks stack_bytes" and "C iterations
 * instructions_per_iteration loop_ticks empty_ticks", then "END". */
#include "harness.h"

#ifdef ODIN_FLOAT
#include "odin_controller_tanh_float.h"
#define STEP odin_controller_tanh_float_step_of
typedef float lo_t;   /* Ts, pre, cmd, p, tau, tau_hat */
typedef double hi_t;  /* meas, xi, ref: positions, headings and the observer states with them */
#else
#include "odin_controller_tanh.h"
#define STEP odin_controller_tanh_step_of
typedef casadi_real lo_t;
typedef casadi_real hi_t;
#endif
#include "script.h"

#define NOUT 20
static double out[SCRIPT_N][NOUT];
static int codes[SCRIPT_N];


#ifdef ODIN_TARGET
static uint32_t ticks[SCRIPT_N], stack[SCRIPT_N];

/* one step, timed and its stack measured; noinline so its frame is the caller's of STEP */
__attribute__((noinline)) static int timed_step(int k, lo_t Ts, const hi_t* meas,
    const hi_t* xi, const hi_t* ref, const lo_t* pre, const lo_t* cmd, const lo_t* p,
    lo_t* tau, lo_t* tau_hat, hi_t* xi1, hi_t* ref1, lo_t* pre1) {
  uint32_t *sp, t0, t1;
  int code;
  HARNESS_PAINT(sp);
  t0 = SYST_CVR;
  code = STEP(Ts, SCRIPT_SUBSTEPS, meas, xi, ref, pre, cmd, p, tau, tau_hat, xi1, ref1, pre1);
  t1 = SYST_CVR;
  ticks[k] = SYST_ELAPSED(t0, t1);
  HARNESS_STACK_USED(sp, stack[k]);
  return code;
}

#endif

int main(void) {
  hi_t meas[3], xi[6], ref[6], xi1[6], ref1[6];
  lo_t pre[3], cmd[3], p[32], tau[2], tau_hat[3], pre1[3];
  const lo_t Ts = (lo_t)SCRIPT_TS;
  int k, i;
  for (i = 0; i < 32; ++i) p[i] = (lo_t)script_p[i];
  for (i = 0; i < 6; ++i) { xi[i] = (hi_t)script_xi0[i]; ref[i] = (hi_t)script_ref0[i]; }
  for (i = 0; i < 3; ++i) pre[i] = (lo_t)script_pre0[i];
#ifdef ODIN_TARGET
  systick_start();
#endif
  for (k = 0; k < SCRIPT_N; ++k) {
    for (i = 0; i < 3; ++i) { meas[i] = (hi_t)script_meas[k][i]; cmd[i] = (lo_t)script_cmd[k][i]; }
#ifdef ODIN_TARGET
    codes[k] = timed_step(k, Ts, meas, xi, ref, pre, cmd, p, tau, tau_hat, xi1, ref1, pre1);
#else
    codes[k] = STEP(Ts, SCRIPT_SUBSTEPS, meas, xi, ref, pre, cmd, p, tau, tau_hat, xi1, ref1,
                    pre1);
#endif
    if (codes[k] != 0) break;
    for (i = 0; i < 2; ++i) out[k][i] = (double)tau[i];
    for (i = 0; i < 3; ++i) out[k][2 + i] = (double)tau_hat[i];
    for (i = 0; i < 6; ++i) { out[k][5 + i] = (double)xi1[i]; out[k][11 + i] = (double)ref1[i]; }
    for (i = 0; i < 3; ++i) out[k][17 + i] = (double)pre1[i];
    for (i = 0; i < 6; ++i) { xi[i] = xi1[i]; ref[i] = ref1[i]; }
    for (i = 0; i < 3; ++i) pre[i] = pre1[i];
  }
  for (k = 0; k < SCRIPT_N; ++k) {
    printf("S %d %d", k, codes[k]);
    for (i = 0; i < NOUT; ++i) hex(out[k][i]);
    printf("\n");
    if (codes[k] != 0) break;
  }
#ifdef ODIN_TARGET
  for (k = 0; k < SCRIPT_N && codes[k] == 0; ++k)
    printf("T %d %lu %lu\n", k, (unsigned long)ticks[k], (unsigned long)stack[k]);
  print_calibration();
#endif
  printf("END\n");
  return codes[SCRIPT_N - 1] != 0 || codes[0] != 0;
}
