//! [`IpcRollout`]: experience from `egodrive-sim serve` and `egodrive-node` over iceoryx2.
//!
//! Per decision the trainer publishes each agent's standard-normal draws ([`NoiseV1`]); the
//! node acts with them in sampled mode on the observation the simulator published, the
//! simulator (lock-step) steps once every command is in and publishes the step results and
//! the next observations. The trainer reads the same observations, commands and results, so
//! the PPO loop sees exactly what [`InProcess`](crate::InProcess) gives it: the equivalence
//! test compares the per-update metrics bit for bit. The `policy` runtime handed to
//! [`Rollout::act_and_step`] is not used for acting here (the node acts); the trainer uses it
//! for bootstrap values only.

use std::path::PathBuf;
use std::process::{Child, Command as Process, Stdio};
use std::time::{Duration, Instant};

use egodrive_ipc::payload::{COMMAND_WATCHDOG, CONTROL_RESET, NOISE_CHOICE};
use egodrive_ipc::{
    CommandV1, ControlV1, Domain, Frame, Ipc, IpcError, NoiseV1, ObservationV1, PolicyHeaderV1, Role, RuntimeSettings,
    Services, StepResultV1, Wake,
};
use egodrive_runtime::{Mode, Runtime};
use egodrive_shared::dims::ACTION_DIM;
use egodrive_shared::{Command, Observation};
use egodrive_sim::{AgentStep, SimConfig};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;

use crate::rollout::Rollout;

use crate::error::TrainError;
pub use egodrive_ipc::RuntimeSettings as IpcRuntimeSettings;

/// How the trainer reaches the simulator and the node.
#[derive(Debug, Clone)]
pub struct IpcOptions {
    /// The iceoryx2 domain.
    pub domain: Domain,
    /// Start `egodrive-sim serve` and `egodrive-node` (true) or attach to running ones.
    pub spawn: bool,
    /// Folder holding the `egodrive-sim` and `egodrive-node` binaries (default: this
    /// executable's folder, then its parent, which covers `target/<profile>/deps`).
    pub bin_dir: Option<PathBuf>,
    /// How long to wait for any answer before giving up. Default 60 s.
    pub timeout: Duration,
}

impl IpcOptions {
    /// Spawning children in `domain`, 60 s timeout.
    pub fn new(domain: Domain) -> Self {
        Self { domain, spawn: true, bin_dir: None, timeout: Duration::from_secs(60) }
    }
}

fn iox<E: std::error::Error + Send + Sync + 'static>(what: &'static str) -> impl FnOnce(E) -> TrainError {
    move |e| TrainError::Transport(IpcError::Iceoryx { what, source: Box::new(e) })
}

/// Where to find a sibling binary.
pub fn find_binary(dir: Option<&PathBuf>, name: &str) -> PathBuf {
    if let Some(d) = dir {
        return d.join(name);
    }
    let exe = std::env::current_exe().ok();
    for d in exe.iter().flat_map(|e| e.ancestors().skip(1).take(2)) {
        let p = d.join(name);
        if p.is_file() {
            return p;
        }
    }
    PathBuf::from(name)
}

/// Experience over iceoryx2 (see the module docs).
pub struct IpcRollout {
    n: usize,
    settings: RuntimeSettings,
    timeout: Duration,
    children: Vec<(&'static str, Child)>,
    _config_file: Option<PathBuf>,
    observations_sub: Subscriber<Ipc, ObservationV1, ()>,
    commands_sub: Subscriber<Ipc, CommandV1, ()>,
    steps_sub: Subscriber<Ipc, StepResultV1, ()>,
    noise_pub: Publisher<Ipc, NoiseV1, ()>,
    policy_pub: Publisher<Ipc, [u8], PolicyHeaderV1>,
    control_pub: Publisher<Ipc, ControlV1, ()>,
    wake_sim: Notifier<Ipc>,
    wake_node: Notifier<Ipc>,
    listener: Listener<Ipc>,
    reset_id: u32,
    policy_seq: u64,
    frames: Vec<Frame>,
    observations: Vec<Observation>,
    commands: Vec<Command>,
    steps: Vec<AgentStep>,
    services: Services,
}

impl std::fmt::Debug for IpcRollout {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("IpcRollout").field("agents", &self.n).field("reset_id", &self.reset_id).finish_non_exhaustive()
    }
}

