/* What the two embedded drivers (drive.c: the controller step; guidance_drive.c: the guidance
 * step) share: printing a double as the 16 hexadecimal digits of its IEEE bits, and, with
 * -DODIN_TARGET (Cortex-M under QEMU), SysTick timing, stack painting and the calibration line.
 *
 * HARNESS_PAINT(sp) and HARNESS_STACK_USED(sp) are macros, not functions: they must run in
 * the timed function's own frame (sp read there), since a called function's frame lies in the
 * window they paint. */
#ifndef ODIN_EMBEDDED_HARNESS_H
#define ODIN_EMBEDDED_HARNESS_H
#include <stdint.h>
#include <stdio.h>
#include <string.h>

static void hex(double v) {
  uint64_t b;
  memcpy(&b, &v, sizeof b);
  printf(" %08lx%08lx", (unsigned long)(b >> 32), (unsigned long)(b & 0xffffffffu));
}

#ifdef ODIN_TARGET
#define SYST_CSR (*(volatile uint32_t*)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t*)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t*)0xE000E018u)
#define STACK_WINDOW 4096u
#define PAINT 0xA5C3E1F7u
#define SYST_ELAPSED(t0, t1) (((t0) - (t1)) & 0xFFFFFFu)   /* SysTick counts down, 24 bits */

/* read the stack pointer into sp, paint the STACK_WINDOW bytes below it */
#define HARNESS_PAINT(sp)                                                         \
  do {                                                                           \
    uint32_t* w_;                                                                \
    __asm volatile("mov %0, sp" : "=r"(sp));                                     \
    for (w_ = (sp) - STACK_WINDOW / 4; w_ < (sp); ++w_) *w_ = PAINT;             \
  } while (0)

/* the bytes below sp that were overwritten since HARNESS_PAINT(sp) */
#define HARNESS_STACK_USED(sp, used)                                             \
  do {                                                                           \
    uint32_t* w_;                                                                \
    for (w_ = (sp) - STACK_WINDOW / 4; w_ < (sp) && *w_ == PAINT; ++w_) {}       \
    (used) = (uint32_t)((sp) - w_) * 4u;                                         \
  } while (0)

static void systick_start(void) {
  SYST_RVR = 0xFFFFFFu;
  SYST_CVR = 0;
  SYST_CSR = 5u;  /* processor clock, enabled, no interrupt */
}

/* n iterations of two instructions (subs, bne) */
__attribute__((noinline)) static uint32_t loop_ticks(uint32_t n) {
  uint32_t t0 = SYST_CVR, t1;
  __asm volatile("1: subs %0, %0, #1\n bne 1b" : "+r"(n) : : "cc");
  t1 = SYST_CVR;
  return SYST_ELAPSED(t0, t1);
}

__attribute__((noinline)) static uint32_t empty_ticks(void) {
  uint32_t t0 = SYST_CVR, t1 = SYST_CVR;
  return SYST_ELAPSED(t0, t1);
}

/* the line "C iterations instructions_per_iteration loop_ticks empty_ticks" */
static void print_calibration(void) {
  const uint32_t n = 100000u;
  uint32_t e = empty_ticks();
  printf("C %lu 2 %lu %lu\n", (unsigned long)n, (unsigned long)loop_ticks(n), (unsigned long)e);
}
#endif
#endif
