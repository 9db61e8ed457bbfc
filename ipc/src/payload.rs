//! The versioned payloads on the wire, each `#[repr(C)]` with a stable iceoryx2 type name.
//!
//! `shared`'s messages stay free of iceoryx2 (it must build for the ECU target), so every
//! payload here is a host-side envelope around them. The envelopes are laid out by hand
//! (sizes and offsets pinned by `const` assertions below) so that other languages can mirror
//! them; `scripts/hil_client.py` does so with `ctypes`.
//!
//! Every envelope starts with a [`Frame`]: the simulator's step counter (`tick`), the reset
//! count (`reset_id`) and the agent. A receiver drops anything whose `reset_id` is older than
//! the one it follows, so samples of an abandoned episode set never leak into the next one.
//!
//! | service | type name | direction | size (B) | layout |
//! |---|---|---|---|---|
//! | `egodrive/observation` | `egodrive::ObservationV1` | sim → node, trainer | 21,264 | [`Frame`] (16) · `Observation` (21,248: header 32, ego 24, lane 24, image 84·84·3) |
//! | `egodrive/command` | `egodrive::CommandV1` | node → sim, trainer | 1,200 | [`Frame`] · policy_seq u64 · flags u32 · reserved u32 · `Command` |
//! | `egodrive/noise` | `egodrive::NoiseV1` | trainer → node | 72 | [`Frame`] · 12 × f32 standard-normal draws · choice f32 · flags u32 |
//! | `egodrive/step` | `egodrive::StepResultV1` | sim → trainer | 21,344 | [`Frame`] · flags · verdict · 9 reward terms · episode counters · final `Observation` (at 96) |
//! | `egodrive/control` | `egodrive::ControlV1` | trainer → sim | 24 | kind u32 · reserved u32 · seed u64 · request u64 |
//! | `egodrive/policy` | `egodrive::PolicyHeaderV1` + `[u8]` | trainer → node | 24 + n | user header; slice = weight file ‖ postcard runtime config |
//!
//! All integers and floats are little-endian (the host's), alignment 8. Every service is opened
//! with the settings of [`crate::Services`]; a peer asking for others fails to open it.
//!
//! **Roles are ports, not names.** A process takes the node's place by subscribing to
//! `egodrive/observation` and publishing on `egodrive/command`, under any iceoryx2 node name
//! (egodrive's own binaries use `egodrive-sim`, `egodrive-node`, `egodrive-trainer`). A command
//! answers an observation by echoing its [`Frame`] (tick, reset, agent). `egodrive-sim serve
//! --pace lock-step` waits for every agent's command of a step as long as at least one live
//! process holds a publisher on `egodrive/command`; with none it waits one decision period
//! (100 ms at 10 Hz), then steps with the agents marked missed ([`STEP_MISSED`]). In lock-step a
//! command flagged [`COMMAND_WATCHDOG`] does not count as the answer.

use core::mem::{align_of, offset_of, size_of};

use egodrive_shared::dims::ACTION_DIM;
use egodrive_shared::{Command, Observation};
use iceoryx2::prelude::ZeroCopySend;

/// Which step, of which reset, for which agent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(C)]
pub struct Frame {
    /// The simulator's decision counter since its start (never reset; strictly increasing).
    pub tick: u64,
    /// How many resets the simulator has performed; a sample of an older reset is stale.
    pub reset_id: u32,
    /// Agent index.
    pub agent: u32,
}

/// Declares the iceoryx2 marker for an envelope whose every field is plain old data.
macro_rules! zero_copy {
    ($ty:ty, $name:literal) => {
        // SAFETY: `$ty` is `#[repr(C)]` and made only of integers, floats and arrays and
        // `#[repr(C)]` structs of those (shared's messages hold no pointer, reference,
        // handle or heap type, which is their documented contract), so it is
        // self-contained and position-independent in shared memory. The type name is
        // unique to this layout; any change of layout bumps the version suffix.
        unsafe impl ZeroCopySend for $ty {
            unsafe fn type_name() -> &'static str {
                $name
            }
        }
    };
}

