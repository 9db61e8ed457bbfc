/*
 * The header's layout test: every size and offset of the payloads pinned by
 * _Static_assert (the figures of shared/src/messages.rs and ipc/src/payload.rs), and the
 * layout fingerprint recomputed from what this C compiler lays out, to compare with the
 * header's constant and the library's function (runtime-c/src/layout.rs lists the same words).
 */
#ifndef EGODRIVE_LAYOUT_CHECK_H
#define EGODRIVE_LAYOUT_CHECK_H

#include <stddef.h>
#include <stdint.h>

#include "egodrive.h"

_Static_assert(sizeof(EgodriveObservationHeader) == 32, "observation header: 32 bytes");
_Static_assert(offsetof(EgodriveObservationHeader, sequence) == 8, "header.sequence at 8");
_Static_assert(offsetof(EgodriveObservationHeader, timestamp_ns) == 16, "header.timestamp_ns at 16");
_Static_assert(offsetof(EgodriveObservationHeader, height) == 24, "header.height at 24");
_Static_assert(offsetof(EgodriveObservationHeader, reserved) == 30, "header.reserved at 30");
_Static_assert(sizeof(EgodriveEgoState) == 24, "ego state: 24 bytes");
_Static_assert(offsetof(EgodriveEgoState, timestamp_ns) == 16, "ego.timestamp_ns at 16");
_Static_assert(sizeof(EgodriveLaneModel) == 24, "lane model: 5 floats, 4 bytes");
_Static_assert(_Alignof(EgodriveLaneModel) == 4, "lane model: 4-byte aligned");
_Static_assert(offsetof(EgodriveLaneModel, width) == 16, "lane.width at 16");
_Static_assert(offsetof(EgodriveLaneModel, lanes_left) == 20, "lane.lanes_left at 20");
_Static_assert(offsetof(EgodriveLaneModel, valid) == 22, "lane.valid at 22");
_Static_assert(offsetof(EgodriveLaneModel, reserved) == 23, "lane.reserved at 23");
_Static_assert(sizeof(EgodriveSegmentationImage) == 84 * 84 * 3, "image: 21,168 bytes");
_Static_assert(sizeof(EgodriveObservation) == 21248, "observation: 21,248 bytes");
_Static_assert(_Alignof(EgodriveObservation) == 8, "observation: 8-byte aligned");
_Static_assert(offsetof(EgodriveObservation, ego) == 32, "observation.ego at 32");
_Static_assert(offsetof(EgodriveObservation, lane) == 56, "observation.lane at 56");
_Static_assert(offsetof(EgodriveObservation, image) == 80, "observation.image at 80");
_Static_assert(sizeof(EgodriveTrajectoryPoint) == 40, "trajectory point: 10 floats");
_Static_assert(sizeof(EgodriveTrajectory) == 23 * 40, "trajectory: 23 points");
_Static_assert(sizeof(EgodriveSafetyReport) == 16, "safety report: 16 bytes");
_Static_assert(offsetof(EgodriveSafetyReport, clamped_values) == 4, "safety.clamped_values at 4");
_Static_assert(offsetof(EgodriveSafetyReport, blend) == 8, "safety.blend at 8");
_Static_assert(sizeof(EgodrivePolicyOutput) == 49 * 4, "policy output: 49 floats");
_Static_assert(sizeof(EgodriveCommandHeader) == 32, "command header: 32 bytes");
_Static_assert(sizeof(EgodriveCommand) == 1168, "command: 1,168 bytes");
_Static_assert(_Alignof(EgodriveCommand) == 8, "command: 8-byte aligned");
_Static_assert(offsetof(EgodriveCommand, trajectory) == 32, "command.trajectory at 32");
_Static_assert(offsetof(EgodriveCommand, safety) == 952, "command.safety at 952");
_Static_assert(offsetof(EgodriveCommand, policy) == 968, "command.policy at 968");
_Static_assert(sizeof(EgodriveTrajectoryConfig) == 4 * 4, "trajectory config: 3 floats, the frame");
_Static_assert(offsetof(EgodriveTrajectoryConfig, lateral_frame) == 12, "trajectory.lateral_frame at 12");
_Static_assert(sizeof(EgodriveLateralFrame) == 4, "lateral frame: a u32");
_Static_assert(sizeof(EgodriveSafetyLimits) == 16 * 4, "safety limits: 16 floats");
_Static_assert(sizeof(EgodriveCameraModel) == 4 * 4, "camera model: 4 floats");
_Static_assert(sizeof(EgodriveRuntimeConfig) == 24 * 4, "runtime config: 24 words");
_Static_assert(offsetof(EgodriveRuntimeConfig, limits) == 16, "config.limits at 16");
_Static_assert(EGODRIVE_RUNTIME_MEMORY_SIZE % EGODRIVE_RUNTIME_MEMORY_ALIGN == 0, "memory size: whole alignments");

