//! `egodrive-sim serve`: the simulator behind iceoryx2 (issue #7), and the conversion of
//! [`AgentStep`] to and from its wire form [`StepResultV1`].
//!
//! Each decision: publish every agent's [`ObservationV1`] (waking the node and the trainer),
//! collect the [`CommandV1`]s that answer them, step the world, publish each agent's
//! [`StepResultV1`]. [`Pace::LockStep`] waits for step k's commands before stepping while a
//! live process holds a publisher on `egodrive/command` (`egodrive-node` or any client,
//! whatever its iceoryx2 node name: [`egodrive_ipc::peers::answering`]); with none, it waits
//! one decision period, then marks the agents' steps missed and goes on. [`Pace::RealTime`]
//! steps at the configured decision rate and marks late agents missed. A missed agent is
//! stepped with an empty command, which the car controller rejects (it keeps executing its
//! last accepted plan).

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use egodrive_ipc::payload::{
    CONTROL_RESET, STEP_COLLIDED, STEP_HAS_FINAL, STEP_MISSED, STEP_OFF_ROAD, STEP_STALLED, STEP_TERMINATED,
    STEP_TRUNCATED,
};
use egodrive_ipc::{CommandV1, ControlV1, Domain, Frame, IpcError, ObservationV1, Role, Services, StepResultV1, Wake};
use egodrive_shared::{Command, Observation};
use iceoryx2::port::update_connections::UpdateConnections;

use crate::controller::{ControllerVerdict, RejectReason};
use crate::reward::RewardBreakdown;
use crate::{AgentStep, SimConfig, SimError, VecEnv};

/// How the simulator paces its steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pace {
    /// Wait for step k's commands before stepping (training, reproducible HIL runs).
    LockStep,
    /// Step at the configured decision rate; late agents are marked missed.
    RealTime,
}

pub use egodrive_ipc::WaitMode;

/// What `serve` is told besides the world config.
#[derive(Debug, Clone)]
pub struct ServeOptions {
    /// The iceoryx2 domain.
    pub domain: Domain,
    /// Lock-step or real time.
    pub pace: Pace,
    /// Blocking or busy-poll.
    pub wait: WaitMode,
    /// The first reset's seed (a trainer resets again with its own).
    pub seed: u64,
    /// Stop after this many decisions (`None`: until stopped).
    pub max_steps: Option<u64>,
}

/// Why serving stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// The transport failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// The simulator refused its config or a step.
    #[error(transparent)]
    Sim(#[from] SimError),
}

/// What a serve run did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ServeStats {
    /// Decisions stepped.
    pub steps: u64,
    /// Agent-steps without a command in time.
    pub missed: u64,
    /// Resets performed on request.
    pub resets: u64,
    /// Commands that arrived in time and that the car controller rejected (outside its ranges;
    /// a missed step's empty command is counted in `missed`, not here).
    pub rejected: u64,
}

fn iox<E: std::error::Error + Send + Sync + 'static>(what: &'static str) -> impl FnOnce(E) -> ServeError {
    move |e| ServeError::Ipc(IpcError::Iceoryx { what, source: Box::new(e) })
}

