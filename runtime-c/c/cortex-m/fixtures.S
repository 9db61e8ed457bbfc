/* The golden fixture in flash: the policy (16-byte aligned, as the runtime requires) and the
 * cases file (observations, 8-byte aligned). Paths come from the assembler's -I. */
  .section .rodata.egd_fixtures, "a"
  .balign 16
  .global egd_weights
egd_weights:
  .incbin "golden-small.policy"
  .global egd_weights_end
egd_weights_end:
  .balign 16
  .global egd_cases
egd_cases:
  .incbin "golden-small.cases"
  .global egd_cases_end
egd_cases_end:

  /* No executable stack. */
  .section .note.GNU-stack, "", %progbits
