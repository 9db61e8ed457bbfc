/* Arm semihosting (BKPT 0xAB on M-profile): text to the host's stdout, and exit. */
#ifndef EGD_SEMIHOSTING_H
#define EGD_SEMIHOSTING_H

#include <stdint.h>

static inline uint32_t semihosting_call(uint32_t op, const void *arg) {
  register uint32_t r0 __asm__("r0") = op;
  register const void *r1 __asm__("r1") = arg;
  __asm volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
  return r0;
}

/* SYS_WRITE0: a NUL-terminated string. */
static inline void semihosting_write0(const char *s) { semihosting_call(0x04, s); }

/* SYS_EXIT: ADP_Stopped_ApplicationExit (QEMU exits 0) or RunTimeErrorUnknown (exits 1). */
__attribute__((noreturn)) static inline void semihosting_exit(int ok) {
  semihosting_call(0x18, (const void *)(uintptr_t)(ok ? 0x20026u : 0x20023u));
  for (;;) {
  }
}

#endif