impl IpcRollout {
    /// Starts (or attaches to) a simulator serving `sim` and a node running with `settings`.
    pub fn new(sim: &SimConfig, settings: RuntimeSettings, opts: &IpcOptions) -> Result<Self, TrainError> {
        let services = Services::open(&opts.domain, Role::Trainer)?;
        let mut children = vec![];
        let mut config_file = None;
        if opts.spawn {
            let path = std::env::temp_dir().join(format!("egodrive-sim-{}-{}.toml", opts.domain, std::process::id()));
            let text = toml::to_string(sim).map_err(|e| {
                TrainError::Transport(IpcError::Iceoryx { what: "writing the sim config", source: Box::new(e) })
            })?;
            std::fs::write(&path, text).map_err(iox("writing the sim config"))?;
            let d = opts.domain.as_str();
            let sim_bin = find_binary(opts.bin_dir.as_ref(), "egodrive-sim");
            let node_bin = find_binary(opts.bin_dir.as_ref(), "egodrive-node");
            let sim_child = Process::new(&sim_bin)
                .arg("--config")
                .arg(&path)
                .args(["serve", "--domain", d, "--pace", "lock-step"])
                .stdin(Stdio::null())
                .spawn()
                .map_err(iox("starting egodrive-sim"))?;
            children.push(("egodrive-sim", sim_child));
            let node_child = Process::new(&node_bin)
                .args(["--domain", d, "--noise", "trainer", "--deadline-ms", "1000"])
                .stdin(Stdio::null())
                .spawn()
                .map_err(iox("starting egodrive-node"))?;
            children.push(("egodrive-node", node_child));
            config_file = Some(path);
        }
        let n = sim.agents;
        Ok(Self {
            n,
            settings,
            timeout: opts.timeout,
            children,
            _config_file: config_file,
            observations_sub: services
                .observations
                .subscriber_builder()
                .create()
                .map_err(iox("observation subscriber"))?,
            commands_sub: services.commands.subscriber_builder().create().map_err(iox("command subscriber"))?,
            steps_sub: services.steps.subscriber_builder().create().map_err(iox("step subscriber"))?,
            noise_pub: services.noise.publisher_builder().create().map_err(iox("noise publisher"))?,
            policy_pub: services
                .policy
                .publisher_builder()
                .initial_max_slice_len(1 << 16)
                .allocation_strategy(iceoryx2::prelude::AllocationStrategy::PowerOfTwo)
                .create()
                .map_err(iox("policy publisher"))?,
            control_pub: services.control.publisher_builder().create().map_err(iox("control publisher"))?,
            wake_sim: services.wake(Wake::Sim).notifier_builder().create().map_err(iox("sim notifier"))?,
            wake_node: services.wake(Wake::Node).notifier_builder().create().map_err(iox("node notifier"))?,
            listener: services.wake(Wake::Trainer).listener_builder().create().map_err(iox("trainer listener"))?,
            reset_id: 0,
            policy_seq: 0,
            frames: vec![Frame::default(); n],
            observations: vec![],
            commands: vec![Command::default(); n],
            steps: vec![],
            services,
        })
    }

    /// The services of the domain (for tools that watch the run).
    pub fn services(&self) -> &Services {
        &self.services
    }

    fn check_children(&mut self) -> Result<(), TrainError> {
        for (what, child) in &mut self.children {
            if let Ok(Some(status)) = child.try_wait() {
                return Err(IpcError::PeerExited { what, status: status.to_string() }.into());
            }
        }
        Ok(())
    }

    fn wait(&mut self, started: Instant, what: &'static str) -> Result<(), TrainError> {
        // Late subscribers (a node that is still starting) get the policy and the noise
        // from the services' history once the publishers look for new connections.
        let _ = self.policy_pub.update_connections();
        let _ = self.noise_pub.update_connections();
        if started.elapsed() > self.timeout {
            return Err(IpcError::Timeout { what, seconds: self.timeout.as_secs_f64() }.into());
        }
        self.check_children()?;
        let _ = self.listener.timed_wait(|_| {}, Duration::from_millis(5));
        Ok(())
    }

    /// Takes observations of the current reset newer than `after` until every agent has one.
    fn gather_observations(&mut self, after: Option<u64>, resend: Option<ControlV1>) -> Result<(), TrainError> {
        let started = Instant::now();
        let mut sent = Instant::now();
        let mut got: Vec<Option<(Frame, Observation)>> = vec![None; self.n];
        while got.iter().any(Option::is_none) {
            while let Some(s) = self.observations_sub.receive().map_err(iox("observation receive"))? {
                let o: &ObservationV1 = s.payload();
                let f = o.frame;
                if f.reset_id == self.reset_id && after.is_none_or(|t| f.tick > t) && (f.agent as usize) < self.n {
                    got[f.agent as usize] = Some((f, o.observation.clone()));
                }
            }
            if got.iter().any(Option::is_none) {
                // A simulator that is still starting misses a control request: repeat it.
                if let Some(c) = resend.filter(|_| sent.elapsed() > Duration::from_millis(300)) {
                    self.control_pub.send_copy(c).map_err(iox("control send"))?;
                    let _ = self.wake_sim.notify();
                    sent = Instant::now();
                }
                self.wait(started, "observations")?;
            }
        }
        self.observations.clear();
        for (i, g) in got.into_iter().enumerate() {
            let (f, o) = g.unwrap_or_else(|| unreachable!("every agent has an observation"));
            self.frames[i] = f;
            self.observations.push(o);
        }
        Ok(())
    }
}

