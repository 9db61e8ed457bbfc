//! What one decision step meant for one agent: the world's answer to a command.

use egodrive_shared::Observation;

use crate::controller::ControllerVerdict;
use crate::reward::RewardBreakdown;

/// What one decision step meant for one agent.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentStep {
    /// The reward: the sum of `reward_terms`.
    pub reward: f32,
    /// The episode ended in a terminal state (collision, off-road or stall): bootstrap with 0.
    pub terminated: bool,
    /// The episode hit the step limit: bootstrap with V(`final_observation`).
    pub truncated: bool,
    /// Every reward term, weighted.
    pub reward_terms: RewardBreakdown,
    /// What the controller did with the command.
    pub controller: ControllerVerdict,
    /// The car touched an obstacle or another car.
    pub collided: bool,
    /// The car reached non-drivable surface.
    pub off_road: bool,
    /// The car stood still for the config's `stall_timeout` (terminal).
    pub stalled: bool,
    /// Disturbance rating D ∈ [0, 10] of the executed motion.
    pub disturbance: f32,
    /// Progress along the track in this step, m.
    pub progress: f32,
    /// Full laps completed in this episode.
    pub laps_completed: u32,
    /// Share of the current lap completed, in [0, 1).
    pub lap_progress: f32,
    /// Sum of rewards of the episode so far (its return when it just ended).
    pub episode_return: f32,
    /// Decisions of the episode so far.
    pub episode_steps: u32,
    /// Trajectories the controller rejected in the episode so far.
    pub episode_rejections: u32,
    /// When the episode ended: its last observation (the agent's current observation is
    /// already the next episode's first).
    pub final_observation: Option<Box<Observation>>,
}

impl AgentStep {
    /// Whether the episode ended (terminated or truncated).
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}