/// Serves `config`'s world over iceoryx2 until `stop` is set or `max_steps` are done.
pub fn serve(config: SimConfig, opts: &ServeOptions, stop: &AtomicBool) -> Result<ServeStats, ServeError> {
    let period = Duration::from_secs_f64(1.0 / f64::from(config.decision_hz.max(1)));
    let mut env = VecEnv::new(config)?;
    let n = env.len();
    let services = Services::open(&opts.domain, Role::Sim)?;
    let domain_config = opts.domain.config()?;
    let obs_pub = services.observations.publisher_builder().create().map_err(iox("observation publisher"))?;
    let step_pub = services.steps.publisher_builder().create().map_err(iox("step publisher"))?;
    let cmd_sub = services.commands.subscriber_builder().create().map_err(iox("command subscriber"))?;
    let ctrl_sub = services.control.subscriber_builder().create().map_err(iox("control subscriber"))?;
    let wake_node = services.wake(Wake::Node).notifier_builder().create().map_err(iox("node notifier"))?;
    let wake_trainer = services.wake(Wake::Trainer).notifier_builder().create().map_err(iox("trainer notifier"))?;
    let listener = services.wake(Wake::Sim).listener_builder().create().map_err(iox("sim listener"))?;
    let blocking = opts.wait == WaitMode::Blocking;
    let notify = |both: bool| {
        if blocking {
            let _ = wake_node.notify();
            if both {
                let _ = wake_trainer.notify();
            }
        }
    };
    env.reset(opts.seed);
    let (mut tick, mut reset_id) = (0u64, 0u32);
    let mut stats = ServeStats::default();
    let publish_obs = |env: &VecEnv, tick: u64, reset_id: u32| -> Result<(), ServeError> {
        for (i, obs) in env.observations().iter().enumerate() {
            let frame = Frame { tick, reset_id, agent: i as u32 };
            let sample = obs_pub.loan_uninit().map_err(iox("observation loan"))?;
            let sample = sample.write_payload(ObservationV1 { frame, observation: obs.clone() });
            sample.send().map_err(iox("observation send"))?;
        }
        Ok(())
    };
    publish_obs(&env, tick, reset_id)?;
    notify(true);
    log::info!("serving {n} agents in domain {} ({:?}, {:?})", opts.domain, opts.pace, opts.wait);
    let mut commands: Vec<Option<Command>> = vec![None; n];
    let mut last_alive_check = Instant::now();
    // Whether anyone answers observations (checked every 50 ms; assumed at the start).
    let mut node_alive = true;
    let mut step_started = Instant::now();
    'steps: while !stop.load(Ordering::Relaxed) && opts.max_steps.is_none_or(|m| stats.steps < m) {
        // Collect step `tick`'s commands.
        loop {
            while let Some(c) = ctrl_sub.receive().map_err(iox("control receive"))? {
                let c: ControlV1 = *c.payload();
                if c.kind == CONTROL_RESET {
                    env.reset(c.seed);
                    tick += 1;
                    reset_id = u32::try_from(c.request).unwrap_or(u32::MAX);
                    stats.resets += 1;
                    commands.iter_mut().for_each(|c| *c = None);
                    log::info!("reset {reset_id} with seed {}", c.seed);
                    publish_obs(&env, tick, reset_id)?;
                    notify(true);
                    step_started = Instant::now();
                    continue 'steps;
                }
            }
            while let Some(s) = cmd_sub.receive().map_err(iox("command receive"))? {
                let c: &CommandV1 = s.payload();
                let f = c.frame;
                let watchdog = c.flags & egodrive_ipc::payload::COMMAND_WATCHDOG != 0;
                // Lock-step waits for the real answer; a watchdog stop is what a real-time
                // rig would execute.
                if f.tick == tick
                    && f.reset_id == reset_id
                    && (f.agent as usize) < n
                    && !(watchdog && opts.pace == Pace::LockStep)
                {
                    commands[f.agent as usize] = Some(c.command);
                }
            }
            if commands.iter().all(Option::is_some) {
                break;
            }
            if stop.load(Ordering::Relaxed) {
                break 'steps;
            }
            let waited = step_started.elapsed();
            match opts.pace {
                Pace::RealTime if waited >= period => break,
                Pace::LockStep if waited >= period && !node_alive => break,
                _ => {}
            }
            if last_alive_check.elapsed() >= Duration::from_millis(50) {
                node_alive = egodrive_ipc::peers::answering(&domain_config, &services) > 0;
                // A node that connected late gets the current step from the history.
                let _ = obs_pub.update_connections();
                last_alive_check = Instant::now();
            }
            if blocking {
                let left = period.saturating_sub(waited).max(Duration::from_micros(200)).min(Duration::from_millis(20));
                let _ = listener.timed_wait(|_| {}, left);
            } else {
                core::hint::spin_loop();
            }
        }
        let filled: Vec<Command> = commands
            .iter()
            .enumerate()
            .map(|(i, c)| {
                c.unwrap_or_else(|| {
                    let mut empty = Command::default();
                    empty.header.agent = i as u32;
                    empty.header.sequence = u64::MAX;
                    empty
                })
            })
            .collect();
        let missed: Vec<bool> = commands.iter().map(Option::is_none).collect();
        if opts.pace == Pace::RealTime {
            let left = period.saturating_sub(step_started.elapsed());
            std::thread::sleep(left);
        }
        let steps = env.step(&filled)?;
        stats.rejected +=
            steps.iter().zip(&missed).filter(|(st, missed)| !**missed && !st.controller.is_accepted()).count() as u64;
        for (i, st) in steps.iter().enumerate() {
            let frame = Frame { tick, reset_id, agent: i as u32 };
            let sample = step_pub.loan_uninit().map_err(iox("step loan"))?;
            let sample = sample.write_payload(step_to_wire(frame, st, missed[i]));
            sample.send().map_err(iox("step send"))?;
        }
        let missed_now = missed.iter().filter(|m| **m).count() as u64;
        if missed_now > 0 {
            log::debug!("tick {tick}: {missed_now} agents missed their step");
        }
        stats.missed += missed_now;
        stats.steps += 1;
        tick += 1;
        commands.iter_mut().for_each(|c| *c = None);
        step_started = Instant::now();
        publish_obs(&env, tick, reset_id)?;
        notify(true);
    }
    Ok(stats)
}