impl Drop for IpcRollout {
    fn drop(&mut self) {
        for (_, child) in &mut self.children {
            let _ = child.kill();
            let _ = child.wait();
        }
        if let Some(p) = &self._config_file {
            let _ = std::fs::remove_file(p);
        }
    }
}

impl Rollout for IpcRollout {
    fn agents(&self) -> usize {
        self.n
    }

    fn reset(&mut self, seed: u64) -> Result<(), TrainError> {
        // A reset id no sample in flight can carry: this process's id and a counter.
        self.reset_id = (std::process::id() << 8) | ((self.reset_id.wrapping_add(1)) & 0xff).max(1);
        let c = ControlV1 { kind: CONTROL_RESET, reserved: 0, seed, request: u64::from(self.reset_id) };
        self.control_pub.send_copy(c).map_err(iox("control send"))?;
        let _ = self.wake_sim.notify();
        self.gather_observations(None, Some(c))
    }

    fn load_policy(&mut self, weights: &[u8]) -> Result<(), TrainError> {
        self.policy_seq += 1;
        let (bytes, config_len) = egodrive_ipc::join_policy(weights, &self.settings)?;
        let header = PolicyHeaderV1 { policy_seq: self.policy_seq, weights_len: weights.len() as u64, config_len };
        let mut sample = self.policy_pub.loan_slice_uninit(bytes.len()).map_err(iox("policy loan"))?;
        *sample.user_header_mut() = header;
        let sample = sample.write_from_slice(&bytes);
        sample.send().map_err(iox("policy send"))?;
        let _ = self.wake_node.notify();
        Ok(())
    }

    fn observations(&self) -> &[Observation] {
        &self.observations
    }

    fn act_and_step(
        &mut self,
        _policy: &mut Runtime<'_>,
        modes: &[Mode],
    ) -> Result<(&[Command], &[AgentStep]), TrainError> {
        for (frame, mode) in self.frames.iter().zip(modes) {
            // The node answers in sampled mode: the mean is a draw of zeros.
            let (noise, choice, flags) = match *mode {
                Mode::Deterministic => ([0.0; ACTION_DIM], 0.0, 0),
                Mode::Sampled(z) => (z, 0.0, 0),
                Mode::SampledChoice { noise, choice } => (noise, choice, NOISE_CHOICE),
            };
            let draws = NoiseV1 { frame: *frame, noise, choice, flags };
            self.noise_pub.send_copy(draws).map_err(iox("noise send"))?;
        }
        let _ = self.wake_node.notify();
        let tick = self.frames.first().map_or(0, |f| f.tick);
        let started = Instant::now();
        let mut cmds: Vec<Option<Command>> = vec![None; self.n];
        let mut steps: Vec<Option<AgentStep>> = vec![None; self.n];
        while cmds.iter().any(Option::is_none) || steps.iter().any(Option::is_none) {
            while let Some(s) = self.commands_sub.receive().map_err(iox("command receive"))? {
                let c: &CommandV1 = s.payload();
                let i = c.frame.agent as usize;
                if c.flags & COMMAND_WATCHDOG == 0 && i < self.n && c.frame == self.frames[i] {
                    if c.policy_seq != self.policy_seq {
                        return Err(IpcError::PolicyMismatch {
                            agent: c.frame.agent,
                            got: c.policy_seq,
                            expected: self.policy_seq,
                        }
                        .into());
                    }
                    cmds[i] = Some(c.command);
                }
            }
            while let Some(s) = self.steps_sub.receive().map_err(iox("step receive"))? {
                let w: &StepResultV1 = s.payload();
                let i = w.frame.agent as usize;
                if w.frame.reset_id == self.reset_id && w.frame.tick == tick && i < self.n {
                    steps[i] = Some(egodrive_sim::serve::step_from_wire(w));
                }
            }
            if cmds.iter().any(Option::is_none) || steps.iter().any(Option::is_none) {
                self.wait(started, "commands and step results")?;
            }
        }
        self.commands = cmds.into_iter().map(Option::unwrap_or_default).collect();
        self.steps = steps.into_iter().flatten().collect();
        self.gather_observations(Some(tick), None)?;
        Ok((&self.commands, &self.steps))
    }
}
