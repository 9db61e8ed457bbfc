/*
 * The golden run through the C interface, shared by the host harness and the Cortex-M
 * image: load the fixture policy, step each case of golden-small.cases, print one
 * "hash 0x…" line per command (FNV-1a over the same fields, in the same order, as
 * runtime/tests/support/mod.rs's command_hash). No libc: output goes through `out`.
 */
#ifndef EGODRIVE_GOLDEN_H
#define EGODRIVE_GOLDEN_H

#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "egodrive.h"
#include "layout_check.h"

typedef void (*egd_out_fn)(const char *text);

/* One case of golden-small.cases (runtime-c/tests/golden_cases.rs writes it). */
typedef struct {
  EgodriveObservation observation;
  uint64_t now_ns;
  uint32_t sampled;
  float noise[EGODRIVE_ACTION_DIM];
  uint32_t reserved;
} egd_case;
_Static_assert(sizeof(egd_case) == 21312, "a case: 21,312 bytes, as the writer lays it");

static uint64_t egd_eat(uint64_t h, const void *bytes, size_t n) {
  const uint8_t *b = (const uint8_t *)bytes;
  for (size_t i = 0; i < n; i++) {
    h ^= b[i];
    h *= 0x100000001b3ull;
  }
  return h;
}

/* The command hash of the Rust golden test (floats by their bits, little-endian). */
static uint64_t egd_command_hash(const EgodriveCommand *c) {
  uint64_t h = 0xcbf29ce484222325ull;
  for (int p = 0; p < EGODRIVE_TRAJECTORY_POINTS; p++) {
    h = egd_eat(h, &c->trajectory.points[p], sizeof(EgodriveTrajectoryPoint)); /* 10 floats in order */
  }
  h = egd_eat(h, c->policy.raw_action, sizeof c->policy.raw_action);
  h = egd_eat(h, c->policy.mean, sizeof c->policy.mean);
  h = egd_eat(h, c->policy.log_std, sizeof c->policy.log_std);
  h = egd_eat(h, c->policy.log_prob, sizeof c->policy.log_prob);
  h = egd_eat(h, &c->policy.value, sizeof c->policy.value);
  h = egd_eat(h, &c->safety.flags, sizeof c->safety.flags);
  h = egd_eat(h, &c->safety.clamped_values, sizeof c->safety.clamped_values);
  h = egd_eat(h, &c->safety.blend, sizeof c->safety.blend);
  h = egd_eat(h, &c->safety.stop_distance, sizeof c->safety.stop_distance);
  h = egd_eat(h, &c->header.policy_id, sizeof c->header.policy_id);
  return h;
}

/* "0x" and 16 hex digits of v, NUL-terminated, into buf[19]. */
static void egd_hex64(uint64_t v, char *buf) {
  static const char digits[] = "0123456789abcdef";
  buf[0] = '0';
  buf[1] = 'x';
  for (int i = 0; i < 16; i++) buf[2 + i] = digits[(v >> (60 - 4 * i)) & 0xf];
  buf[18] = 0;
}

/* Decimal of v into buf[21]. */
static void egd_dec(uint64_t v, char *buf) {
  char tmp[21];
  int n = 0;
  do {
    tmp[n++] = (char)('0' + v % 10);
    v /= 10;
  } while (v && n < 20);
  for (int i = 0; i < n; i++) buf[i] = tmp[n - 1 - i];
  buf[n] = 0;
}

static void egd_line(egd_out_fn out, const char *label, const char *value) {
  out(label);
  out(value);
  out("\n");
}

/*
 * Runs the golden cases in `cases` (the file's bytes, 8-byte aligned) with the policy
 * `weights` (16-byte aligned) in `memory`. Prints the hashes; returns 0, or 1 after an
 * "error ..." line. `after_init` (may be NULL) runs between init and the first step.
 */
static int egd_run_golden(void *memory, size_t memory_len, const uint8_t *weights, size_t weights_len,
                          const uint8_t *cases, size_t cases_len, egd_out_fn out, void (*after_init)(void)) {
  char buf[24];
  if (egodrive_abi_version() != EGODRIVE_ABI_VERSION) {
    egd_line(out, "error: ", "the library's ABI version differs from the header's");
    return 1;
  }
  if (egodrive_payload_layout_fingerprint() != EGODRIVE_PAYLOAD_LAYOUT_FINGERPRINT ||
      egodrive_c_layout_fingerprint() != EGODRIVE_PAYLOAD_LAYOUT_FINGERPRINT) {
    egd_hex64(egodrive_c_layout_fingerprint(), buf);
    egd_line(out, "error: payload layout fingerprint differs; this compiler's: ", buf);
    return 1;
  }
  if (cases_len < 16 || memcmp(cases, "EGDCASE1", 8) != 0) {
    egd_line(out, "error: ", "not a golden cases file");
    return 1;
  }
  uint32_t count;
  memcpy(&count, cases + 8, 4);
  if (cases_len != 16 + (size_t)count * sizeof(egd_case)) {
    egd_line(out, "error: ", "cases file length does not match its count");
    return 1;
  }
  EgodriveStatus s = egodrive_runtime_init(memory, memory_len, weights, weights_len, NULL);
  if (s != EGODRIVE_STATUS_OK) {
    egd_line(out, "error: init: ", egodrive_status_message(s));
    return 1;
  }
  if (after_init) after_init();
  const egd_case *c = (const egd_case *)(const void *)(cases + 16);
  for (uint32_t i = 0; i < count; i++) {
    EgodriveCommand cmd;
    EgodriveOutcome outcome;
    s = egodrive_runtime_step(memory, &c[i].observation, c[i].sampled ? c[i].noise : NULL, c[i].now_ns, &cmd,
                              &outcome);
    if (s != EGODRIVE_STATUS_OK) {
      egd_line(out, "error: step: ", egodrive_status_message(s));
      return 1;
    }
    egd_hex64(egd_command_hash(&cmd), buf);
    egd_line(out, "hash ", buf);
  }
  egd_dec(egodrive_runtime_memory_size(), buf);
  egd_line(out, "runtime memory bytes: ", buf);
  return 0;
}

#endif /* EGODRIVE_GOLDEN_H */
