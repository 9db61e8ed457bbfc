//! # egodrive-ipc
//!
//! The iceoryx2 transport between the simulator (`egodrive-sim serve`), the runtime node
//! (`egodrive-node`) and the trainer (`egodrive-hpo train --transport ipc`), so the code that
//! drives a hardware-in-the-loop rig is the code of the training loop (DESIGN §1).
//!
//! - [`payload`]: the versioned `#[repr(C)]` envelopes and their type names and layouts;
//! - [`Domain`]: the iceoryx2 prefix that keeps training runs and HIL rigs on one host apart;
//! - [`Services`]: every service of a domain, opened with the same settings by every side;
//! - [`peers`]: who is alive in a domain, and the cleanup of dead processes' resources;
//! - [`shutdown`]: SIGINT and SIGTERM as an orderly stop of the serving binaries.
//!
//! ```
//! use egodrive_ipc::{Domain, Role, Services};
//! let domain: Domain = "doc-example".parse().unwrap();
//! let services = Services::open(&domain, Role::Observer).unwrap();
//! assert!(services.observations.subscriber_builder().create().is_ok());
//! ```
#![warn(missing_docs)]

pub mod payload;
pub mod peers;
pub mod shutdown;

use core::fmt;
use core::str::FromStr;

/// What the runtime must be configured with besides its weights; travels with every policy
/// so the node runs exactly the trainer's runtime.
pub use egodrive_shared::RuntimeSettings;
use iceoryx2::node::Node;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};

pub use payload::{
    CommandV1, ControlV1, Frame, NoiseV1, ObservationV1, PolicyHeaderV1, RawFrameV1, RawReplyV1, StepResultV1,
};

/// The iceoryx2 service flavour used throughout: inter-process, shared memory.
pub type Ipc = ipc::Service;

/// Most agents one domain carries (sizes the subscriber buffers).
pub const MAX_AGENTS: usize = 32;

/// Why a transport operation failed.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// A domain name was empty, too long, or had a character outside `[A-Za-z0-9_-]`.
    #[error("invalid domain {name:?}: use 1 to 32 of [A-Za-z0-9_-]")]
    InvalidDomain {
        /// The rejected name.
        name: String,
    },
    /// iceoryx2 refused to create or open something.
    #[error("iceoryx2: {what}: {source}")]
    Iceoryx {
        /// What was being created or opened.
        what: &'static str,
        /// iceoryx2's error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A policy slice did not split into weight file and settings as its header said.
    #[error("policy message of {len} bytes does not hold the {weights} + {config} bytes its header declares")]
    PolicyLayout {
        /// Slice length.
        len: usize,
        /// Declared weight-file length.
        weights: u64,
        /// Declared settings length.
        config: u64,
    },
    /// The runtime settings in a policy message did not decode.
    #[error("runtime settings: {0}")]
    Settings(#[from] postcard::Error),
    /// No peer answered within the timeout.
    #[error("timed out after {seconds:.1} s waiting for {what}")]
    Timeout {
        /// What was awaited.
        what: &'static str,
        /// The timeout.
        seconds: f64,
    },
    /// A peer answered with the wrong policy (the weights did not reach it).
    #[error("agent {agent} acted with policy {got}, expected {expected}")]
    PolicyMismatch {
        /// Agent.
        agent: u32,
        /// Policy sequence number in its command.
        got: u64,
        /// The policy last sent.
        expected: u64,
    },
    /// A signal handler could not be registered.
    #[error("registering the handler of signal {signal}: {source}")]
    Signal {
        /// The signal number.
        signal: i32,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// A peer process exited.
    #[error("{what} exited: {status}")]
    PeerExited {
        /// Which peer.
        what: &'static str,
        /// Its exit status.
        status: String,
    },
}

/// Shorthand for mapping any iceoryx2 error into [`IpcError::Iceoryx`].
pub(crate) fn iox<E: std::error::Error + Send + Sync + 'static>(what: &'static str) -> impl FnOnce(E) -> IpcError {
    move |e| IpcError::Iceoryx { what, source: Box::new(e) }
}

/// Result alias of this crate.
pub type Result<T, E = IpcError> = core::result::Result<T, E>;

/// A validated domain name: every iceoryx2 resource of the domain (nodes, services, shared
/// memory, event sockets) carries the prefix `egd_<name>_`, so two domains on one host never
/// see each other's services, and a cleanup of one never touches another.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Domain(String);

impl Domain {
    /// The name.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The iceoryx2 config of this domain (the global config with the domain's prefix).
    pub fn config(&self) -> Result<Config> {
        let mut config = Config::default();
        config.global.prefix = FileName::new(format!("egd_{}_", self.0).as_bytes()).map_err(iox("domain prefix"))?;
        Ok(config)
    }
}

impl Default for Domain {
    fn default() -> Self {
        Domain("default".into())
    }
}

impl FromStr for Domain {
    type Err = IpcError;

    fn from_str(s: &str) -> Result<Self> {
        let ok =
            !s.is_empty() && s.len() <= 32 && s.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
        if ok { Ok(Domain(s.into())) } else { Err(IpcError::InvalidDomain { name: s.into() }) }
    }
}

impl fmt::Display for Domain {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// Which process a [`Services`] belongs to: names its iceoryx2 node, so peers can find it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// `egodrive-sim serve`.
    Sim,
    /// `egodrive-node`.
    Node,
    /// The trainer's rollout.
    Trainer,
    /// Anything else (tools, benches, tests).
    Observer,
}

impl Role {
    /// The iceoryx2 node name of the role. Logs and [`peers::alive`] use it; no peer depends
    /// on it: a process's role is the ports it holds (`payload`'s module docs).
    pub fn node_name(self) -> &'static str {
        match self {
            Role::Sim => "egodrive-sim",
            Role::Node => "egodrive-node",
            Role::Trainer => "egodrive-trainer",
            Role::Observer => "egodrive-observer",
        }
    }
}

