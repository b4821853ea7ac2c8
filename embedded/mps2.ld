/* Minimal linker script for QEMU's MPS2 boards (mps2-an386 Cortex-M4F, mps2-an500 Cortex-M7):
 * code and read-only data in the 4 MB SSRAM at 0x00000000 (where the vector table is read at
 * reset), data, bss, heap and stack in the SSRAM at 0x20000000. On a real part put FLASH and
 * RAM at its own addresses and sizes; nothing else here is board specific. */
ENTRY(Reset_Handler)

MEMORY
{
  FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 1M
  RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 256K
}

STACK_SIZE = 16K;

SECTIONS
{
  .text : {
    KEEP(*(.vectors))
    *(.text*)
    *(.rodata*)
    . = ALIGN(4);
  } > FLASH

  .ARM.exidx : { *(.ARM.exidx*) } > FLASH

  .data : {
    . = ALIGN(4);
    __data_start__ = .;
    *(.data*)
    . = ALIGN(4);
    __data_end__ = .;
  } > RAM AT > FLASH
  __data_load__ = LOADADDR(.data);

  .bss (NOLOAD) : {
    . = ALIGN(4);
    __bss_start__ = .;
    *(.bss*)
    *(COMMON)
    . = ALIGN(4);
    __bss_end__ = .;
  } > RAM

  /* the heap (newlib's printf buffers) from `end` up to the stack */
  . = ALIGN(8);
  end = .;
  __stack_bottom__ = ORIGIN(RAM) + LENGTH(RAM) - STACK_SIZE;
  __stack_top__ = ORIGIN(RAM) + LENGTH(RAM);
  ASSERT(end <= __stack_bottom__, "data, bss and heap overlap the stack")
}
