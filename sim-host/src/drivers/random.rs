//! Uniform random actions, expanded into trajectories the way the policy's are.

use egodrive_runtime::trajectory::expand;
use egodrive_shared::Command;
use egodrive_shared::dims::ACTION_DIM;

use super::{Driver, answer};
use crate::env::VecEnv;
use crate::rng::{Purpose, stream};

/// Draws every action uniformly from [−1, 1]¹², seeded per (seed, agent, sequence), and
/// expands it with the environment's trajectory config.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RandomDriver {
    /// Seed of the draws.
    pub seed: u64,
}

impl RandomDriver {
    /// A random driver with seed `seed`.
    pub fn new(seed: u64) -> Self {
        Self { seed }
    }
}

impl Driver for RandomDriver {
    fn drive(&mut self, env: &VecEnv, agent: usize) -> Command {
        let obs = &env.observations()[agent];
        let mut rng = stream(self.seed, Purpose::RandomDriver, agent as u32, obs.header.sequence);
        let action: [f32; ACTION_DIM] = core::array::from_fn(|_| rng.signed_unit());
        answer(obs, expand(&action, obs.ego.speed, &env.config().trajectory))
    }
}