/// One agent's observation of one step (sim → node and trainer).
#[derive(Debug, Clone, PartialEq)]
#[repr(C)]
pub struct ObservationV1 {
    /// Step and agent.
    pub frame: Frame,
    /// The observation, exactly as the in-process simulator produces it.
    pub observation: Observation,
}
zero_copy!(ObservationV1, "egodrive::ObservationV1");

impl ObservationV1 {
    /// Overwrites `self` with `src` as one copy of its 21,264 bytes (what `clone` means for
    /// this plain-data type), with no temporary on the stack: how a receiver keeps an
    /// observation past the sample's life in a buffer it allocated once.
    pub fn copy_from(&mut self, src: &ObservationV1) {
        // SAFETY: both are valid, aligned `ObservationV1`s and cannot overlap (`&mut` and `&`).
        // The type holds only integers, floats and arrays of them (the `ZeroCopySend` contract
        // above) and has no `Drop`, so a bitwise copy is exactly its `Clone`.
        unsafe { core::ptr::copy_nonoverlapping(src, self, 1) }
    }
}

/// `CommandV1::flags`: the node's watchdog published the minimum-risk manoeuvre because no
/// observation arrived within the deadline (the command answers the last observation seen).
pub const COMMAND_WATCHDOG: u32 = 1 << 0;

/// One agent's command (node → sim and trainer).
#[derive(Debug, Clone, PartialEq)]
#[repr(C)]
pub struct CommandV1 {
    /// The frame of the observation it answers.
    pub frame: Frame,
    /// Sequence number of the policy ([`PolicyHeaderV1::policy_seq`]) that acted; 0 for the
    /// node's start-up weights.
    pub policy_seq: u64,
    /// `COMMAND_*` bits.
    pub flags: u32,
    /// Zero.
    pub reserved: u32,
    /// The runtime's command.
    pub command: Command,
}
zero_copy!(CommandV1, "egodrive::CommandV1");

/// The trainer's standard-normal draws for one agent's step (trainer → node): the node runs
/// the runtime in sampled mode with them, exactly as the in-process rollout does.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub struct NoiseV1 {
    /// The frame of the observation they are for.
    pub frame: Frame,
    /// ε, one per action dimension.
    pub noise: [f32; ACTION_DIM],
    /// The uniform draw in [0, 1) that picks the plan, when `flags` has [`NOISE_CHOICE`].
    pub choice: f32,
    /// `NOISE_*` bits.
    pub flags: u32,
}
zero_copy!(NoiseV1, "egodrive::NoiseV1");

/// `NoiseV1::flags`: the runtime draws the plan with `choice` (the runtime's
/// `Mode::SampledChoice`) instead of driving the best-scoring one (`Mode::Sampled`).
pub const NOISE_CHOICE: u32 = 1 << 0;

/// `StepResultV1::flags`: collision, off-road or stall; bootstrap with 0.
pub const STEP_TERMINATED: u32 = 1 << 0;
/// `StepResultV1::flags`: the step limit; bootstrap with V(final observation).
pub const STEP_TRUNCATED: u32 = 1 << 1;
/// `StepResultV1::flags`: the car touched an obstacle or another car.
pub const STEP_COLLIDED: u32 = 1 << 2;
/// `StepResultV1::flags`: the car reached non-drivable surface.
pub const STEP_OFF_ROAD: u32 = 1 << 3;
/// `StepResultV1::flags`: no command arrived for this step (dead or late node); the
/// simulator stepped with an empty command, which the controller rejects.
pub const STEP_MISSED: u32 = 1 << 4;
/// `StepResultV1::flags`: `final_observation` holds the ended episode's last observation.
pub const STEP_HAS_FINAL: u32 = 1 << 5;
/// `StepResultV1::flags`: the car stood still too long (terminal).
pub const STEP_STALLED: u32 = 1 << 6;

