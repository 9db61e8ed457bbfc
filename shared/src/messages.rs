//! The messages between simulator, runtime and trainer (DESIGN §3).
//!
//! Every message is `#[repr(C)]`, fixed-size and free of pointers, so the same type serves
//! in-process calls and shared-memory transport. Frames: the *ego frame* has its origin at
//! the vehicle reference point (rear axle centre on the ground), x forward, y left, z up;
//! angles are radians counter-clockwise; times are seconds unless a field says `_ns`.

use crate::dims::{
    ACTION_DIM, IMAGE_CHANNELS, IMAGE_HEIGHT, IMAGE_LEN, IMAGE_WIDTH, MAX_EGO_INPUTS, TRAJECTORY_POINTS,
};
use crate::palette::Class;

/// Version of the message layout below; bumped on any layout change. Version 2 added the
/// [`LaneModel`] to the [`Observation`].
pub const MESSAGE_VERSION: u32 = 2;

/// Identity and timing of one observation.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub struct ObservationHeader {
    /// Must equal [`MESSAGE_VERSION`].
    pub version: u32,
    /// Index of the agent this observation belongs to.
    pub agent: u32,
    /// Strictly increasing per agent; the command echoes it.
    pub sequence: u64,
    /// Capture time of the image, nanoseconds on the simulation (or vehicle) clock.
    pub timestamp_ns: u64,
    /// Image height in pixels; must be [`IMAGE_HEIGHT`].
    pub height: u16,
    /// Image width in pixels; must be [`IMAGE_WIDTH`].
    pub width: u16,
    /// Channels per pixel; must be [`IMAGE_CHANNELS`].
    pub channels: u16,
    /// Zero.
    pub reserved: u16,
}

/// The vehicle's own state at the time of the observation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct EgoState {
    /// Forward speed, m/s.
    pub speed: f32,
    /// Longitudinal acceleration, m/s².
    pub accel: f32,
    /// Yaw rate, rad/s (positive turns left).
    pub yaw_rate: f32,
    /// Front-wheel steering angle, rad (positive left).
    pub steering: f32,
    /// Time this state was measured, nanoseconds on the same clock as the header.
    pub timestamp_ns: u64,
}

/// The current lane as a production front camera reports it (a Mobileye-style lane model):
/// the lane centre's lateral position as a cubic in the distance ahead, in the ego frame,
/// y(x) = c0 + c1·x + c2·x² + c3·x³ with c0 = `center_offset`, c1 = `heading`,
/// c2 = `curvature`/2, c3 = `curvature_rate`/6.
///
/// Why an input of its own: the policy's knots are offsets from this lane's centre
/// (DESIGN §3), so all zeros follows the lane and a held offset of one lane width changes
/// lanes, whatever the road's bend. The "current" lane is the one whose centre is nearest to
/// the rear axle; it changes as the car crosses a lane line.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub struct LaneModel {
    /// Lateral position of the lane centre at the rear axle, m (positive: the centre is to
    /// the left, so the car is right of it).
    pub center_offset: f32,
    /// Slope dy/dx of the lane centre at the rear axle: the tangent of the lane's heading
    /// relative to the car's (positive: the lane turns away to the left of the car's heading).
    pub heading: f32,
    /// Curvature of the lane centre, 1/m (positive turns left).
    pub curvature: f32,
    /// Derivative of the curvature along the lane, 1/m².
    pub curvature_rate: f32,
    /// Width of the lane, m.
    pub width: f32,
    /// Lanes to the left of the current one.
    pub lanes_left: u8,
    /// Lanes to the right of the current one.
    pub lanes_right: u8,
    /// 1 when the lane was measured, 0 when no lane is seen (the runtime then cannot place
    /// lane-relative knots and stops the car).
    pub valid: u8,
    /// Zero.
    pub reserved: u8,
}

impl LaneModel {
    /// Largest plausible |centre offset|, m.
    pub const MAX_OFFSET: f32 = 10.0;
    /// Largest plausible |heading| slope.
    pub const MAX_HEADING: f32 = 1.0;
    /// Largest plausible |curvature|, 1/m.
    pub const MAX_CURVATURE: f32 = 0.5;
    /// Largest plausible |curvature rate|, 1/m².
    pub const MAX_CURVATURE_RATE: f32 = 0.05;
    /// Plausible lane widths, m.
    pub const WIDTH_RANGE: (f32, f32) = (2.0, 6.0);

