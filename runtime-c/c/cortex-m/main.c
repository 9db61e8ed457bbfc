/*
 * The golden run on a Cortex-M4F: the fixture policy and cases from flash, the runtime's
 * memory in .bss, the same hashes printed over semihosting as the host prints
 * (scripts/c-abi.sh runs it under qemu-system-arm -M mps2-an386 and compares).
 */
#include <stdint.h>

#include "egodrive.h"
#include "golden.h"
#include "semihosting.h"

extern const uint8_t egd_weights[], egd_weights_end[], egd_cases[], egd_cases_end[];
uint32_t egd_stack_used(void);
void egd_stack_repaint(void);

static _Alignas(EGODRIVE_RUNTIME_MEMORY_ALIGN) uint8_t memory[EGODRIVE_RUNTIME_MEMORY_SIZE];

static void out(const char *text) { semihosting_write0(text); }

static uint32_t init_stack;

/* Between init and the steps: what init used, then a fresh paint for the steps. */
static void after_init(void) {
  init_stack = egd_stack_used();
  egd_stack_repaint();
}

int main(void) {
  out("egodrive golden run on Cortex-M4F\n");
  int rc = egd_run_golden(memory, sizeof memory, egd_weights, (size_t)(egd_weights_end - egd_weights), egd_cases,
                          (size_t)(egd_cases_end - egd_cases), out, after_init);
  char buf[24];
  egd_dec(init_stack, buf);
  egd_line(out, "stack bytes used by init: ", buf);
  egd_dec(egd_stack_used(), buf);
  egd_line(out, "stack bytes used by step: ", buf);
  return rc;
}