/// What one step meant for one agent (sim → trainer): every field of the simulator's
/// `AgentStep`, as plain data (`egodrive_sim::ipc` converts both ways).
#[derive(Debug, Clone, PartialEq)]
#[repr(C)]
pub struct StepResultV1 {
    /// The step (the tick of the observation the command answered).
    pub frame: Frame,
    /// `STEP_*` bits.
    pub flags: u32,
    /// 0: the controller accepted the trajectory; 1 + i: rejected for reason `RejectReason::ALL[i]`.
    pub verdict: u32,
    /// The reward (sum of `reward_terms`).
    pub reward: f32,
    /// Weighted reward terms in `RewardBreakdown::NAMES` order.
    pub reward_terms: [f32; 9],
    /// Disturbance rating D ∈ [0, 10].
    pub disturbance: f32,
    /// Progress along the track in this step, m.
    pub progress: f32,
    /// Full laps completed in this episode.
    pub laps_completed: u32,
    /// Share of the current lap completed, [0, 1).
    pub lap_progress: f32,
    /// Sum of rewards of the episode so far.
    pub episode_return: f32,
    /// Decisions of the episode so far.
    pub episode_steps: u32,
    /// Rejections of the episode so far.
    pub episode_rejections: u32,
    /// The ended episode's last observation when `STEP_HAS_FINAL` is set, else unspecified.
    pub final_observation: Observation,
}
zero_copy!(StepResultV1, "egodrive::StepResultV1");

/// `ControlV1::kind`: restart every agent from `seed` (a new `reset_id`).
pub const CONTROL_RESET: u32 = 1;

/// A request to the simulator (trainer → sim).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(C)]
pub struct ControlV1 {
    /// `CONTROL_*` kind.
    pub kind: u32,
    /// Zero.
    pub reserved: u32,
    /// Reset seed.
    pub seed: u64,
    /// Caller's id of the request (echo for logs).
    pub request: u64,
}
zero_copy!(ControlV1, "egodrive::ControlV1");

/// User header of the policy service (trainer → node); the payload is a `[u8]` slice: the
/// weight file (`weights_len` bytes) followed by the postcard-encoded [`crate::RuntimeSettings`]
/// (`config_len` bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(C)]
pub struct PolicyHeaderV1 {
    /// Increases with every policy the trainer sends; the node echoes it in each command.
    pub policy_seq: u64,
    /// Length of the weight file at the start of the slice.
    pub weights_len: u64,
    /// Length of the runtime settings after it.
    pub config_len: u64,
}
zero_copy!(PolicyHeaderV1, "egodrive::PolicyHeaderV1");

/// A payload of [`ObservationV1`]'s size for the raw ping-pong baseline of the bench.
#[derive(Debug, Clone, PartialEq)]
#[repr(C)]
pub struct RawFrameV1 {
    /// Opaque bytes.
    pub bytes: [u64; size_of::<ObservationV1>() / 8],
}
zero_copy!(RawFrameV1, "egodrive::RawFrameV1");

/// A payload of [`CommandV1`]'s size for the raw ping-pong baseline of the bench.
#[derive(Debug, Clone, PartialEq)]
#[repr(C)]
pub struct RawReplyV1 {
    /// Opaque bytes.
    pub bytes: [u64; size_of::<CommandV1>() / 8],
}
zero_copy!(RawReplyV1, "egodrive::RawReplyV1");

const _: () = {
    assert!(size_of::<CommandV1>() == 1200);
    assert!(size_of::<RawReplyV1>() == size_of::<CommandV1>());
    assert!(size_of::<Frame>() == 16);
    assert!(size_of::<Observation>() == 21_248);
    assert!(size_of::<ObservationV1>() == 21_264);
    assert!(align_of::<ObservationV1>() == 8);
    assert!(offset_of!(ObservationV1, observation) == 16);
    assert!(offset_of!(CommandV1, command) == 32);
    assert!(size_of::<NoiseV1>() == 72);
    assert!(size_of::<ControlV1>() == 24);
    assert!(size_of::<PolicyHeaderV1>() == 24);
    assert!(size_of::<RawFrameV1>() == size_of::<ObservationV1>());
    assert!(offset_of!(StepResultV1, final_observation) == 96);
    assert!(size_of::<StepResultV1>() == 21_344);
};