    /// A straight lane of `width` m, the car on its centre line and aligned with it.
    pub const fn centred(width: f32) -> Self {
        Self {
            center_offset: 0.0,
            heading: 0.0,
            curvature: 0.0,
            curvature_rate: 0.0,
            width,
            lanes_left: 0,
            lanes_right: 0,
            valid: 1,
            reserved: 0,
        }
    }

    /// Whether the model is measured, finite and plausible.
    pub fn is_plausible(&self) -> bool {
        let within = |v: f32, max: f32| v.is_finite() && v <= max && v >= -max;
        self.valid == 1
            && within(self.center_offset, Self::MAX_OFFSET)
            && within(self.heading, Self::MAX_HEADING)
            && within(self.curvature, Self::MAX_CURVATURE)
            && within(self.curvature_rate, Self::MAX_CURVATURE_RATE)
            && self.width >= Self::WIDTH_RANGE.0
            && self.width <= Self::WIDTH_RANGE.1
    }

    /// The lane centre's lateral position x m ahead, ego frame, m.
    pub fn center_at(&self, x: f32) -> f32 {
        self.center_offset + x * (self.heading + x * (0.5 * self.curvature + x * self.curvature_rate / 6.0))
    }

    /// The lane centre's slope dy/dx x m ahead.
    pub fn slope_at(&self, x: f32) -> f32 {
        self.heading + x * (self.curvature + 0.5 * x * self.curvature_rate)
    }
}

impl Default for LaneModel {
    /// A centred, straight 3.5 m lane.
    fn default() -> Self {
        Self::centred(3.5)
    }
}

/// An 84×84×3 semantic-segmentation frame, HWC, one palette colour per pixel.
#[derive(Clone, PartialEq, Eq)]
#[repr(C)]
pub struct SegmentationImage {
    /// Row-major RGB bytes.
    pub pixels: [u8; IMAGE_LEN],
}

impl EgoState {
    /// Scales of [`EgoState::features`]: speed m/s, acceleration m/s², yaw rate rad/s and
    /// steering rad each divided by about its range, so every feature is of order 1 like the
    /// image's values in [0, 1].
    pub const FEATURE_SCALE: [f32; MAX_EGO_INPUTS] = [10.0, 3.0, 0.5, 0.5];

    /// The ego inputs a network may join to its encoding, in this fixed order: speed,
    /// acceleration, yaw rate, steering, each over its [`EgoState::FEATURE_SCALE`] and
    /// clamped to ±4 (so a sensor fault cannot swamp the encoding); non-finite values read 0.
    pub fn features(&self) -> [f32; MAX_EGO_INPUTS] {
        let raw = [self.speed, self.accel, self.yaw_rate, self.steering];
        let mut out = [0.0; MAX_EGO_INPUTS];
        for ((o, r), s) in out.iter_mut().zip(raw).zip(Self::FEATURE_SCALE) {
            *o = if r.is_finite() { (r / s).clamp(-4.0, 4.0) } else { 0.0 };
        }
        out
    }
}

impl SegmentationImage {
    /// A frame filled with one class.
    pub const fn filled(class: Class) -> Self {
        let c = class.color();
        let mut pixels = [0u8; IMAGE_LEN];
        let mut i = 0;
        while i < IMAGE_LEN {
            pixels[i] = c[i % 3];
            i += 1;
        }
        Self { pixels }
    }

    /// The colour at (`row`, `col`), or `None` outside the frame.
    pub fn rgb(&self, row: usize, col: usize) -> Option<[u8; 3]> {
        if row >= IMAGE_HEIGHT || col >= IMAGE_WIDTH {
            return None;
        }
        let i = (row * IMAGE_WIDTH + col) * IMAGE_CHANNELS;
        match self.pixels.get(i..i + 3) {
            Some([r, g, b]) => Some([*r, *g, *b]),
            _ => None,
        }
    }

    /// The class at (`row`, `col`); `None` outside the frame or for a non-palette colour.
    pub fn class(&self, row: usize, col: usize) -> Option<Class> {
        self.rgb(row, col).and_then(Class::from_color)
    }

    /// Paints one pixel; ignored outside the frame.
    pub fn set(&mut self, row: usize, col: usize, class: Class) {
        if row >= IMAGE_HEIGHT || col >= IMAGE_WIDTH {
            return;
        }
        let i = (row * IMAGE_WIDTH + col) * IMAGE_CHANNELS;
        if let Some(px) = self.pixels.get_mut(i..i + 3) {
            px.copy_from_slice(&class.color());
        }
    }
}