/// How a process waits for its peers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitMode {
    /// Sleep on iceoryx2 events (low CPU; a wake-up costs tens of µs).
    Blocking,
    /// Spin on the subscribers (one core busy; µs latency); no events are sent.
    BusyPoll,
}

/// Which process an event wakes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// New commands or a control request for the simulator.
    Sim,
    /// New observations, noise or weights for the node.
    Node,
    /// New commands, step results or observations for the trainer.
    Trainer,
}

type PubSub<T> = publish_subscribe::PortFactory<Ipc, T, ()>;

/// Every service of one domain, opened (or created) with the one set of settings all sides
/// share: subscriber buffers of 4 × [`MAX_AGENTS`] samples so a lock-step participant, which
/// drains every step, never loses a sample; safe overflow on, so a slow observer (a Python
/// monitor) drops its own oldest samples instead of blocking the loop; a history of
/// [`MAX_AGENTS`] samples on observations and noise and of 1 on the policy service, so a
/// process that connects late (a restarted node) still gets the current step and weights
/// (delivered when the publisher next updates its connections, which the publishers here do
/// while they wait).
#[derive(Debug)]
pub struct Services {
    /// The process's iceoryx2 node (named after its [`Role`]).
    pub node: Node<Ipc>,
    /// `egodrive/observation`: [`ObservationV1`], sim → node, trainer.
    pub observations: PubSub<ObservationV1>,
    /// `egodrive/command`: [`CommandV1`], node → sim, trainer.
    pub commands: PubSub<CommandV1>,
    /// `egodrive/noise`: [`NoiseV1`], trainer → node.
    pub noise: PubSub<NoiseV1>,
    /// `egodrive/step`: [`StepResultV1`], sim → trainer.
    pub steps: PubSub<StepResultV1>,
    /// `egodrive/control`: [`ControlV1`], trainer → sim.
    pub control: PubSub<ControlV1>,
    /// `egodrive/policy`: `[u8]` with [`PolicyHeaderV1`], trainer → node.
    pub policy: publish_subscribe::PortFactory<Ipc, [u8], PolicyHeaderV1>,
    /// `egodrive/wake/sim`, `egodrive/wake/node`, `egodrive/wake/trainer`: events.
    pub wake: [event::PortFactory<Ipc>; 3],
}

