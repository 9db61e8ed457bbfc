//! # egodrive-node
//!
//! The deployed runtime behind iceoryx2 (issue #7): waits for each agent's
//! [`ObservationV1`], runs [`Runtime::step`] on it, publishes the [`CommandV1`], and takes new
//! weights from the policy service between steps. The same `step` that runs on the ECU.
//!
//! - With [`NoiseSource::Trainer`] it acts in sampled mode with the trainer's draws
//!   ([`NoiseV1`]) on the observation's own clock, so a training run over the transport gives
//!   the in-process run's experience bit for bit; with [`NoiseSource::Deterministic`] (a HIL
//!   rig) it acts on the mean at once, the observation's age measured since it arrived.
//! - Watchdog: a WaitSet deadline. When no observation arrived within [`NodeOptions::deadline`]
//!   (and none is waiting for its noise), the node publishes, for every agent it has seen, the
//!   runtime's minimum-risk manoeuvre for the last observation (the cage's stale-input rule),
//!   flagged [`COMMAND_WATCHDOG`]; it repeats each deadline until observations return.
//! - Peers killed with SIGKILL are cleaned from the domain at start-up ([`Services::open`]).

#![warn(missing_docs)]

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use egodrive_ipc::payload::COMMAND_WATCHDOG;
use egodrive_ipc::{
    CommandV1, Domain, Frame, Ipc, IpcError, NoiseV1, ObservationV1, PolicyHeaderV1, Role, RuntimeSettings, Services,
    WaitMode, Wake,
};
use egodrive_runtime::{LoadError, Mode, Runtime, RuntimeConfig, Status};
use egodrive_shared::weights::AlignedBytes;
use egodrive_shared::{Command, Observation};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

/// Where the node's sampling noise comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoiseSource {
    /// No noise: the policy's mean (deployment, HIL).
    Deterministic,
    /// The trainer's draws, one [`NoiseV1`] per agent and step (training).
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
}

impl NodeOptions {
    /// Defaults for `domain`: blocking, 200 ms deadline, deterministic.
    pub fn new(domain: Domain) -> Self {
        Self {
            domain,
            wait: WaitMode::Blocking,
            deadline: Duration::from_millis(200),
            noise: NoiseSource::Deterministic,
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
}

fn iox<E: std::error::Error + Send + Sync + 'static>(what: &'static str) -> impl FnOnce(E) -> NodeError {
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
}

/// The decision function the node serves: the runtime, or a stand-in for benches.
pub trait Stepper {
    /// One decision (see [`Runtime::step`]).
    fn step(&mut self, obs: &Observation, mode: Mode, now_ns: u64, cmd: &mut Command) -> Status;
    /// The oldest observation age the stepper accepts, ns (the watchdog steps past it).
    fn max_age_ns(&self) -> u64;
}

/// The runtime with its observation-age limit.
pub struct RuntimeStepper<'w> {
    /// The runtime.
    pub runtime: Runtime<'w>,
    /// `SafetyLimits::max_observation_age` in ns.
    pub max_age_ns: u64,
}

impl Stepper for RuntimeStepper<'_> {
    fn step(&mut self, obs: &Observation, mode: Mode, now_ns: u64, cmd: &mut Command) -> Status {
        self.runtime.step(obs, mode, now_ns, cmd)
    }
    fn max_age_ns(&self) -> u64 {
        self.max_age_ns
    }
}

/// A stepper that only answers the header (the bench's measure of the transport alone).
#[derive(Debug, Default)]
pub struct EchoStepper;

impl Stepper for EchoStepper {
    fn step(&mut self, obs: &Observation, _mode: Mode, _now_ns: u64, cmd: &mut Command) -> Status {
        cmd.header.agent = obs.header.agent;
        cmd.header.sequence = obs.header.sequence;
        cmd.header.timestamp_ns = obs.header.timestamp_ns;
        Status::Nominal
    }
    fn max_age_ns(&self) -> u64 {
        u64::MAX / 4
    }
}

/// The node's ports in its domain.
pub struct NodePorts {
    /// The services (keeps the iceoryx2 node alive).
    pub services: Services,
    observations: Subscriber<Ipc, ObservationV1, ()>,
    noise: Subscriber<Ipc, NoiseV1, ()>,
    policy: Subscriber<Ipc, [u8], PolicyHeaderV1>,
    commands: Publisher<Ipc, CommandV1, ()>,
    wake_sim: Notifier<Ipc>,
    wake_trainer: Notifier<Ipc>,
    listener: Listener<Ipc>,
}