impl core::fmt::Debug for SegmentationImage {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "SegmentationImage({IMAGE_HEIGHT}x{IMAGE_WIDTH}x{IMAGE_CHANNELS})")
    }
}

/// What the simulator (or the vehicle) sends the runtime each decision step.
#[derive(Debug, Clone, PartialEq)]
#[repr(C)]
pub struct Observation {
    /// Identity and timing.
    pub header: ObservationHeader,
    /// Vehicle state.
    pub ego: EgoState,
    /// The current lane, from the front camera's lane model.
    pub lane: LaneModel,
    /// Camera frame.
    pub image: SegmentationImage,
}

impl Observation {
    /// A well-formed observation of `image` at `timestamp_ns`, on the centre line of a
    /// straight lane ([`LaneModel::default`]; see [`Observation::with_lane`]).
    pub fn new(agent: u32, sequence: u64, timestamp_ns: u64, ego: EgoState, image: SegmentationImage) -> Self {
        Self {
            header: ObservationHeader {
                version: MESSAGE_VERSION,
                agent,
                sequence,
                timestamp_ns,
                height: IMAGE_HEIGHT as u16,
                width: IMAGE_WIDTH as u16,
                channels: IMAGE_CHANNELS as u16,
                reserved: 0,
            },
            ego,
            lane: LaneModel::default(),
            image,
        }
    }

    /// The same observation with lane model `lane`.
    pub fn with_lane(mut self, lane: LaneModel) -> Self {
        self.lane = lane;
        self
    }
}

/// One point of the trajectory, in the ego frame of the observation it answers.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct TrajectoryPoint {
    /// Forward position, m.
    pub x: f32,
    /// Left position, m.
    pub y: f32,
    /// Heading, rad, counter-clockwise from the ego x axis.
    pub heading: f32,
    /// Signed curvature, 1/m (positive turns left).
    pub curvature: f32,
    /// Arc length from point 0, m.
    pub arc_length: f32,
    /// Derivative of curvature along the arc, 1/m².
    pub dkappa_ds: f32,
    /// Speed, m/s.
    pub speed: f32,
    /// Longitudinal acceleration, m/s².
    pub accel: f32,
    /// Time from the observation, s.
    pub time: f32,
    /// Longitudinal jerk, m/s³.
    pub jerk: f32,
}

impl TrajectoryPoint {
    /// The ten values in the DESIGN §3 order.
    pub const fn values(&self) -> [f32; 10] {
        [
            self.x,
            self.y,
            self.heading,
            self.curvature,
            self.arc_length,
            self.dkappa_ds,
            self.speed,
            self.accel,
            self.time,
            self.jerk,
        ]
    }

    /// Whether every value is finite.
    pub fn is_finite(&self) -> bool {
        self.values().iter().all(|v| v.is_finite())
    }
}

/// The 23×10 trajectory handed to the car controller.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub struct Trajectory {
    /// Points uniformly spaced in time over the horizon; point 0 is the ego pose.
    pub points: [TrajectoryPoint; TRAJECTORY_POINTS],
}

impl Default for Trajectory {
    fn default() -> Self {
        Self { points: [TrajectoryPoint::default(); TRAJECTORY_POINTS] }
    }
}

/// The safety-cage rules, as bits of [`SafetyFlags`] (DESIGN §4, in cage order).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum SafetyRule {
    /// The observation was malformed: wrong version or dimensions, or non-finite ego state.
    InputInvalid = 1 << 0,
    /// The observation was older than the allowed age (or from the future).
    InputStale = 1 << 1,
    /// The policy's action had a NaN or infinite value.
    ActionNonFinite = 1 << 2,
    /// Action values outside [−1, 1] were clamped.
    ActionClamped = 1 << 3,
    /// The trajectory exceeded the speed limit.
    SpeedLimit = 1 << 4,
    /// The trajectory exceeded the acceleration or braking limit.
    AccelLimit = 1 << 5,
    /// The trajectory exceeded the jerk limit.
    JerkLimit = 1 << 6,
    /// The trajectory exceeded the curvature limit.
    CurvatureLimit = 1 << 7,
    /// The trajectory exceeded the lateral-acceleration limit v²κ.
    LateralAccelLimit = 1 << 8,
    /// The trajectory turned further than the heading-change limit.
    HeadingLimit = 1 << 9,
    /// The path left the drivable area within stopping distance; the cage brakes before it.
    Corridor = 1 << 10,
    /// Obstacle pixels on the path within stopping distance; the cage brakes before them.
    Obstacle = 1 << 11,
    /// The required stop was shorter than the emergency deceleration allows.
    CannotStopInTime = 1 << 12,
    /// No repaired trajectory satisfied the limits.
    LimitsUnsatisfiable = 1 << 13,
    /// The minimum-risk manoeuvre (controlled stop in lane) replaced the trajectory.
    MinimumRiskManeuver = 1 << 14,
    /// The best-scoring plan of a network of several plans stopped for an obstacle; another
    /// of its plans, which the cage passed clear, was driven instead.
    OtherPlan = 1 << 15,
}

