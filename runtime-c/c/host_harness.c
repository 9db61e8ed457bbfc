/*
 * Host harness of the C interface (gcc, linked with libegodrive_runtime_c.a):
 *
 *   host_harness golden WEIGHTS CASES   prints the golden command hashes (scripts/c-abi.sh
 *                                       compares them with runtime-c/tests/fixtures/golden-small.hashes)
 *   host_harness bad-input WEIGHTS      every bad argument gets its status, never undefined
 *                                       behaviour (run under -fsanitize=address,undefined)
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "egodrive.h"
#include "golden.h"

/* Runtime memory as the header asks: size and alignment from its constants. */
static _Alignas(EGODRIVE_RUNTIME_MEMORY_ALIGN) uint8_t memory[EGODRIVE_RUNTIME_MEMORY_SIZE + 16];

static void out(const char *text) { fputs(text, stdout); }

/* The whole file, in a buffer aligned to 16 bytes (as weights must be). */
static uint8_t *read_file(const char *path, size_t *len) {
  FILE *f = fopen(path, "rb");
  if (!f) return NULL;
  fseek(f, 0, SEEK_END);
  long n = ftell(f);
  fseek(f, 0, SEEK_SET);
  size_t padded = ((size_t)n + 15) / 16 * 16 + 16;
  uint8_t *buf = aligned_alloc(16, padded);
  if (buf && fread(buf, 1, (size_t)n, f) != (size_t)n) {
    free(buf);
    buf = NULL;
  }
  fclose(f);
  *len = (size_t)n;
  return buf;
}

static int checks, failures;

static void expect(int ok, const char *what) {
  checks++;
  if (!ok) {
    failures++;
    printf("FAILED: %s\n", what);
  } else {
    printf("ok: %s\n", what);
  }
}

static void expect_status(EgodriveStatus got, EgodriveStatus want, const char *what) {
  checks++;
  if (got != want) {
    failures++;
    printf("FAILED: %s: status %d (%s), expected %d (%s)\n", what, (int)got, egodrive_status_message(got), (int)want,
           egodrive_status_message(want));
  } else {
    printf("ok: %s: %s\n", what, egodrive_status_message(got));
  }
}

/* A valid observation: road-coloured image, 10 m/s, at time 1 s, on the centre line of a
 * straight 3.5 m lane (the lane model of Rust's Observation::new). */
static void road_observation(EgodriveObservation *o) {
  memset(o, 0, sizeof *o);
  o->header.version = egodrive_message_version();
  o->header.sequence = 1;
  o->header.timestamp_ns = 1000000000ull;
  o->header.height = EGODRIVE_IMAGE_HEIGHT;
  o->header.width = EGODRIVE_IMAGE_WIDTH;
  o->header.channels = 3;
  o->ego.speed = 10.0f;
  o->ego.timestamp_ns = 1000000000ull;
  o->lane.width = 3.5f;
  o->lane.valid = 1;
  for (size_t i = 0; i < EGODRIVE_IMAGE_LEN; i += 3) {
    o->image.pixels[i] = 128;
    o->image.pixels[i + 1] = 64;
    o->image.pixels[i + 2] = 128;
  }
}