impl NodePorts {
    /// Opens the node's ports in `domain` (cleaning dead peers first).
    pub fn open(domain: &Domain) -> Result<Self, NodeError> {
        let services = Services::open(domain, Role::Node)?;
        Ok(Self {
            observations: services.observations.subscriber_builder().create().map_err(iox("observation subscriber"))?,
            noise: services.noise.subscriber_builder().create().map_err(iox("noise subscriber"))?,
            policy: services.policy.subscriber_builder().create().map_err(iox("policy subscriber"))?,
            commands: services.commands.publisher_builder().create().map_err(iox("command publisher"))?,
            wake_sim: services.wake(Wake::Sim).notifier_builder().create().map_err(iox("sim notifier"))?,
            wake_trainer: services.wake(Wake::Trainer).notifier_builder().create().map_err(iox("trainer notifier"))?,
            listener: services.wake(Wake::Node).listener_builder().create().map_err(iox("node listener"))?,
            services,
        })
    }
}

/// Per-agent state kept across policies.
#[derive(Default)]
pub struct NodeState {
    reset_id: u32,
    pending: Vec<Option<(Box<ObservationV1>, Instant)>>,
    noise: Vec<Option<NoiseV1>>,
    last: Vec<Option<(Box<ObservationV1>, Instant)>>,
    last_obs_at: Option<Instant>,
    last_watchdog: Option<Instant>,
    /// Counters.
    pub stats: NodeStats,
}

impl NodeState {
    fn slot<T>(v: &mut Vec<Option<T>>, i: usize) -> &mut Option<T> {
        if v.len() <= i {
            v.resize_with(i + 1, || None);
        }
        &mut v[i]
    }
}

/// Why [`serve_policy`] returned.
pub enum Exit {
    /// `stop` was set.
    Stopped,
    /// New weights arrived (header, slice).
    NewPolicy(PolicyHeaderV1, Vec<u8>),
}

/// Serves with `stepper` (the policy `policy_seq`) until new weights arrive or `stop` is set.
pub fn serve_policy<S: Stepper>(
    ports: &NodePorts,
    stepper: &mut S,
    policy_seq: u64,
    state: &mut NodeState,
    opts: &NodeOptions,
    stop: &AtomicBool,
) -> Result<Exit, NodeError> {
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(iox("waitset"))?;
    let guard = waitset.attach_deadline(&ports.listener, opts.deadline).map_err(iox("waitset deadline"))?;
    let blocking = opts.wait == WaitMode::Blocking;
    let mut cmd = Command::default();
    while !stop.load(Ordering::Relaxed) {
        // Weights change between steps only.
        if let Some(s) = ports.policy.receive().map_err(iox("policy receive"))? {
            return Ok(Exit::NewPolicy(*s.user_header(), s.payload().to_vec()));
        }
        while let Some(s) = ports.observations.receive().map_err(iox("observation receive"))? {
            let o: &ObservationV1 = s.payload();
            if o.frame.reset_id != state.reset_id {
                state.reset_id = o.frame.reset_id;
                state.pending.iter_mut().for_each(|p| *p = None);
            }
            let now = Instant::now();
            *NodeState::slot(&mut state.pending, o.frame.agent as usize) = Some((Box::new(o.clone()), now));
            state.last_obs_at = Some(now);
        }
        while let Some(s) = ports.noise.receive().map_err(iox("noise receive"))? {
            let z: NoiseV1 = *s.payload();
            *NodeState::slot(&mut state.noise, z.frame.agent as usize) = Some(z);
        }
        let mut acted = false;
        let mut waiting = false;
        for i in 0..state.pending.len() {
            let Some((o, at)) = &state.pending[i] else { continue };
            let (mode, now_ns) = match opts.noise {
                NoiseSource::Deterministic => {
                    (Mode::Deterministic, o.observation.header.timestamp_ns + at.elapsed().as_nanos() as u64)
                }
                NoiseSource::Trainer => match state.noise.get(i).copied().flatten() {
                    Some(z) if z.frame == o.frame => (Mode::Sampled(z.noise), o.observation.header.timestamp_ns),
                    _ => {
                        waiting = true;
                        continue;
                    }
                },
            };
            stepper.step(&o.observation, mode, now_ns, &mut cmd);
            publish(&ports.commands, o.frame, policy_seq, 0, &cmd)?;
            state.stats.commands += 1;
            acted = true;
            let done = state.pending[i].take();
            *NodeState::slot(&mut state.last, i) = done;
        }
        if acted && blocking {
            let _ = ports.wake_sim.notify();
            let _ = ports.wake_trainer.notify();
        }
        // Watchdog: no observation within the deadline and nothing left to answer.
        let starved = state.last_obs_at.is_some_and(|t| t.elapsed() >= opts.deadline);
        let due = state.last_watchdog.is_none_or(|t| t.elapsed() >= opts.deadline);
        if starved && due && !waiting && !acted {
            let margin = stepper.max_age_ns().saturating_add(1);
            for (o, at) in state.last.iter().flatten() {
                let now_ns = o.observation.header.timestamp_ns.saturating_add(margin + at.elapsed().as_nanos() as u64);
                stepper.step(&o.observation, Mode::Deterministic, now_ns, &mut cmd);
                publish(&ports.commands, o.frame, policy_seq, COMMAND_WATCHDOG, &cmd)?;
                state.stats.watchdog += 1;
            }
            log::debug!("watchdog: no observation for {:?}, minimum-risk manoeuvre published", opts.deadline);
            state.last_watchdog = Some(Instant::now());
            if blocking {
                let _ = ports.wake_sim.notify();
            }
        }
        if !acted {
            if blocking {
                waitset
                    .wait_and_process_once_with_timeout(
                        |id| {
                            if id.has_event_from(&guard) {
                                let _ = ports.listener.try_wait(|_| {});
                            }
                            CallbackProgression::Stop
                        },
                        opts.deadline,
                    )
                    .map_err(iox("waitset wait"))?;
            } else {
                core::hint::spin_loop();
            }
        }
    }
    Ok(Exit::Stopped)
}

