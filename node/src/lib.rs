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
//! - Zero copy: `step` reads the observation where it lies in shared memory and writes the
//!   command into a loaned sample; nothing is allocated or copied per step in the common case
//!   ([`serve_policy`] says when an observation is copied). `examples/hil_bench.rs` measures
//!   the round trip beside raw iceoryx2.

#![warn(missing_docs)]

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use egodrive_ipc::payload::{COMMAND_WATCHDOG, NOISE_CHOICE};
use egodrive_ipc::{
    CommandV1, Domain, Frame, Ipc, IpcError, MAX_AGENTS, NoiseV1, ObservationV1, PolicyHeaderV1, Role, RuntimeSettings,
    Services, WaitMode, Wake,
};
use egodrive_runtime::{LoadError, Mode, Runtime, RuntimeConfig, Status};
use egodrive_shared::dims::IMAGE_LEN;
use egodrive_shared::weights::AlignedBytes;
use egodrive_shared::{Command, EgoState, Observation, SegmentationImage};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;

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
    /// Observations ignored: their agent index is [`MAX_AGENTS`] or more.
    pub ignored: u64,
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

/// An observation sample, borrowed from the subscriber (shared memory).
type ObservationSample = Sample<Ipc, ObservationV1, ()>;

/// One agent's buffers, allocated when the agent is first seen and reused every step.
struct AgentSlot {
    /// Arrival of the unanswered observation in `pending`; `None` when there is none.
    pending_at: Option<Instant>,
    /// An observation kept past its sample: it waits for its noise, or another sample was
    /// queued behind it when it was received (the newest for the agent wins).
    pending: Box<ObservationV1>,
    /// The trainer's latest draws for this agent.
    noise: Option<NoiseV1>,
    /// Arrival of the last answered observation; `None` before the first.
    last_at: Option<Instant>,
    /// The last answered observation, for the watchdog's minimum-risk manoeuvre (while
    /// [`NodeState::answered`] holds this agent's sample, that sample is the newer one).
    last: Box<ObservationV1>,
}

impl AgentSlot {
    fn new() -> Self {
        let blank = || {
            let image = SegmentationImage { pixels: [0; IMAGE_LEN] };
            Box::new(ObservationV1 {
                frame: Frame::default(),
                observation: Observation::new(0, 0, 0, EgoState::default(), image),
            })
        };
        Self { pending_at: None, pending: blank(), noise: None, last_at: None, last: blank() }
    }

    /// The sampled mode of the trainer's draws for `obs`, if they came.
    fn draws_for(&self, obs: &ObservationV1) -> Option<Mode> {
        self.noise.filter(|z| z.frame == obs.frame).map(|z| match z.flags & NOISE_CHOICE {
            0 => Mode::Sampled(z.noise),
            _ => Mode::SampledChoice { noise: z.noise, choice: z.choice },
        })
    }
}

/// Per-agent state kept across policies.
#[derive(Default)]
pub struct NodeState {
    reset_id: u32,
    /// Indexed by agent, [`MAX_AGENTS`] long once the first observation arrived.
    agents: Vec<Option<AgentSlot>>,
    /// Agents with a pending observation.
    pending: usize,
    /// The sample answered last in place, still borrowed (one of the subscriber's borrowed
    /// samples; iceoryx2 keeps a sample valid after its publisher is gone): it is its
    /// agent's last observation until that agent's next one is answered (then it is simply
    /// dropped). It is copied into its slot only when another agent's sample takes its place
    /// or the watchdog fires. So a one-agent rig never copies an observation, nor does a
    /// many-agent one for the agent whose sample is the last of each drain.
    answered: Option<ObservationSample>,
    last_obs_at: Option<Instant>,
    last_watchdog: Option<Instant>,
    /// Counters.
    pub stats: NodeStats,
}

impl NodeState {
    /// The slot of `agent`, created on first sight (of its observation or its noise);
    /// `None` for an agent index the domain cannot carry (≥ [`MAX_AGENTS`]).
    fn slot(&mut self, agent: u32) -> Option<&mut AgentSlot> {
        let i = agent as usize;
        if i >= MAX_AGENTS {
            return None;
        }
        if self.agents.is_empty() {
            self.agents.resize_with(MAX_AGENTS, || None);
        }
        Some(self.agents[i].get_or_insert_with(AgentSlot::new))
    }

    /// Whether `obs` can be answered now, and how: `None` while its noise is missing.
    fn mode_for(&self, obs: &ObservationV1, noise: NoiseSource) -> Option<Mode> {
        match noise {
            NoiseSource::Deterministic => Some(Mode::Deterministic),
            NoiseSource::Trainer => self.agents.get(obs.frame.agent as usize)?.as_ref()?.draws_for(obs),
        }
    }

    /// Keeps a copy of `obs` as its agent's pending observation (replacing an older one).
    fn stash(&mut self, obs: &ObservationV1) {
        let Some(slot) = self.slot(obs.frame.agent) else { return };
        slot.pending.copy_from(obs);
        let now = Instant::now();
        let was_pending = slot.pending_at.replace(now).is_some();
        self.pending += usize::from(!was_pending);
        self.last_obs_at = Some(now);
    }

