/* The embedded check's driver for the guidance step (odin/csrc/guidance.c, compiled on its own
 * and linked), for the host and for a Cortex-M target under QEMU.
 *
 * The guidance step is what firmware (and the controller FMU) runs at every controller sample
 * on the controller's reference state: odin_guidance_switch (the leg from the reference's
 * position) then odin_guidance_step (the tau_ud command and tau_rd of that leg). Each sample k
 * feeds the scripted reference state ref_k of guidance_script.h, with the driver's own leg of
 * the previous sample, and prints "S k 0" and the leg, tau_ud command and tau_rd as the 16
 * hexadecimal digits of their IEEE double (float results widened, exactly). Built with
 * -DODIN_GUIDANCE_FLOAT, the float build (the script's doubles rounded to float once, here).
 * -DGSCRIPT_OFFSET=d shifts the waypoints and the reference positions by (d, d) m (in double,
 * before the rounding to the build's type): the float build's accuracy far from the origin.
 * With -DODIN_TARGET (Cortex-M): each step timed with SysTick and its stack measured by
 * painting, as in drive.c: lines "T k ticks stack_bytes", "C ...", then "END". */
#include "harness.h"

#define ODIN_GUIDANCE_DECLARATIONS_ONLY
#include "guidance.c"
#include "guidance_script.h"

#ifndef GSCRIPT_OFFSET
#define GSCRIPT_OFFSET 0.0
#endif
#define NOUT 3
static double out[GSCRIPT_N][NOUT];


/* one guidance step: the switch, then the law */
static int gstep(const odin_greal* z, int leg, const odin_greal* wp, const odin_greal* tc,
                 const odin_guidance_cfg* c, odin_greal* cmd, odin_greal* trd) {
  leg = odin_guidance_switch(z, leg, wp, GSCRIPT_NWP, c->acceptance_radius);
  odin_guidance_step(z, leg, wp, GSCRIPT_NWP, tc, c, cmd, trd);
  return leg;
}

#ifdef ODIN_TARGET
static uint32_t ticks[GSCRIPT_N], stack[GSCRIPT_N];

__attribute__((noinline)) static int timed_step(int k, const odin_greal* z, int leg,
    const odin_greal* wp, const odin_greal* tc, const odin_guidance_cfg* c, odin_greal* cmd,
    odin_greal* trd) {
  uint32_t *sp, t0, t1;
  HARNESS_PAINT(sp);
  t0 = SYST_CVR;
  leg = gstep(z, leg, wp, tc, c, cmd, trd);
  t1 = SYST_CVR;
  ticks[k] = SYST_ELAPSED(t0, t1);
  HARNESS_STACK_USED(sp, stack[k]);
  return leg;
}

#endif

int main(void) {
  odin_greal wp[2 * GSCRIPT_NWP], tc[GSCRIPT_NWP - 1], z[6], cmd, trd;
  odin_guidance_cfg c;
  int k, i, leg = 0;
  for (i = 0; i < 2 * GSCRIPT_NWP; ++i) wp[i] = (odin_greal)(gscript_wp[i] + GSCRIPT_OFFSET);
  for (i = 0; i < GSCRIPT_NWP - 1; ++i) tc[i] = (odin_greal)gscript_tau_cmd[i];
  c.acceptance_radius = (odin_greal)gscript_cfg[0];
  c.lookahead = (odin_greal)gscript_cfg[1];
  c.tau_rd_max = (odin_greal)gscript_cfg[2];
  c.heading_gain = (odin_greal)gscript_cfg[3];
  c.loiter_tau_rd = (odin_greal)gscript_cfg[4];
  c.period = (odin_greal)gscript_cfg[5];
  c.substeps = GSCRIPT_SUBSTEPS;
#ifdef ODIN_TARGET
  systick_start();
#endif
  for (k = 0; k < GSCRIPT_N; ++k) {
    for (i = 0; i < 6; ++i)
      z[i] = (odin_greal)(gscript_ref[k][i] + (i < 2 ? GSCRIPT_OFFSET : 0.0));
#ifdef ODIN_TARGET
    leg = timed_step(k, z, leg, wp, tc, &c, &cmd, &trd);
#else
    leg = gstep(z, leg, wp, tc, &c, &cmd, &trd);
#endif
    out[k][0] = (double)leg;
    out[k][1] = (double)cmd;
    out[k][2] = (double)trd;
  }
  for (k = 0; k < GSCRIPT_N; ++k) {
    printf("S %d 0", k);
    for (i = 0; i < NOUT; ++i) hex(out[k][i]);
    printf("\n");
  }
#ifdef ODIN_TARGET
  for (k = 0; k < GSCRIPT_N; ++k)
    printf("T %d %lu %lu\n", k, (unsigned long)ticks[k], (unsigned long)stack[k]);
  print_calibration();
#endif
  printf("END\n");
  return 0;
}
