//! Configs shared by the runtime and its hosts: trajectory scaling and safety limits.
//!
//! Every field documents its unit and default. The safety limits deliberately differ from
//! the simulator's car-controller ranges: the cage is the vehicle's own last line, the
//! controller a black box the policy must learn to please.

use serde::{Deserialize, Serialize};

use crate::camera::CameraModel;

/// The frame of the knots' lateral offsets (DESIGN §3). A `u32` underneath, not a Rust enum:
/// the C interface passes it in a struct, and a value C writes that no variant has must be a
/// refused config, not undefined behaviour.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(transparent)]
pub struct LateralFrame(pub u32);

impl LateralFrame {
    /// Offsets from the ego car's own axis (the frame of policies trained before 2026-12-25:
    /// following a bend takes large outputs).
    pub const EGO: LateralFrame = LateralFrame(0);
    /// Offsets from the current lane's centre line, along the lane ([`crate::LaneModel`]):
    /// all zeros follows the lane, a held offset of one lane width changes lanes.
    pub const LANE: LateralFrame = LateralFrame(1);
    /// The lane frame, the outputs read as targets: each knot's offset and speed are where the
    /// plan should head, and the runtime approaches them from where the car is within budgets
    /// inside the safety limits (`egodrive_runtime::approach`), so every output is a plan
    /// the limits accept and a held offset is a smooth lane change.
    pub const LANE_TARGETS: LateralFrame = LateralFrame(2);

    /// Whether this is one of the frames above.
    pub const fn is_known(self) -> bool {
        self.0 == Self::EGO.0 || self.0 == Self::LANE.0 || self.0 == Self::LANE_TARGETS.0
    }

    /// Whether offsets are measured from the lane's centre line (so the observation must
    /// carry a plausible lane model).
    pub const fn is_lane_relative(self) -> bool {
        self.0 == Self::LANE.0 || self.0 == Self::LANE_TARGETS.0
    }

    /// Its name in config files.
    pub const fn name(self) -> &'static str {
        match self.0 {
            0 => "ego",
            1 => "lane",
            2 => "lane-targets",
            _ => "unknown",
        }
    }
}

impl Serialize for LateralFrame {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(self.name())
    }
}

impl<'de> Deserialize<'de> for LateralFrame {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct Name;
        impl serde::de::Visitor<'_> for Name {
            type Value = LateralFrame;
            fn expecting(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                f.write_str("\"lane\", \"lane-targets\" or \"ego\"")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<LateralFrame, E> {
                match v {
                    "lane" => Ok(LateralFrame::LANE),
                    "lane-targets" => Ok(LateralFrame::LANE_TARGETS),
                    "ego" => Ok(LateralFrame::EGO),
                    other => Err(E::unknown_variant(other, &["lane", "lane-targets", "ego"])),
                }
            }
        }
        deserializer.deserialize_str(Name)
    }
}

/// How the 12 network outputs become knots (DESIGN §3). `#[repr(C)]`: the C interface
/// (`runtime-c`) takes it as it is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[repr(C)]
pub struct TrajectoryConfig {
    /// Time between knots, s. Knot k sits at k·knot_dt; default 0.5 (horizon 3 s).
    pub knot_dt: f32,
    /// Lateral range: an output of ±1 puts the knot ±`lateral_range` m to the left of the
    /// frame's axis. Default 4.5 in the lane frame: one lane (3.5 m) and a metre to spare. In
    /// the ego frame policies used 12: there a 100 m-radius turn bends the lane centre ≈ 8 m
    /// aside within a 3 s horizon at 13 m/s.
    pub lateral_range: f32,
    /// Speed range: an output in [−1, 1] maps to [0, `speed_range`] m/s. Default 20.
    pub speed_range: f32,
    /// The frame of the lateral offsets. Default [`LateralFrame::LANE`].
    pub lateral_frame: LateralFrame,
}

impl Default for TrajectoryConfig {
    fn default() -> Self {
        Self { knot_dt: 0.5, lateral_range: 4.5, speed_range: 20.0, lateral_frame: LateralFrame::LANE }
    }
}

impl TrajectoryConfig {
    /// The config of policies whose knots are in the ego frame (trained before 2026-12-25).
    pub const fn ego_frame() -> Self {
        Self { knot_dt: 0.5, lateral_range: 12.0, speed_range: 20.0, lateral_frame: LateralFrame::EGO }
    }