    /// How long until the watchdog is due (one deadline after both the last observation
    /// and the last stop); `None` before the first observation (or past the clock's range).
    fn watchdog_due_in(&self, deadline: Duration) -> Option<Duration> {
        let last_obs = self.last_obs_at?;
        let from = self.last_watchdog.map_or(last_obs, |w| w.max(last_obs));
        Some(from.checked_add(deadline)?.saturating_duration_since(Instant::now()))
    }

    /// Bookkeeping after `sample`, which `arrived` then, was answered in place (its
    /// command is sent).
    fn answered_in_place(&mut self, sample: ObservationSample, arrived: Instant) {
        self.last_obs_at = Some(arrived);
        let agent = sample.payload().frame.agent;
        if let Some(slot) = self.slot(agent) {
            slot.last_at = Some(arrived);
            // An older pending observation of the agent is superseded.
            if slot.pending_at.take().is_some() {
                self.pending -= 1;
            }
        }
        if let Some(older) = self.answered.replace(sample)
            && older.payload().frame.agent != agent
        {
            self.keep_last(&older);
        }
    }

    /// Copies the borrowed last answered sample into its slot and lets the sample go.
    fn release_answered(&mut self) {
        if let Some(sample) = self.answered.take() {
            self.keep_last(&sample);
        }
    }

    fn keep_last(&mut self, sample: &ObservationSample) {
        if let Some(slot) = self.slot(sample.payload().frame.agent) {
            slot.last.copy_from(sample.payload());
        }
    }

    /// Drops every pending observation (a reset began).
    fn clear_pending(&mut self) {
        for slot in self.agents.iter_mut().flatten() {
            slot.pending_at = None;
        }
        self.pending = 0;
    }
}

/// Why [`serve_policy`] returned.
pub enum Exit {
    /// `stop` was set.
    Stopped,
    /// New weights arrived (header, slice).
    NewPolicy(PolicyHeaderV1, Vec<u8>),
}

/// In busy-poll mode the idle work (the watchdog's clock, the policy service) runs once per
/// this many empty polls, not on every one (they are well under a µs apart; the deadline is
/// ms).
const IDLE_POLLS: u32 = 64;

/// Serves with `stepper` (the policy `policy_seq`) until new weights arrive or `stop` is set.
///
/// The hot path allocates nothing and copies no observation: the newest observation of a
/// drain is stepped where it lies, in the subscriber's shared-memory sample, and the command
/// is written in place into a loaned sample and sent. An observation is copied (into
/// buffers allocated once per agent) only when it cannot be answered at once: another sample
/// is queued behind it (so under overload only each agent's newest is answered), or its
/// noise has not come yet; and the watchdog's copy of the last observation is taken only
/// when another agent's observation is answered after it, or the watchdog fires. The
/// policy service is read before every step that follows new input, so a policy published
/// before an observation (or before its noise) acts on it.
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
    let trainer = opts.noise == NoiseSource::Trainer;
    let mut idle_polls = 0u32;
    while !stop.load(Ordering::Relaxed) {
        // Noise first, so an observation whose draws are here already is answered in place.
        if trainer {
            while let Some(s) = ports.noise.receive().map_err(iox("noise receive"))? {
                let z: &NoiseV1 = s.payload();
                if let Some(slot) = state.slot(z.frame.agent) {
                    slot.noise = Some(*z);
                }
            }
        }
        let mut acted = false;
        let mut policy_checked = false;
        // One sample of look-ahead: a sample with another queued behind it is stashed, the
        // last one of the drain is answered where it lies.
        let mut current: Option<ObservationSample> = None;
        loop {
            let next = ports.observations.receive().map_err(iox("observation receive"))?;
            if let Some(s) = current.take() {
                match next.is_none().then(|| state.mode_for(s.payload(), opts.noise)).flatten() {
                    None => state.stash(s.payload()),
                    Some(mode) => {
                        if !policy_checked {
                            policy_checked = true;
                            if let Some(exit) = new_policy(ports)? {
                                state.stash(s.payload());
                                return Ok(exit);
                            }
                        }
                        let o = s.payload();
                        // Its age since arrival is the fraction of a µs since `receive`: zero.
                        let arrived = Instant::now();
                        answer(&ports.commands, stepper, o, mode, o.observation.header.timestamp_ns, policy_seq, 0)?;
                        state.stats.commands += 1;
                        acted = true;
                        state.answered_in_place(s, arrived);
                    }
                }
            }
            let Some(s) = next else { break };
            let frame = s.payload().frame;
            if frame.agent as usize >= MAX_AGENTS {
                state.stats.ignored += 1;
                continue;
            }
            if frame.reset_id != state.reset_id {
                state.reset_id = frame.reset_id;
                state.clear_pending();
            }
            current = Some(s);
        }
        // Observations kept for their noise, or stashed behind another sample.
        let mut waiting = false;
        if state.pending > 0 {
            for i in 0..state.agents.len() {
                let Some(slot) = state.agents[i].as_mut() else { continue };
                let Some(at) = slot.pending_at else { continue };
                let (mode, now_ns) = match opts.noise {
                    NoiseSource::Deterministic => (
                        Mode::Deterministic,
                        slot.pending.observation.header.timestamp_ns + at.elapsed().as_nanos() as u64,
                    ),
                    NoiseSource::Trainer => match slot.draws_for(&slot.pending) {
                        Some(mode) => (mode, slot.pending.observation.header.timestamp_ns),
                        None => {
                            waiting = true;
                            continue;
                        }
                    },
                };
                if !policy_checked {
                    policy_checked = true;
                    if let Some(exit) = new_policy(ports)? {
                        return Ok(exit);
                    }
                }
                answer(&ports.commands, stepper, &slot.pending, mode, now_ns, policy_seq, 0)?;
                state.stats.commands += 1;
                acted = true;
                // The answered observation becomes the agent's last (a swap, no copy); a
                // borrowed sample of the agent is older.
                core::mem::swap(&mut slot.pending, &mut slot.last);
                slot.last_at = slot.pending_at.take();
                state.pending -= 1;
                if state.answered.as_ref().is_some_and(|s| s.payload().frame.agent as usize == i) {
                    state.answered = None;
                }
            }
        }
        if acted {
            if blocking {
                let _ = ports.wake_sim.notify();
                let _ = ports.wake_trainer.notify();
            }
            idle_polls = 0;
            continue;
        }
        // Idle: take weights that came while nothing was to be answered, and run the
        // watchdog (in busy-poll mode once per `IDLE_POLLS` polls).
        idle_polls = idle_polls.wrapping_add(1);
        if blocking || idle_polls.is_multiple_of(IDLE_POLLS) {
            if let Some(exit) = new_policy(ports)? {
                return Ok(exit);
            }
            if !waiting {
                watchdog(ports, stepper, policy_seq, state, opts)?;
            }
        }
        if blocking {
            // Until the watchdog is due (at least 1 ms: a wake-up a little early then waits
            // the rest instead of a whole deadline), or a deadline while noise is awaited.
            let timeout = match state.watchdog_due_in(opts.deadline) {
                Some(due) if !waiting => due.max(Duration::from_millis(1)),
                _ => opts.deadline,
            };
            waitset
                .wait_and_process_once_with_timeout(
                    |id| {
                        if id.has_event_from(&guard) {
                            let _ = ports.listener.try_wait(|_| {});
                        }
                        CallbackProgression::Stop
                    },
                    timeout,
                )
                .map_err(iox("waitset wait"))?;
        } else {
            core::hint::spin_loop();
        }
    }
    state.release_answered();
    Ok(Exit::Stopped)
}

