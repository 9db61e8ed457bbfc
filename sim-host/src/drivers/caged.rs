//! Actions no policy chose, executed through the runtime's safety cage exactly as a policy's
//! are: the references a learned policy's return means something beside (issue #48), and a
//! scripted driver that proves the 12 outputs can express the skill.

use egodrive_runtime::SafetyCage;
use egodrive_shared::dims::{ACTION_DIM, KNOTS};
use egodrive_shared::{Command, LateralFrame, SafetyLimits};

use super::baseline::{BaselineConfig, BaselineDriver};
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
    /// The scripted baseline's choice of lane and speed (from the simulator's ground truth,
    /// [`BaselineDriver::intent`]) as 12 outputs: every knot at the chosen lane's offset from
    /// the current lane's centre, speeds ramping to the chosen speed. Everything else (the
    /// lane change's shape, braking for obstacles, bends) is the runtime's: the proof that
    /// lane-relative knots through the cage can drive.
    Scripted,
}

/// A [`ReferenceAction`] through the same cage (limits, camera, trajectory scaling) a policy
/// drives through, input checks and minimum-risk manoeuvre included.
#[derive(Debug, Clone)]
pub struct CagedDriver {
    action: ReferenceAction,
    cage: SafetyCage,
    script: BaselineDriver,
}

impl CagedDriver {
    /// `action` under `env`'s trajectory scaling and camera and the cage's `limits` (those the
    /// policy it is compared with drives under).
    pub fn new(action: ReferenceAction, env: &VecEnv, limits: SafetyLimits) -> Self {
        let c = env.config();
        let script = BaselineDriver::new(BaselineConfig::default());
        Self { action, cage: SafetyCage { limits, camera: c.camera, trajectory: c.trajectory }, script }
    }

    fn action(&mut self, env: &VecEnv, agent: usize, sequence: u64) -> [f32; ACTION_DIM] {
        match self.action {
            ReferenceAction::Scripted => self.scripted(env, agent),
            // Outputs alternate lateral offset and speed, knot by knot; −1 is speed 0.
            ReferenceAction::Standing => core::array::from_fn(|i| if i % 2 == 1 { -1.0 } else { 0.0 }),
            ReferenceAction::Random { seed } => {
                let mut rng = stream(seed, Purpose::RandomDriver, agent as u32, sequence);
                core::array::from_fn(|_| rng.signed_unit())
            }
        }
    }
}

impl CagedDriver {
    /// [`ReferenceAction::Scripted`]'s outputs for `agent`.
    fn scripted(&mut self, env: &VecEnv, agent: usize) -> [f32; ACTION_DIM] {
        let world = env.world();
        let intent = self.script.intent(world, agent);
        let Some(me) = world.agents().get(agent) else { return [0.0; ACTION_DIM] };
        let track = world.track();
        let rear = track.project(me.vehicle.pose.x, me.vehicle.pose.y);
        let cfg = &self.cage.trajectory;
        // The lane model's current lane is the one nearest the rear axle.
        let offset = track.lane_offset(intent.lane) - track.lane_offset(track.nearest_lane(rear.d));
        let v0 = me.vehicle.speed.max(0.0);
        // One constant acceleration toward the speed over the horizon (replanned each decision,
        // the speed approaches it smoothly), within half the cage's acceleration limits: a
        // ramp that ends inside the horizon has a kink, which is a jerk spike.
        let horizon = KNOTS as f32 * cfg.knot_dt;
        let (up, down) = (0.5 * self.cage.limits.max_accel, 0.8 * self.cage.limits.comfort_decel);
        let accel = ((intent.speed - v0) / horizon).clamp(-down, up);
        // Read as targets, the speed is the chosen one; the runtime ramps to it.
        let targets = cfg.lateral_frame == LateralFrame::LANE_TARGETS;
        core::array::from_fn(|i| {
            let t = (i / 2 + 1) as f32 * cfg.knot_dt;
            if i % 2 == 0 {
                (offset / cfg.lateral_range).clamp(-1.0, 1.0)
            } else if targets {
                (2.0 * intent.speed / cfg.speed_range - 1.0).clamp(-1.0, 1.0)
            } else {
                let v = (v0 + accel * t).max(0.0);
                (2.0 * v / cfg.speed_range - 1.0).clamp(-1.0, 1.0)
            }
        })
    }
}

const _: () = assert!(ACTION_DIM == 2 * KNOTS);

impl Driver for CagedDriver {
    fn drive(&mut self, env: &VecEnv, agent: usize) -> Command {
        let obs = &env.observations()[agent];
        let mut cmd = answer(obs, Default::default());
        let (trajectory, _) = match self.cage.check_input(obs, obs.header.timestamp_ns) {
            Err(rule) => self.cage.fallback(rule, &obs.ego, &mut cmd.safety),
            Ok(()) => {
                let action = self.action(env, agent, obs.header.sequence);
                self.cage.apply(&action, obs, &mut cmd.safety)
            }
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