fn publish(
    publisher: &Publisher<Ipc, CommandV1, ()>,
    frame: Frame,
    policy_seq: u64,
    flags: u32,
    cmd: &Command,
) -> Result<(), NodeError> {
    let sample = publisher.loan_uninit().map_err(iox("command loan"))?;
    let sample = sample.write_payload(CommandV1 { frame, policy_seq, flags, reserved: 0, command: *cmd });
    sample.send().map_err(iox("command send"))?;
    Ok(())
}

fn runtime_config(s: &RuntimeSettings) -> RuntimeConfig {
    RuntimeConfig { trajectory: s.trajectory, limits: s.limits, camera: s.camera }
}

/// Runs the node: serves `initial` weights (sequence 0) if given, otherwise waits for the
/// policy service; takes every new policy between steps; returns when `stop` is set.
pub fn run(
    opts: &NodeOptions,
    initial: Option<(Vec<u8>, RuntimeSettings)>,
    stop: &AtomicBool,
) -> Result<NodeStats, NodeError> {
    let ports = NodePorts::open(&opts.domain)?;
    let mut state = NodeState::default();
    let mut current: Option<(Vec<u8>, RuntimeSettings, u64)> = initial.map(|(w, s)| (w, s, 0));
    let mut good: Option<(Vec<u8>, RuntimeSettings, u64)> = None;
    log::info!("node up in domain {} ({:?}, {:?})", opts.domain, opts.wait, opts.noise);
    while !stop.load(Ordering::Relaxed) {
        let Some((bytes, settings, seq)) = current.take() else {
            match ports.policy.receive().map_err(iox("policy receive"))? {
                Some(s) => current = take_policy(s.user_header(), s.payload()),
                None => {
                    let _ = ports.listener.timed_wait(|_| {}, Duration::from_millis(10));
                }
            }
            continue;
        };
        let aligned = AlignedBytes::from_slice(&bytes);
        let runtime = match Runtime::new(aligned.as_bytes(), runtime_config(&settings)) {
            Ok(rt) => rt,
            Err(e) if good.is_none() && seq == 0 => return Err(NodeError::Policy(e)),
            Err(e) => {
                log::error!("policy {seq} refused ({e}); keeping the previous one");
                current = good.clone();
                continue;
            }
        };
        state.stats.policies += 1;
        let max_age_ns = (f64::from(settings.limits.max_observation_age) * 1e9) as u64;
        let mut stepper = RuntimeStepper { runtime, max_age_ns };
        let exit = serve_policy(&ports, &mut stepper, seq, &mut state, opts, stop)?;
        good = Some((bytes, settings, seq));
        match exit {
            Exit::Stopped => break,
            Exit::NewPolicy(h, slice) => current = take_policy(&h, &slice).or_else(|| good.clone()),
        }
    }
    Ok(state.stats)
}

fn take_policy(h: &PolicyHeaderV1, slice: &[u8]) -> Option<(Vec<u8>, RuntimeSettings, u64)> {
    match egodrive_ipc::split_policy(h, slice) {
        Ok((w, s)) => Some((w.to_vec(), s, h.policy_seq)),
        Err(e) => {
            log::error!("policy {} malformed: {e}", h.policy_seq);
            None
        }
    }
}