/// The wire form of one agent's step.
pub fn step_to_wire(frame: Frame, st: &AgentStep, missed: bool) -> StepResultV1 {
    let mut flags = 0;
    for (on, bit) in [
        (st.terminated, STEP_TERMINATED),
        (st.truncated, STEP_TRUNCATED),
        (st.collided, STEP_COLLIDED),
        (st.off_road, STEP_OFF_ROAD),
        (st.stalled, STEP_STALLED),
        (missed, STEP_MISSED),
        (st.final_observation.is_some(), STEP_HAS_FINAL),
    ] {
        if on {
            flags |= bit;
        }
    }
    let verdict = match st.controller {
        ControllerVerdict::Accepted => 0,
        ControllerVerdict::Rejected(r) => 1 + r.index() as u32,
    };
    let final_observation = match &st.final_observation {
        Some(o) => Observation::clone(o),
        None => Observation::new(
            0,
            0,
            0,
            Default::default(),
            egodrive_shared::SegmentationImage::filled(egodrive_shared::Class::Sky),
        ),
    };
    StepResultV1 {
        frame,
        flags,
        verdict,
        reward: st.reward,
        reward_terms: st.reward_terms.terms(),
        disturbance: st.disturbance,
        progress: st.progress,
        laps_completed: st.laps_completed,
        lap_progress: st.lap_progress,
        episode_return: st.episode_return,
        episode_steps: st.episode_steps,
        episode_rejections: st.episode_rejections,
        final_observation,
    }
}

/// The step back from its wire form (bit-identical to the one [`step_to_wire`] got).
pub fn step_from_wire(w: &StepResultV1) -> AgentStep {
    let t = w.reward_terms;
    let controller = match w.verdict {
        0 => ControllerVerdict::Accepted,
        v => ControllerVerdict::Rejected(
            RejectReason::ALL.get(v as usize - 1).copied().unwrap_or(RejectReason::WrongObservation),
        ),
    };
    AgentStep {
        reward: w.reward,
        terminated: w.flags & STEP_TERMINATED != 0,
        truncated: w.flags & STEP_TRUNCATED != 0,
        reward_terms: RewardBreakdown {
            accepted: t[0],
            rejected: t[1],
            placement: t[2],
            collision: t[3],
            off_road: t[4],
            progress: t[5],
            deviation: t[6],
            comfort: t[7],
            intervention: t[8],
        },
        controller,
        collided: w.flags & STEP_COLLIDED != 0,
        off_road: w.flags & STEP_OFF_ROAD != 0,
        stalled: w.flags & STEP_STALLED != 0,
        disturbance: w.disturbance,
        progress: w.progress,
        laps_completed: w.laps_completed,
        lap_progress: w.lap_progress,
        episode_return: w.episode_return,
        episode_steps: w.episode_steps,
        episode_rejections: w.episode_rejections,
        final_observation: (w.flags & STEP_HAS_FINAL != 0).then(|| Box::new(w.final_observation.clone())),
    }
}
