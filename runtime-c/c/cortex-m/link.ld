/*
 * Memory map of the Arm MPS2 board with the AN386 image (Cortex-M4F), as QEMU's
 * mps2-an386 models it: 4 MiB of code memory (our "flash") at 0, 4 MiB of SRAM at
 * 0x20000000. The stack sits at the top of the SRAM; startup.c paints it to measure use.
 */
MEMORY
{
  FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}

ENTRY(reset_handler)
STACK_SIZE = 512K;

SECTIONS
{
  .vectors : { KEEP(*(.vectors)) } > FLASH
  .text : { *(.text .text.*) } > FLASH
  .rodata : { . = ALIGN(16); *(.rodata .rodata.*) . = ALIGN(16); } > FLASH
  .ARM.exidx : { *(.ARM.exidx .ARM.exidx.* .gnu.linkonce.armexidx.*) } > FLASH
  _sidata = LOADADDR(.data);
  .data : { . = ALIGN(16); _sdata = .; *(.data .data.*) . = ALIGN(16); _edata = .; } > RAM AT > FLASH
  .bss (NOLOAD) : { . = ALIGN(16); _sbss = .; *(.bss .bss.* COMMON) . = ALIGN(16); _ebss = .; } > RAM
  .stack (NOLOAD) : { . = ALIGN(16); _sstack = .; . = . + STACK_SIZE; _estack = .; } > RAM
  /DISCARD/ : { *(.ARM.attributes.*) }
}
