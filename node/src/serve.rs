//! The node's loop: observations in, commands out, new policies between steps.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use egodrive_ipc::{Ipc, MAX_AGENTS, NoiseV1, PolicyHeaderV1, RuntimeSettings, WaitMode};
use egodrive_runtime::{Mode, Runtime};
use egodrive_shared::weights::AlignedBytes;
use iceoryx2::prelude::*;

use crate::options::{NodeError, NodeOptions, NodeStats, NoiseSource, iox};
use crate::ports::{NodePorts, answer};
use crate::state::{NodeState, ObservationSample};
use crate::stepper::RuntimeStepper;
use crate::stepper::Stepper;
use crate::watchdog::watchdog;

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
        if let Err(e) = opts.vehicle.admits(&settings.limits) {
            if good.is_none() && seq == 0 {
                return Err(NodeError::LimitsOutsideVehicle(e));
            }
            log::error!("policy {seq} refused ({e}); keeping the previous one");
            current = good.clone();
            continue;
        }
        let aligned = AlignedBytes::from_slice(&bytes);
        let runtime = match Runtime::new(aligned.as_bytes(), settings) {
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