/// The subscriber buffer of every sample service.
pub const BUFFER: usize = 4 * MAX_AGENTS;

impl Services {
    /// Creates this process's node in `domain` (after removing dead peers' stale resources)
    /// and opens every service.
    pub fn open(domain: &Domain, role: Role) -> Result<Self> {
        let config = domain.config()?;
        peers::cleanup_dead(&config);
        let name = NodeName::new(role.node_name()).map_err(iox("node name"))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(iox("node"))?;
        let observations = pubsub::<ObservationV1>(&node, "egodrive/observation", MAX_AGENTS)?;
        let commands = pubsub::<CommandV1>(&node, "egodrive/command", 0)?;
        let noise = pubsub::<NoiseV1>(&node, "egodrive/noise", MAX_AGENTS)?;
        let steps = pubsub::<StepResultV1>(&node, "egodrive/step", 0)?;
        let control = pubsub::<ControlV1>(&node, "egodrive/control", 0)?;
        let policy = node
            .service_builder(&service_name("egodrive/policy")?)
            .publish_subscribe::<[u8]>()
            .user_header::<PolicyHeaderV1>()
            .history_size(1)
            .subscriber_max_buffer_size(2)
            .enable_safe_overflow(true)
            .max_publishers(4)
            .max_subscribers(8)
            .max_nodes(16)
            .open_or_create()
            .map_err(iox("service egodrive/policy"))?;
        let wake = [
            wake_event(&node, "egodrive/wake/sim")?,
            wake_event(&node, "egodrive/wake/node")?,
            wake_event(&node, "egodrive/wake/trainer")?,
        ];
        Ok(Self { node, observations, commands, noise, steps, control, policy, wake })
    }

    /// The event service that wakes `who`.
    pub fn wake(&self, who: Wake) -> &event::PortFactory<Ipc> {
        &self.wake[who as usize]
    }
}

fn service_name(name: &str) -> Result<ServiceName> {
    ServiceName::new(name).map_err(iox("service name"))
}

fn pubsub<T: core::fmt::Debug + ZeroCopySend>(
    node: &Node<Ipc>,
    name: &'static str,
    history: usize,
) -> Result<PubSub<T>> {
    node.service_builder(&service_name(name)?)
        .publish_subscribe::<T>()
        .history_size(history)
        .subscriber_max_buffer_size(BUFFER)
        .subscriber_max_borrowed_samples(4)
        .enable_safe_overflow(true)
        .max_publishers(4)
        .max_subscribers(8)
        .max_nodes(16)
        .open_or_create()
        .map_err(|e| IpcError::Iceoryx { what: name, source: Box::new(e) })
}

fn wake_event(node: &Node<Ipc>, name: &'static str) -> Result<event::PortFactory<Ipc>> {
    node.service_builder(&service_name(name)?)
        .event()
        .max_notifiers(8)
        .max_listeners(4)
        .max_nodes(16)
        .open_or_create()
        .map_err(|e| IpcError::Iceoryx { what: name, source: Box::new(e) })
}

/// Splits a policy message into weight file and runtime settings.
pub fn split_policy<'a>(header: &PolicyHeaderV1, slice: &'a [u8]) -> Result<(&'a [u8], RuntimeSettings)> {
    let bad = || IpcError::PolicyLayout { len: slice.len(), weights: header.weights_len, config: header.config_len };
    let w = usize::try_from(header.weights_len).map_err(|_| bad())?;
    let c = usize::try_from(header.config_len).map_err(|_| bad())?;
    if w.checked_add(c) != Some(slice.len()) {
        return Err(bad());
    }
    let (weights, settings) = slice.split_at(w);
    Ok((weights, postcard::from_bytes(settings)?))
}

/// Encodes a policy message's slice: the weight file followed by the settings.
pub fn join_policy(weights: &[u8], settings: &RuntimeSettings) -> Result<(Vec<u8>, u64)> {
    let config = postcard::to_allocvec(settings)?;
    let mut bytes = Vec::with_capacity(weights.len() + config.len());
    bytes.extend_from_slice(weights);
    bytes.extend_from_slice(&config);
    Ok((bytes, config.len() as u64))
}