// cbindgen (runtime-c's header) would copy this list as a C initialiser of names C does
// not have: it skips the block.
/// cbindgen:ignore
impl SafetyRule {
    /// Every rule, in bit order.
    pub const ALL: [SafetyRule; 16] = [
        SafetyRule::InputInvalid,
        SafetyRule::InputStale,
        SafetyRule::ActionNonFinite,
        SafetyRule::ActionClamped,
        SafetyRule::SpeedLimit,
        SafetyRule::AccelLimit,
        SafetyRule::JerkLimit,
        SafetyRule::CurvatureLimit,
        SafetyRule::LateralAccelLimit,
        SafetyRule::HeadingLimit,
        SafetyRule::Corridor,
        SafetyRule::Obstacle,
        SafetyRule::CannotStopInTime,
        SafetyRule::LimitsUnsatisfiable,
        SafetyRule::MinimumRiskManeuver,
        SafetyRule::OtherPlan,
    ];
}

/// Which safety rules acted on a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
#[repr(transparent)]
pub struct SafetyFlags(pub u32);

impl SafetyFlags {
    /// No rule acted.
    pub const NONE: SafetyFlags = SafetyFlags(0);

    /// Whether `rule` acted.
    pub const fn contains(self, rule: SafetyRule) -> bool {
        self.0 & rule as u32 != 0
    }

    /// Records that `rule` acted.
    pub fn insert(&mut self, rule: SafetyRule) {
        self.0 |= rule as u32;
    }

    /// Whether no rule acted.
    pub const fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// Whether the cage intervened: any rule but [`SafetyRule::ActionClamped`] acted (clamping
    /// a sampled action into range is routine).
    pub const fn is_intervention(self) -> bool {
        self.0 & !(SafetyRule::ActionClamped as u32) != 0
    }
}

/// What the safety cage did to one command.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct SafetyReport {
    /// Rules that acted.
    pub flags: SafetyFlags,
    /// Action values clamped into [−1, 1].
    pub clamped_values: u16,
    /// 1 when the minimum-risk manoeuvre replaced the trajectory, else 0.
    pub fallback_used: u8,
    /// Zero.
    pub reserved: u8,
    /// Share of the policy's knot offsets kept by the limit repair (1 = untouched).
    pub blend: f32,
    /// Distance to the stop point the cage imposed, m (0 when none).
    pub stop_distance: f32,
}

/// The policy's outputs a learner needs (ML-Agents per-dimension semantics).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct PolicyOutput {
    /// The action before clamping: the mean, or mean + σ·ε in sampled mode.
    pub raw_action: [f32; ACTION_DIM],
    /// Mean of the Gaussian policy.
    pub mean: [f32; ACTION_DIM],
    /// State-independent log standard deviation (after the runtime's clamp).
    pub log_std: [f32; ACTION_DIM],
    /// Per-dimension log-probability of `raw_action`.
    pub log_prob: [f32; ACTION_DIM],
    /// Critic's value estimate.
    pub value: f32,
}

/// Identity of one command.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct CommandHeader {
    /// Must equal [`MESSAGE_VERSION`].
    pub version: u32,
    /// Agent the command is for.
    pub agent: u32,
    /// Sequence number of the observation it answers.
    pub sequence: u64,
    /// Timestamp of the observation it answers, ns.
    pub timestamp_ns: u64,
    /// Identifier of the weights that produced it (CRC of the weight file).
    pub policy_id: u32,
    /// Zero.
    pub reserved: u32,
}

/// What the runtime sends back: a trajectory, what the cage did, and the policy outputs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct Command {
    /// Identity.
    pub header: CommandHeader,
    /// The trajectory to execute.
    pub trajectory: Trajectory,
    /// What the safety cage did.
    pub safety: SafetyReport,
    /// Raw policy outputs for learning.
    pub policy: PolicyOutput,
}