static int bad_input(const uint8_t *weights, size_t weights_len) {
  static EgodriveObservation obs;
  static EgodriveCommand cmd;
  static uint8_t copy[1 << 20];
  EgodriveOutcome outcome;
  char msg[256];
  road_observation(&obs);

  expect(egodrive_runtime_memory_size() <= EGODRIVE_RUNTIME_MEMORY_SIZE, "memory_size() within the header's constant");
  expect(egodrive_runtime_memory_align() <= EGODRIVE_RUNTIME_MEMORY_ALIGN, "memory_align() within the header's constant");
  expect(egodrive_abi_version() == EGODRIVE_ABI_VERSION, "abi version of library and header agree");
  expect(egodrive_payload_layout_fingerprint() == EGODRIVE_PAYLOAD_LAYOUT_FINGERPRINT, "library fingerprint = header's");
  expect(egodrive_c_layout_fingerprint() == EGODRIVE_PAYLOAD_LAYOUT_FINGERPRINT, "this compiler's layout = header's");

  /* Memory. */
  expect_status(egodrive_runtime_init(NULL, sizeof memory, weights, weights_len, NULL), EGODRIVE_STATUS_NULL_POINTER,
                "init, null memory");
  expect_status(egodrive_runtime_init(memory + 1, sizeof memory - 1, weights, weights_len, NULL),
                EGODRIVE_STATUS_MISALIGNED, "init, misaligned memory");
  expect_status(egodrive_runtime_init(memory, egodrive_runtime_memory_size() - 1, weights, weights_len, NULL),
                EGODRIVE_STATUS_MEMORY_TOO_SMALL, "init, memory one byte too small");

  /* Used before init: zeroed memory, and memory full of garbage. */
  memset(memory, 0, sizeof memory);
  expect_status(egodrive_runtime_step(memory, &obs, NULL, 1000000000ull, &cmd, &outcome),
                EGODRIVE_STATUS_NOT_INITIALIZED, "step on zeroed memory");
  memset(memory, 0xa5, sizeof memory);
  expect_status(egodrive_runtime_step(memory, &obs, NULL, 1000000000ull, &cmd, &outcome),
                EGODRIVE_STATUS_NOT_INITIALIZED, "step on garbage memory");
  uint32_t id = 0;
  expect_status(egodrive_runtime_policy_id(memory, &id), EGODRIVE_STATUS_NOT_INITIALIZED, "policy_id before init");
  egodrive_runtime_error_message(memory, msg, sizeof msg);
  expect(strcmp(msg, "not initialized") == 0, "error message before init says so");

  /* Weights. */
  expect_status(egodrive_runtime_init(memory, sizeof memory, NULL, weights_len, NULL), EGODRIVE_STATUS_NULL_POINTER,
                "init, null weights");
  expect_status(egodrive_runtime_init(memory, sizeof memory, weights, 10, NULL), EGODRIVE_STATUS_WEIGHTS_TRUNCATED,
                "init, weight file of 10 bytes");
  size_t need = egodrive_runtime_error_message(memory, msg, sizeof msg);
  expect(need > 0 && strstr(msg, "truncated") != NULL, "error message names the truncation");
  char tiny[8];
  size_t full = egodrive_runtime_error_message(memory, tiny, sizeof tiny);
  expect(full == need && strlen(tiny) == sizeof tiny - 1, "error message truncates to the buffer, NUL-terminated");
  expect_status(egodrive_runtime_step(memory, &obs, NULL, 1000000000ull, &cmd, &outcome),
                EGODRIVE_STATUS_NOT_INITIALIZED, "step after a failed init");
  expect_status(egodrive_runtime_init(memory, sizeof memory, weights, weights_len - 1, NULL),
                EGODRIVE_STATUS_WEIGHTS_TRUNCATED, "init, weight file one byte short");
  memcpy(copy, weights, weights_len);
  copy[weights_len / 2] ^= 0x40;
  expect_status(egodrive_runtime_init(memory, sizeof memory, copy, weights_len, NULL), EGODRIVE_STATUS_WEIGHTS_CRC_MISMATCH,
                "init, one bit flipped");
  memcpy(copy + 1, weights, weights_len);
  expect_status(egodrive_runtime_init(memory, sizeof memory, copy + 1, weights_len, NULL),
                EGODRIVE_STATUS_WEIGHTS_MISALIGNED, "init, weights not 16-byte aligned");
  memcpy(copy, weights, weights_len);
  memcpy(copy, "NOTEGODR", 8);
  expect_status(egodrive_runtime_init(memory, sizeof memory, copy, weights_len, NULL), EGODRIVE_STATUS_WEIGHTS_BAD_MAGIC,
                "init, not a weight file");

  /* Config. */
  EgodriveRuntimeConfig config;
  expect_status(egodrive_runtime_config_default(NULL), EGODRIVE_STATUS_NULL_POINTER, "config_default, null");
  expect_status(egodrive_runtime_config_default(&config), EGODRIVE_STATUS_OK, "config_default");
  config.limits.max_jerk = NAN;
  expect_status(egodrive_runtime_init(memory, sizeof memory, weights, weights_len, &config),
                EGODRIVE_STATUS_SAFETY_LIMITS, "init, NaN jerk limit");
  egodrive_runtime_config_default(&config);
  config.trajectory.knot_dt = 0.0f;
  expect_status(egodrive_runtime_init(memory, sizeof memory, weights, weights_len, &config),
                EGODRIVE_STATUS_TRAJECTORY_CONFIG, "init, zero knot spacing");
  egodrive_runtime_config_default(&config);
  expect(config.trajectory.lateral_frame == EgodriveLateralFrame_LANE, "the default config's frame is the lane's");
  config.trajectory.lateral_frame = 7;
  expect_status(egodrive_runtime_init(memory, sizeof memory, weights, weights_len, &config),
                EGODRIVE_STATUS_TRAJECTORY_CONFIG, "init, lateral frame 7");
  egodrive_runtime_config_default(&config);
  config.camera.hfov = 4.0f;
  expect_status(egodrive_runtime_init(memory, sizeof memory, weights, weights_len, &config), EGODRIVE_STATUS_CAMERA,
                "init, field of view above pi");
  uint8_t config_bytes[sizeof config + 1];
  expect_status(egodrive_runtime_init(memory, sizeof memory, weights, weights_len,
                                      (const EgodriveRuntimeConfig *)(void *)(config_bytes + 1)),
                EGODRIVE_STATUS_MISALIGNED, "init, misaligned config");

  /* A runtime that loaded; then bad step arguments. */
  egodrive_runtime_config_default(&config);
  expect_status(egodrive_runtime_init(memory, sizeof memory, weights, weights_len, &config), EGODRIVE_STATUS_OK,
                "init with the default config");
  egodrive_runtime_error_message(memory, msg, sizeof msg);
  expect(strcmp(msg, "ready") == 0, "error message of a loaded runtime: ready");
  expect_status(egodrive_runtime_policy_id(memory, &id), EGODRIVE_STATUS_OK, "policy_id");
  expect_status(egodrive_runtime_step(memory, NULL, NULL, 1000000000ull, &cmd, &outcome), EGODRIVE_STATUS_NULL_POINTER,
                "step, null observation");
  expect_status(egodrive_runtime_step(memory, &obs, NULL, 1000000000ull, NULL, &outcome), EGODRIVE_STATUS_NULL_POINTER,
                "step, null command");
  expect_status(egodrive_runtime_step(NULL, &obs, NULL, 1000000000ull, &cmd, &outcome), EGODRIVE_STATUS_NULL_POINTER,
                "step, null memory");
  static _Alignas(16) uint8_t obs_bytes[sizeof(EgodriveObservation) + 8];
  memcpy(obs_bytes + 4, &obs, sizeof obs);
  expect_status(egodrive_runtime_step(memory, (const EgodriveObservation *)(void *)(obs_bytes + 4), NULL, 1000000000ull,
                                      &cmd, &outcome),
                EGODRIVE_STATUS_MISALIGNED, "step, misaligned observation");
  float noise[EGODRIVE_ACTION_DIM + 1] = {0};
  expect_status(egodrive_runtime_step(memory, &obs, (const float *)(void *)((uint8_t *)noise + 2), 1000000000ull, &cmd,
                                      &outcome),
                EGODRIVE_STATUS_MISALIGNED, "step, misaligned noise");
  expect_status(egodrive_runtime_step(memory, &obs, noise, 1000000000ull, &cmd, NULL), EGODRIVE_STATUS_OK,
                "step, sampled, no outcome wanted");
  expect(cmd.header.policy_id == id, "the command carries the policy id");

  /* Bad observation content: a status of ok and the minimum-risk manoeuvre, as in Rust. */
  obs.header.version = 99;
  expect_status(egodrive_runtime_step(memory, &obs, NULL, 1000000000ull, &cmd, &outcome), EGODRIVE_STATUS_OK,
                "step, wrong message version");
  expect(outcome == EGODRIVE_OUTCOME_MINIMUM_RISK && (cmd.safety.flags & EGODRIVE_SAFETY_RULE_INPUT_INVALID),
         "wrong version: minimum-risk manoeuvre, input-invalid flag");
  road_observation(&obs);
  expect_status(egodrive_runtime_step(memory, &obs, NULL, 9000000000ull, &cmd, &outcome), EGODRIVE_STATUS_OK,
                "step, observation 8 s old");
  expect(outcome == EGODRIVE_OUTCOME_MINIMUM_RISK && (cmd.safety.flags & EGODRIVE_SAFETY_RULE_INPUT_STALE),
         "stale observation: minimum-risk manoeuvre, stale flag");
  obs.ego.speed = NAN;
  expect_status(egodrive_runtime_step(memory, &obs, NULL, 1000000000ull, &cmd, &outcome), EGODRIVE_STATUS_OK,
                "step, NaN speed");
  expect(outcome == EGODRIVE_OUTCOME_MINIMUM_RISK, "NaN speed: minimum-risk manoeuvre");
  road_observation(&obs);
  obs.lane.valid = 0;
  expect_status(egodrive_runtime_step(memory, &obs, NULL, 1000000000ull, &cmd, &outcome), EGODRIVE_STATUS_OK,
                "step, no lane seen (lane.valid = 0)");
  expect(outcome == EGODRIVE_OUTCOME_MINIMUM_RISK && (cmd.safety.flags & EGODRIVE_SAFETY_RULE_INPUT_INVALID),
         "no lane in the lane frame: minimum-risk manoeuvre, input-invalid flag");
  road_observation(&obs);
  obs.lane.width = NAN;
  expect_status(egodrive_runtime_step(memory, &obs, NULL, 1000000000ull, &cmd, &outcome), EGODRIVE_STATUS_OK,
                "step, NaN lane width");
  expect(outcome == EGODRIVE_OUTCOME_MINIMUM_RISK && (cmd.safety.flags & EGODRIVE_SAFETY_RULE_INPUT_INVALID),
         "NaN lane width: minimum-risk manoeuvre, input-invalid flag");

  /* The ego frame does not read the lane model: no lane seen is not invalid input there. */
  egodrive_runtime_config_default(&config);
  config.trajectory.lateral_frame = EgodriveLateralFrame_EGO;
  config.trajectory.lateral_range = 12.0f;
  expect_status(egodrive_runtime_init(memory, sizeof memory, weights, weights_len, &config), EGODRIVE_STATUS_OK,
                "init in the ego frame");
  road_observation(&obs);
  obs.lane.valid = 0;
  expect_status(egodrive_runtime_step(memory, &obs, NULL, 1000000000ull, &cmd, &outcome), EGODRIVE_STATUS_OK,
                "step in the ego frame, no lane seen");
  expect(!(cmd.safety.flags & EGODRIVE_SAFETY_RULE_INPUT_INVALID), "ego frame, no lane seen: input not invalid");

  /* Messages. */
  int all_named = 1;
  for (int code = 0; code <= 40; code++) {
    const char *m = egodrive_status_message(code);
    all_named &= m != NULL && m[0] != 0;
  }
  expect(all_named, "every code has a message");
  expect(strcmp(egodrive_status_message(-7), "unknown status code") == 0, "an unknown code has one too");

  printf("bad-input checks: %d of %d passed\n", checks - failures, checks);
  return failures != 0;
}

int main(int argc, char **argv) {
  if (argc < 3) {
    fprintf(stderr, "usage: %s golden WEIGHTS CASES | bad-input WEIGHTS\n", argv[0]);
    return 2;
  }
  size_t weights_len;
  uint8_t *weights = read_file(argv[2], &weights_len);
  if (!weights) {
    fprintf(stderr, "cannot read %s\n", argv[2]);
    return 2;
  }
  int rc;
  if (strcmp(argv[1], "golden") == 0 && argc == 4) {
    size_t cases_len;
    uint8_t *cases = read_file(argv[3], &cases_len);
    if (!cases) {
      fprintf(stderr, "cannot read %s\n", argv[3]);
      return 2;
    }
    rc = egd_run_golden(memory, sizeof memory, weights, weights_len, cases, cases_len, out, NULL);
    free(cases);
  } else if (strcmp(argv[1], "bad-input") == 0) {
    rc = bad_input(weights, weights_len);
  } else {
    fprintf(stderr, "unknown mode %s\n", argv[1]);
    rc = 2;
  }
  free(weights);
  return rc;
}
