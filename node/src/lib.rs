//! # egodrive-node
//!
//! The deployed runtime behind iceoryx2 (issue #7): waits for each agent's
//! [`ObservationV1`](egodrive_ipc::ObservationV1), runs [`Runtime::step`](egodrive_runtime::Runtime::step) on it, publishes the [`CommandV1`](egodrive_ipc::CommandV1), and takes new
//! weights from the policy service between steps. The same `step` that runs on the ECU.
//!
//! - With [`NoiseSource::Trainer`] it acts in sampled mode with the trainer's draws
//!   ([`NoiseV1`](egodrive_ipc::NoiseV1)) on the observation's own clock, so a training run over the transport gives
//!   the in-process run's experience bit for bit; with [`NoiseSource::Deterministic`] (a HIL
//!   rig) it acts on the mean at once, the observation's age measured since it arrived.
//! - Watchdog: a WaitSet deadline. When no observation arrived within [`NodeOptions::deadline`](options::NodeOptions::deadline)
//!   (and none is waiting for its noise), the node publishes, for every agent it has seen, the
//!   runtime's minimum-risk manoeuvre for the last observation (the cage's stale-input rule),
//!   flagged [`COMMAND_WATCHDOG`](egodrive_ipc::payload::COMMAND_WATCHDOG); it repeats each deadline until observations return.
//! - Peers killed with SIGKILL are cleaned from the domain at start-up ([`Services::open`](egodrive_ipc::Services::open)).
//! - Zero copy: `step` reads the observation where it lies in shared memory and writes the
//!   command into a loaned sample; nothing is allocated or copied per step in the common case
//!   ([`serve_policy`] says when an observation is copied). `examples/hil_bench.rs` measures
//!   the round trip beside raw iceoryx2.
//!
//! ## Modules
//! - [`options`]: [`NodeOptions`], [`NoiseSource`], [`NodeStats`], [`NodeError`];
//! - [`stepper`]: the decision function served ([`Stepper`]: the runtime, or an echo for benches);
//! - [`ports`]: the node's iceoryx2 ports ([`NodePorts`]) and answering on them;
//! - [`state`]: per-agent state across steps and policies ([`NodeState`]);
//! - [`serve`]: the loop ([`serve_policy`], [`run`]);
//! - [`watchdog`]: the minimum-risk manoeuvre when observations stop.
#![warn(missing_docs)]

pub mod options;
pub mod ports;
pub mod serve;
pub mod state;
pub mod stepper;
pub mod watchdog;

pub use options::{NodeError, NodeOptions, NodeStats, NoiseSource};

/// The runtime settings a weight file records as what its policy was trained with; `None`
/// when it records none (weight format before 4) or does not parse (the runtime then refuses
/// it with the reason).
pub fn recorded_settings(weights: &[u8]) -> Option<egodrive_ipc::RuntimeSettings> {
    let aligned = egodrive_shared::weights::AlignedBytes::from_slice(weights);
    egodrive_shared::WeightFile::parse(aligned.as_bytes()).ok()?.header().settings
}
pub use ports::NodePorts;
pub use serve::{Exit, run, serve_policy};
pub use state::NodeState;
pub use stepper::{EchoStepper, RuntimeStepper, Stepper};
