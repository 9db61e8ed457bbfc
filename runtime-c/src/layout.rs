//! The payload version and a fingerprint of the layout the header describes.
//!
//! The fingerprint is FNV-1a (32 bit) over a list of words: the message version, then for
//! each struct the C side exchanges its size, its alignment and the offset of each field, in
//! declaration order. The header's test computes the same list with `sizeof`, `_Alignof` and
//! `offsetof` and compares it with [`EGODRIVE_PAYLOAD_LAYOUT_FINGERPRINT`] and with
//! `egodrive_payload_layout_fingerprint()`: a program built against a header that no longer
//! matches the library it links is caught at its first call.

use core::mem::{align_of, offset_of, size_of};

use egodrive_shared::dims;
use egodrive_shared::{
    CameraModel, Command, CommandHeader, EgoState, LaneModel, MESSAGE_VERSION, Observation, ObservationHeader,
    PolicyOutput, SafetyLimits, SafetyReport, SegmentationImage, Trajectory, TrajectoryConfig, TrajectoryPoint,
};

use crate::config::EgodriveRuntimeConfig;

/// Bytes of an observation's image: 84 rows × 84 columns × 3 colour bytes (HWC).
pub const EGODRIVE_IMAGE_LEN: usize = 21_168;
/// Image rows.
pub const EGODRIVE_IMAGE_HEIGHT: usize = 84;
/// Image columns.
pub const EGODRIVE_IMAGE_WIDTH: usize = 84;
/// Network outputs: 6 knots × (lateral position, speed); also the sampled mode's draws.
pub const EGODRIVE_ACTION_DIM: usize = 12;
/// Points of the trajectory handed to the car controller.
pub const EGODRIVE_TRAJECTORY_POINTS: usize = 23;

// cbindgen copies literals only: they must be the shared crate's dimensions.
const _: () = assert!(
    EGODRIVE_IMAGE_LEN == dims::IMAGE_LEN
        && EGODRIVE_IMAGE_HEIGHT == dims::IMAGE_HEIGHT
        && EGODRIVE_IMAGE_WIDTH == dims::IMAGE_WIDTH
        && EGODRIVE_ACTION_DIM == dims::ACTION_DIM
        && EGODRIVE_TRAJECTORY_POINTS == dims::TRAJECTORY_POINTS
);

/// Version of the C interface's functions and types; bumped on any incompatible change.
pub const EGODRIVE_ABI_VERSION: u32 = 1;

/// The layout fingerprint of the payloads this header describes (see the module docs).
pub const EGODRIVE_PAYLOAD_LAYOUT_FINGERPRINT: u32 = 0x3974_2e61;

/// Size, alignment and field offsets of `$ty`, as words.
macro_rules! layout {
    ($ty:ty $(, $field:ident)*) => {
        [size_of::<$ty>(), align_of::<$ty>() $(, offset_of!($ty, $field))*]
    };
}

/// The fingerprint's words, in the order the header's test lists them.
const WORDS: &[&[usize]] = &[
    &[MESSAGE_VERSION as usize],
    &layout!(ObservationHeader, version, agent, sequence, timestamp_ns, height, width, channels, reserved),
    &layout!(EgoState, speed, accel, yaw_rate, steering, timestamp_ns),
    &layout!(
        LaneModel,
        center_offset,
        heading,
        curvature,
        curvature_rate,
        width,
        lanes_left,
        lanes_right,
        valid,
        reserved
    ),
    &layout!(SegmentationImage, pixels),
    &layout!(Observation, header, ego, lane, image),
    &layout!(TrajectoryPoint, x, y, heading, curvature, arc_length, dkappa_ds, speed, accel, time, jerk),
    &layout!(Trajectory, points),
    &layout!(SafetyReport, flags, clamped_values, fallback_used, reserved, blend, stop_distance),
    &layout!(PolicyOutput, raw_action, mean, log_std, log_prob, value),
    &layout!(CommandHeader, version, agent, sequence, timestamp_ns, policy_id, reserved),
    &layout!(Command, header, trajectory, safety, policy),
    &layout!(TrajectoryConfig, knot_dt, lateral_range, speed_range, lateral_frame),
    &layout!(
        SafetyLimits,
        max_observation_age,
        max_speed,
        max_accel,
        max_decel,
        max_jerk,
        max_curvature,
        max_curvature_rate,
        max_lateral_accel,
        max_heading_change,
        mrm_decel,
        comfort_decel,
        brake_jerk,
        stop_margin,
        min_ttc,
        half_width,
        front_overhang
    ),
    &layout!(CameraModel, hfov, height, pitch, forward_offset),
    &layout!(EgodriveRuntimeConfig, trajectory, limits, camera),
];

/// FNV-1a over the little-endian bytes of each word as a `u32`.
pub const fn payload_layout_fingerprint() -> u32 {
    let mut h: u32 = 0x811c_9dc5;
    let mut i = 0;
    while i < WORDS.len() {
        let group = WORDS[i];
        let mut j = 0;
        while j < group.len() {
            let bytes = (group[j] as u32).to_le_bytes();
            let mut k = 0;
            while k < 4 {
                h ^= bytes[k] as u32;
                h = h.wrapping_mul(0x0100_0193);
                k += 1;
            }
            j += 1;
        }
        i += 1;
    }
    h
}

// The literal above is what cbindgen copies into the header; it must be the computed one,
// on every target this crate builds for.
const _: () = assert!(payload_layout_fingerprint() == EGODRIVE_PAYLOAD_LAYOUT_FINGERPRINT);
