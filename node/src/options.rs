//! How the node runs, what it counts, and why it stops with an error.

use std::time::Duration;

use egodrive_ipc::{Domain, IpcError, WaitMode};
use egodrive_runtime::LoadError;
use egodrive_shared::ControllerLimits;
use egodrive_shared::vehicle::LimitOutside;

/// Where the node's sampling noise comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoiseSource {
    /// No noise: the policy's mean (deployment, HIL).
    Deterministic,
    /// The trainer's draws, one [`NoiseV1`](egodrive_ipc::NoiseV1) per agent and step (training).
    Trainer,
}

/// How the node runs.
#[derive(Debug, Clone)]
pub struct NodeOptions {
    /// The iceoryx2 domain.
    pub domain: Domain,
    /// Blocking or busy-poll waiting.
    pub wait: WaitMode,
    /// Watchdog deadline for observations. Default 200 ms (two decisions at 10 Hz).
    pub deadline: Duration,
    /// Deterministic or the trainer's noise.
    pub noise: NoiseSource,
    /// The vehicle's acceptance ranges: a policy whose safety limits allow more is refused
    /// (DESIGN §5: the runtime's limits sit inside the vehicle's). Default: the simulator's
    /// default controller.
    pub vehicle: ControllerLimits,
}

impl NodeOptions {
    /// Defaults for `domain`: blocking, 200 ms deadline, deterministic, the default vehicle.
    pub fn new(domain: Domain) -> Self {
        Self {
            domain,
            wait: WaitMode::Blocking,
            deadline: Duration::from_millis(200),
            noise: NoiseSource::Deterministic,
            vehicle: ControllerLimits::default(),
        }
    }
}

/// Why the node stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// The transport failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// The start-up weights were refused.
    #[error("the runtime refused the policy: {0}")]
    Policy(LoadError),
    /// The start-up policy's safety limits allow more than the vehicle accepts.
    #[error("refusing the policy: {0}")]
    LimitsOutsideVehicle(LimitOutside),
}

/// An iceoryx2 error of `what`, as a node error.
pub(crate) fn iox<E: std::error::Error + Send + Sync + 'static>(what: &'static str) -> impl FnOnce(E) -> NodeError {
    move |e| NodeError::Ipc(IpcError::Iceoryx { what, source: Box::new(e) })
}

/// What the node did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct NodeStats {
    /// Commands answering observations.
    pub commands: u64,
    /// Minimum-risk commands the watchdog published.
    pub watchdog: u64,
    /// Policies taken.
    pub policies: u64,
    /// Observations ignored: their agent index is [`MAX_AGENTS`](egodrive_ipc::MAX_AGENTS) or more.
    pub ignored: u64,
}
