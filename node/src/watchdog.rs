//! The watchdog: when observations stop, the runtime's minimum-risk manoeuvre for every
//! agent seen, each deadline until they return.

use std::time::Instant;

use egodrive_ipc::WaitMode;
use egodrive_ipc::payload::COMMAND_WATCHDOG;
use egodrive_runtime::Mode;

use crate::options::{NodeError, NodeOptions};
use crate::ports::{NodePorts, answer};
use crate::state::NodeState;
use crate::stepper::Stepper;

/// Watchdog: no observation within the deadline, none waiting for its noise, and the last
/// stop one deadline ago or more: the minimum-risk manoeuvre for every agent seen.
pub(crate) fn watchdog<S: Stepper>(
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
