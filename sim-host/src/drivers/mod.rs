//! Drivers: things that answer observations with [`Command`]s through the same controller.
//!
//! - [`BaselineDriver`]: scripted, with privileged ground truth (lane centres, obstacles):
//!   the yardstick for what a good driver earns, and the proof the world is drivable;
//! - [`RandomDriver`]: uniform random actions in [−1, 1]¹², expanded like the policy's;
//! - [`PolicyDriver`]: a policy weight file run by the deployed runtime;
//! - [`CagedDriver`]: a standing car, or random actions, through the runtime's safety cage as
//!   a policy's actions are (the references a policy is judged beside).

pub mod baseline;
pub mod caged;
pub mod policy;
pub mod random;

pub use baseline::{BaselineConfig, BaselineDriver};
pub use caged::{CagedDriver, ReferenceAction};
pub use policy::PolicyDriver;
pub use random::RandomDriver;

use egodrive_shared::{Command, CommandHeader, MESSAGE_VERSION, Observation, Trajectory};

use crate::env::VecEnv;

/// Something that chooses every agent's command.
pub trait Driver {
    /// The command for agent `agent`, answering its current observation.
    fn drive(&mut self, env: &VecEnv, agent: usize) -> Command;

    /// Commands for all agents, in agent order.
    fn commands(&mut self, env: &VecEnv) -> Vec<Command> {
        (0..env.len()).map(|i| self.drive(env, i)).collect()
    }
}

/// A command carrying `trajectory` that answers `obs`.
pub fn answer(obs: &Observation, trajectory: Trajectory) -> Command {
    Command {
        header: CommandHeader {
            version: MESSAGE_VERSION,
            agent: obs.header.agent,
            sequence: obs.header.sequence,
            timestamp_ns: obs.header.timestamp_ns,
            policy_id: 0,
            reserved: 0,
        },
        trajectory,
        ..Command::default()
    }
}
