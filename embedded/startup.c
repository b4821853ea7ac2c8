/* Minimal Cortex-M startup for the embedded check (embedded/mps2.ld): a 16-entry vector table,
 * a reset handler that copies .data, zeroes .bss, enables the FPU (CP10, CP11: full access) and
 * calls main, and a fault handler that ends the QEMU run with a failure through semihosting
 * instead of hanging. A firmware's own startup (the vendor's CMSIS one) replaces this file. */
#include <stdint.h>
#include <stdlib.h>

extern uint32_t __data_start__[], __data_end__[], __data_load__[], __bss_start__[],
    __bss_end__[], __stack_top__[];
extern int main(void);
extern void initialise_monitor_handles(void);

void Reset_Handler(void);
void Fault_Handler(void);

__attribute__((section(".vectors"), used))
static void (*const vectors[16])(void) = {
  (void (*)(void))(uintptr_t)__stack_top__,  /* initial stack pointer */
  Reset_Handler,                             /* reset */
  Fault_Handler, Fault_Handler, Fault_Handler, Fault_Handler, Fault_Handler, /* NMI .. usage */
  0, 0, 0, 0,                                /* reserved */
  Fault_Handler, Fault_Handler, 0,           /* SVCall, debug monitor, reserved */
  Fault_Handler, Fault_Handler               /* PendSV, SysTick (neither is used) */
};

void Reset_Handler(void) {
  uint32_t *s = __data_load__, *d = __data_start__;
  volatile uint32_t* cpacr = (volatile uint32_t*)0xE000ED88u;
  while (d < __data_end__) *d++ = *s++;
  for (d = __bss_start__; d < __bss_end__; ++d) *d = 0;
  *cpacr |= 0xFu << 20;                      /* FPU on before any floating-point instruction */
  __asm volatile("dsb\n isb");
  initialise_monitor_handles();
  exit(main());
}

/* SYS_EXIT (0x18) with ADP_Stopped_InternalError: QEMU exits with status 1 */
void Fault_Handler(void) {
  __asm volatile("mov r0, #0x18\n ldr r1, =0x20023\n bkpt 0xab" ::: "r0", "r1", "memory");
  for (;;) {}
}