    /// Whether every value is finite and positive, and the frame is known.
    pub fn is_valid(&self) -> bool {
        [self.knot_dt, self.lateral_range, self.speed_range].iter().all(|v| v.is_finite() && *v > 0.0)
            && self.lateral_frame.is_known()
    }
}

/// The safety cage's limits (DESIGN §4). `#[repr(C)]`: the C interface (`runtime-c`) takes
/// them as they are.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[repr(C)]
pub struct SafetyLimits {
    /// Oldest acceptable observation relative to the step's clock, s. Default 0.25.
    pub max_observation_age: f32,
    /// Highest speed, m/s. Default 22.
    pub max_speed: f32,
    /// Highest acceleration, m/s². Default 3.0.
    pub max_accel: f32,
    /// Hardest planned braking, m/s² (positive). Default 4.05.
    pub max_decel: f32,
    /// Largest |jerk|, m/s³. Default 3.6.
    pub max_jerk: f32,
    /// Largest |curvature|, 1/m. Default 0.18.
    pub max_curvature: f32,
    /// Largest |dκ/ds|, 1/m². Default 0.018.
    pub max_curvature_rate: f32,
    /// Largest lateral acceleration v²|κ|, m/s². Default 3.6.
    pub max_lateral_accel: f32,
    /// Largest heading change over the horizon, rad. Default 1.2.
    pub max_heading_change: f32,
    /// Deceleration of the minimum-risk manoeuvre, m/s² (positive). Default 3.0.
    pub mrm_decel: f32,
    /// Comfortable deceleration used for stopping distances, m/s². Default 3.5.
    pub comfort_decel: f32,
    /// Jerk of braking ramps, m/s³. Default 3.6.
    pub brake_jerk: f32,
    /// Margin kept before a stop point, m. Default 2.0.
    pub stop_margin: f32,
    /// Minimum time to collision before braking, s. Default 2.0.
    pub min_ttc: f32,
    /// Half the vehicle width, for the path's footprint, m. Default 0.9.
    pub half_width: f32,
    /// Distance from the reference point to the front bumper, m. Default 3.8.
    pub front_overhang: f32,
}

impl Default for SafetyLimits {
    /// Limits 10 % inside the default car controller's ranges (DESIGN §5: accel [−4.5, 4] m/s²,
    /// jerk ±4 m/s³, curvature 0.2 1/m, dκ/ds 0.02 1/m², lateral accel 4 m/s²), so every
    /// command the runtime emits, the minimum-risk manoeuvre included, is one that controller
    /// accepts.
    fn default() -> Self {
        Self {
            max_observation_age: 0.25,
            max_speed: 22.0,
            max_accel: 3.0,
            max_decel: 4.05,
            max_jerk: 3.6,
            max_curvature: 0.18,
            max_curvature_rate: 0.018,
            max_lateral_accel: 3.6,
            max_heading_change: 1.2,
            mrm_decel: 3.0,
            comfort_decel: 3.5,
            brake_jerk: 3.6,
            stop_margin: 2.0,
            min_ttc: 2.0,
            half_width: 0.9,
            front_overhang: 3.8,
        }
    }
}

impl SafetyLimits {
    /// Whether every limit is finite and positive.
    pub fn is_valid(&self) -> bool {
        [
            self.max_observation_age,
            self.max_speed,
            self.max_accel,
            self.max_decel,
            self.max_jerk,
            self.max_curvature,
            self.max_curvature_rate,
            self.max_lateral_accel,
            self.max_heading_change,
            self.mrm_decel,
            self.comfort_decel,
            self.brake_jerk,
            self.stop_margin,
            self.min_ttc,
            self.half_width,
            self.front_overhang,
        ]
        .iter()
        .all(|v| v.is_finite() && *v > 0.0)
    }
}

/// Everything the runtime is configured with besides its weights: what a policy was trained
/// with, so that whoever runs it runs the trainer's runtime. The weight file records it
/// (format version 4, [`WeightHeader::settings`](crate::weights::WeightHeader::settings)),
/// and the trainer sends it beside the weights over IPC.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RuntimeSettings {
    /// Action scaling, knot timing and the knots' lateral frame.
    pub trajectory: TrajectoryConfig,
    /// Safety-cage limits.
    pub limits: SafetyLimits,
    /// Camera model of the images.
    pub camera: CameraModel,
}
