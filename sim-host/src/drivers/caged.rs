//! Actions no policy chose, executed through the runtime's safety cage exactly as a policy's
//! are: the references a learned policy's return means something beside (issue #48).

use egodrive_runtime::SafetyCage;
use egodrive_shared::dims::{ACTION_DIM, KNOTS};
use egodrive_shared::{Command, SafetyLimits};

use super::{Driver, answer};
use crate::env::VecEnv;
use crate::rng::{Purpose, stream};

/// Which actions a [`CagedDriver`] takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReferenceAction {
    /// Every knot at the lane offset 0 and speed 0: the car brakes at the start (as the cage
    /// lets it) and never moves again.
    Standing,
    /// Every output drawn uniformly from [−1, 1], seeded per (seed, agent, sequence) as the
    /// [`RandomDriver`](super::RandomDriver)'s, but through the cage.
    Random {
        /// Seed of the draws.
        seed: u64,
    },
}

/// A [`ReferenceAction`] through the same cage (limits, camera, trajectory scaling) a policy
/// drives through, input checks and minimum-risk manoeuvre included.
#[derive(Debug, Clone)]
pub struct CagedDriver {
    action: ReferenceAction,
    cage: SafetyCage,
}

impl CagedDriver {
    /// `action` under `env`'s trajectory scaling and camera and the cage's `limits` (those the
    /// policy it is compared with drives under).
    pub fn new(action: ReferenceAction, env: &VecEnv, limits: SafetyLimits) -> Self {
        let c = env.config();
        Self { action, cage: SafetyCage { limits, camera: c.camera, trajectory: c.trajectory } }
    }

    fn action(&self, agent: usize, sequence: u64) -> [f32; ACTION_DIM] {
        match self.action {
            // Outputs alternate lateral offset and speed, knot by knot; −1 is speed 0.
            ReferenceAction::Standing => core::array::from_fn(|i| if i % 2 == 1 { -1.0 } else { 0.0 }),
            ReferenceAction::Random { seed } => {
                let mut rng = stream(seed, Purpose::RandomDriver, agent as u32, sequence);
                core::array::from_fn(|_| rng.signed_unit())
            }
        }
    }
}

const _: () = assert!(ACTION_DIM == 2 * KNOTS);

impl Driver for CagedDriver {
    fn drive(&mut self, env: &VecEnv, agent: usize) -> Command {
        let obs = &env.observations()[agent];
        let mut cmd = answer(obs, Default::default());
        let (trajectory, _) = match self.cage.check_input(obs, obs.header.timestamp_ns) {
            Err(rule) => self.cage.fallback(rule, &obs.ego, &mut cmd.safety),
            Ok(()) => self.cage.apply(&self.action(agent, obs.header.sequence), obs, &mut cmd.safety),
        };
        cmd.trajectory = trajectory;
        cmd
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SimConfig;

    #[test]
    fn the_caged_random_driver_is_seeded_and_goes_through_the_cage() {
        let env = VecEnv::new(SimConfig { agents: 1, ..SimConfig::default() }).unwrap();
        let mut a = CagedDriver::new(ReferenceAction::Random { seed: 3 }, &env, SafetyLimits::default());
        let mut b = CagedDriver::new(ReferenceAction::Random { seed: 3 }, &env, SafetyLimits::default());
        let (ca, cb) = (a.drive(&env, 0), b.drive(&env, 0));
        assert_eq!(ca, cb);
        // Random knots break the limits: the cage acted, as it would on a policy's.
        assert!(!ca.safety.flags.is_empty());
    }
}