/// The next policy message, if one came.
fn new_policy(ports: &NodePorts) -> Result<Option<Exit>, NodeError> {
    Ok(ports
        .policy
        .receive()
        .map_err(iox("policy receive"))?
        .map(|s| Exit::NewPolicy(*s.user_header(), s.payload().to_vec())))
}

/// Watchdog: no observation within the deadline, none waiting for its noise, and the last
/// stop one deadline ago or more: the minimum-risk manoeuvre for every agent seen.
fn watchdog<S: Stepper>(
    ports: &NodePorts,
    stepper: &mut S,
    policy_seq: u64,
    state: &mut NodeState,
    opts: &NodeOptions,
) -> Result<(), NodeError> {
    let starved = state.last_obs_at.is_some_and(|t| t.elapsed() >= opts.deadline);
    let due = state.last_watchdog.is_none_or(|t| t.elapsed() >= opts.deadline);
    if !(starved && due) {
        return Ok(());
    }
    state.release_answered();
    let margin = stepper.max_age_ns().saturating_add(1);
    for slot in state.agents.iter().flatten() {
        let Some(at) = slot.last_at else { continue };
        let now_ns = slot.last.observation.header.timestamp_ns.saturating_add(margin + at.elapsed().as_nanos() as u64);
        answer(&ports.commands, stepper, &slot.last, Mode::Deterministic, now_ns, policy_seq, COMMAND_WATCHDOG)?;
        state.stats.watchdog += 1;
    }
    log::debug!("watchdog: no observation for {:?}, minimum-risk manoeuvre published", opts.deadline);
    state.last_watchdog = Some(Instant::now());
    if opts.wait == WaitMode::Blocking {
        let _ = ports.wake_sim.notify();
    }
    Ok(())
}

/// Steps `obs` into a loaned command sample, in place in shared memory, and sends it.
fn answer<S: Stepper>(
    commands: &Publisher<Ipc, CommandV1, ()>,
    stepper: &mut S,
    obs: &ObservationV1,
    mode: Mode,
    now_ns: u64,
    policy_seq: u64,
    flags: u32,
) -> Result<(), NodeError> {
    let sample = commands.loan_uninit().map_err(iox("command loan"))?;
    let mut sample = sample.write_payload(CommandV1 {
        frame: obs.frame,
        policy_seq,
        flags,
        reserved: 0,
        command: Command::default(),
    });
    stepper.step(&obs.observation, mode, now_ns, &mut sample.payload_mut().command);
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