static uint32_t egodrive_fnv_word(uint32_t h, size_t word) {
  for (int k = 0; k < 4; k++) {
    h ^= (uint32_t)((word >> (8 * k)) & 0xff);
    h *= 0x01000193u;
  }
  return h;
}

#define EGD_TYPE(h, T) h = egodrive_fnv_word(egodrive_fnv_word(h, sizeof(T)), _Alignof(T))
#define EGD_FIELD(h, T, f) h = egodrive_fnv_word(h, offsetof(T, f))

/* The fingerprint of this compiler's layout, word for word as runtime-c/src/layout.rs. */
static uint32_t egodrive_c_layout_fingerprint(void) {
  uint32_t h = 0x811c9dc5u;
  h = egodrive_fnv_word(h, 2); /* MESSAGE_VERSION */
  EGD_TYPE(h, EgodriveObservationHeader);
  EGD_FIELD(h, EgodriveObservationHeader, version); EGD_FIELD(h, EgodriveObservationHeader, agent);
  EGD_FIELD(h, EgodriveObservationHeader, sequence); EGD_FIELD(h, EgodriveObservationHeader, timestamp_ns);
  EGD_FIELD(h, EgodriveObservationHeader, height); EGD_FIELD(h, EgodriveObservationHeader, width);
  EGD_FIELD(h, EgodriveObservationHeader, channels); EGD_FIELD(h, EgodriveObservationHeader, reserved);
  EGD_TYPE(h, EgodriveEgoState);
  EGD_FIELD(h, EgodriveEgoState, speed); EGD_FIELD(h, EgodriveEgoState, accel); EGD_FIELD(h, EgodriveEgoState, yaw_rate);
  EGD_FIELD(h, EgodriveEgoState, steering); EGD_FIELD(h, EgodriveEgoState, timestamp_ns);
  EGD_TYPE(h, EgodriveLaneModel);
  EGD_FIELD(h, EgodriveLaneModel, center_offset); EGD_FIELD(h, EgodriveLaneModel, heading);
  EGD_FIELD(h, EgodriveLaneModel, curvature); EGD_FIELD(h, EgodriveLaneModel, curvature_rate);
  EGD_FIELD(h, EgodriveLaneModel, width); EGD_FIELD(h, EgodriveLaneModel, lanes_left);
  EGD_FIELD(h, EgodriveLaneModel, lanes_right); EGD_FIELD(h, EgodriveLaneModel, valid);
  EGD_FIELD(h, EgodriveLaneModel, reserved);
  EGD_TYPE(h, EgodriveSegmentationImage);
  EGD_FIELD(h, EgodriveSegmentationImage, pixels);
  EGD_TYPE(h, EgodriveObservation);
  EGD_FIELD(h, EgodriveObservation, header); EGD_FIELD(h, EgodriveObservation, ego); EGD_FIELD(h, EgodriveObservation, lane);
  EGD_FIELD(h, EgodriveObservation, image);
  EGD_TYPE(h, EgodriveTrajectoryPoint);
  EGD_FIELD(h, EgodriveTrajectoryPoint, x); EGD_FIELD(h, EgodriveTrajectoryPoint, y);
  EGD_FIELD(h, EgodriveTrajectoryPoint, heading); EGD_FIELD(h, EgodriveTrajectoryPoint, curvature);
  EGD_FIELD(h, EgodriveTrajectoryPoint, arc_length); EGD_FIELD(h, EgodriveTrajectoryPoint, dkappa_ds);
  EGD_FIELD(h, EgodriveTrajectoryPoint, speed); EGD_FIELD(h, EgodriveTrajectoryPoint, accel);
  EGD_FIELD(h, EgodriveTrajectoryPoint, time); EGD_FIELD(h, EgodriveTrajectoryPoint, jerk);
  EGD_TYPE(h, EgodriveTrajectory);
  EGD_FIELD(h, EgodriveTrajectory, points);
  EGD_TYPE(h, EgodriveSafetyReport);
  EGD_FIELD(h, EgodriveSafetyReport, flags); EGD_FIELD(h, EgodriveSafetyReport, clamped_values);
  EGD_FIELD(h, EgodriveSafetyReport, fallback_used); EGD_FIELD(h, EgodriveSafetyReport, reserved);
  EGD_FIELD(h, EgodriveSafetyReport, blend); EGD_FIELD(h, EgodriveSafetyReport, stop_distance);
  EGD_TYPE(h, EgodrivePolicyOutput);
  EGD_FIELD(h, EgodrivePolicyOutput, raw_action); EGD_FIELD(h, EgodrivePolicyOutput, mean);
  EGD_FIELD(h, EgodrivePolicyOutput, log_std); EGD_FIELD(h, EgodrivePolicyOutput, log_prob);
  EGD_FIELD(h, EgodrivePolicyOutput, value);
  EGD_TYPE(h, EgodriveCommandHeader);
  EGD_FIELD(h, EgodriveCommandHeader, version); EGD_FIELD(h, EgodriveCommandHeader, agent);
  EGD_FIELD(h, EgodriveCommandHeader, sequence); EGD_FIELD(h, EgodriveCommandHeader, timestamp_ns);
  EGD_FIELD(h, EgodriveCommandHeader, policy_id); EGD_FIELD(h, EgodriveCommandHeader, reserved);
  EGD_TYPE(h, EgodriveCommand);
  EGD_FIELD(h, EgodriveCommand, header); EGD_FIELD(h, EgodriveCommand, trajectory);
  EGD_FIELD(h, EgodriveCommand, safety); EGD_FIELD(h, EgodriveCommand, policy);
  EGD_TYPE(h, EgodriveTrajectoryConfig);
  EGD_FIELD(h, EgodriveTrajectoryConfig, knot_dt); EGD_FIELD(h, EgodriveTrajectoryConfig, lateral_range);
  EGD_FIELD(h, EgodriveTrajectoryConfig, speed_range); EGD_FIELD(h, EgodriveTrajectoryConfig, lateral_frame);
  EGD_TYPE(h, EgodriveSafetyLimits);
  EGD_FIELD(h, EgodriveSafetyLimits, max_observation_age); EGD_FIELD(h, EgodriveSafetyLimits, max_speed);
  EGD_FIELD(h, EgodriveSafetyLimits, max_accel); EGD_FIELD(h, EgodriveSafetyLimits, max_decel);
  EGD_FIELD(h, EgodriveSafetyLimits, max_jerk); EGD_FIELD(h, EgodriveSafetyLimits, max_curvature);
  EGD_FIELD(h, EgodriveSafetyLimits, max_curvature_rate); EGD_FIELD(h, EgodriveSafetyLimits, max_lateral_accel);
  EGD_FIELD(h, EgodriveSafetyLimits, max_heading_change); EGD_FIELD(h, EgodriveSafetyLimits, mrm_decel);
  EGD_FIELD(h, EgodriveSafetyLimits, comfort_decel); EGD_FIELD(h, EgodriveSafetyLimits, brake_jerk);
  EGD_FIELD(h, EgodriveSafetyLimits, stop_margin); EGD_FIELD(h, EgodriveSafetyLimits, min_ttc);
  EGD_FIELD(h, EgodriveSafetyLimits, half_width); EGD_FIELD(h, EgodriveSafetyLimits, front_overhang);
  EGD_TYPE(h, EgodriveCameraModel);
  EGD_FIELD(h, EgodriveCameraModel, hfov); EGD_FIELD(h, EgodriveCameraModel, height);
  EGD_FIELD(h, EgodriveCameraModel, pitch); EGD_FIELD(h, EgodriveCameraModel, forward_offset);
  EGD_TYPE(h, EgodriveRuntimeConfig);
  EGD_FIELD(h, EgodriveRuntimeConfig, trajectory); EGD_FIELD(h, EgodriveRuntimeConfig, limits);
  EGD_FIELD(h, EgodriveRuntimeConfig, camera);
  return h;
}

#endif /* EGODRIVE_LAYOUT_CHECK_H */
