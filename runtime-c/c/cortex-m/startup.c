/*
 * Start-up of the bare-metal golden image for a Cortex-M4F: vector table, FPU on, .data
 * copied, .bss zeroed, the stack painted (to measure its use), main(), then exit through
 * semihosting so that QEMU ends with the program's status.
 */
#include <stdint.h>

#include "semihosting.h"

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _sstack, _estack;
int main(void);

#define STACK_PAINT 0x5a5aa5a5u

/* Bytes of stack ever used since the last paint: the painted words from the bottom that are
 * still intact. */
uint32_t egd_stack_used(void) {
  const uint32_t *p = &_sstack;
  while (p < &_estack && *p == STACK_PAINT) p++;
  return (uint32_t)((uintptr_t)&_estack - (uintptr_t)p);
}

/* Paints the free stack below the caller's frame again. */
void egd_stack_repaint(void) {
  uint32_t *sp;
  __asm volatile("mov %0, sp" : "=r"(sp));
  for (uint32_t *p = &_sstack; p < sp - 16; p++) *p = STACK_PAINT;
}

__attribute__((noreturn)) void reset_handler(void) {
  /* CPACR: full access to CP10 and CP11 (the FPU) before any floating-point instruction. */
  *(volatile uint32_t *)0xE000ED88u |= 0xFu << 20;
  __asm volatile("dsb\n isb" ::: "memory");
  for (uint32_t *src = &_sidata, *dst = &_sdata; dst < &_edata;) *dst++ = *src++;
  for (uint32_t *dst = &_sbss; dst < &_ebss;) *dst++ = 0;
  egd_stack_repaint();
  int rc = main();
  semihosting_exit(rc == 0);
}

__attribute__((noreturn)) static void fault_handler(void) {
  semihosting_write0("error: processor fault\n");
  semihosting_exit(0);
}

/* Initial stack pointer, reset, NMI, hard fault, memory-management, bus and usage faults. */
__attribute__((section(".vectors"), used)) static const void *const vectors[16] = {
    &_estack, (const void *)reset_handler, (const void *)fault_handler, (const void *)fault_handler,
    (const void *)fault_handler, (const void *)fault_handler, (const void *)fault_handler,
};
