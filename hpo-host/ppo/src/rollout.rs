//! Where experience comes from: the agents' world and the runtime acting in it.
//!
//! The trainer talks to a [`Rollout`] only, so the same loop runs in-process ([`InProcess`],
//! fastest) or against a simulator and runtime node in other processes (the iceoryx2
//! transport, for hardware-in-the-loop). Both must give bit-identical experience for a seed.

use egodrive_runtime::{Mode, Runtime};
use egodrive_shared::{Command, Observation};
use egodrive_sim::{AgentStep, SimConfig, VecEnv, World};

use crate::error::TrainError;

/// A source of experience for the PPO loop.
pub trait Rollout {
    /// Number of agents stepping together.
    fn agents(&self) -> usize;

    /// Starts every agent's first episode from `seed`.
    fn reset(&mut self, seed: u64) -> Result<(), TrainError>;

    /// Hands the policy that acts from now on, as weight-file bytes, to whatever runs the
    /// runtime (an in-process rollout acts with the runtime the trainer passes to
    /// [`act_and_step`](Rollout::act_and_step), loaded from the same bytes).
    fn load_policy(&mut self, weights: &[u8]) -> Result<(), TrainError>;

    /// Each agent's current observation (agent order).
    fn observations(&self) -> &[Observation];

    /// The simulated world itself, where it is in this process: a scripted expert labels
    /// decisions from it (`imitation`). None over a transport.
    fn world(&self) -> Option<&World> {
        None
    }

    /// One decision for every agent: the runtime acts on the current observation in
    /// `modes[i]` (sampled, with the trainer's draws), the world executes the commands.
    /// Returns the commands (with the policy outputs the trainer learns from) and each
    /// agent's step.
    fn act_and_step(
        &mut self,
        policy: &mut Runtime<'_>,
        modes: &[Mode],
    ) -> Result<(&[Command], &[AgentStep]), TrainError>;
}

/// The simulator and the runtime in this process: no copies, no transport.
#[derive(Debug)]
pub struct InProcess {
    env: VecEnv,
    commands: Vec<Command>,
    steps: Vec<AgentStep>,
}

impl InProcess {
    /// A vectorised simulator built from `sim`.
    pub fn new(sim: SimConfig) -> Result<Self, TrainError> {
        let env = VecEnv::new(sim)?;
        let n = env.len();
        Ok(Self { env, commands: vec![Command::default(); n], steps: Vec::with_capacity(n) })
    }
}

impl Rollout for InProcess {
    fn agents(&self) -> usize {
        self.env.len()
    }

    fn reset(&mut self, seed: u64) -> Result<(), TrainError> {
        self.env.reset(seed);
        Ok(())
    }

    fn load_policy(&mut self, _weights: &[u8]) -> Result<(), TrainError> {
        Ok(())
    }

    fn observations(&self) -> &[Observation] {
        self.env.observations()
    }

    fn world(&self) -> Option<&World> {
        Some(self.env.world())
    }

    fn act_and_step(
        &mut self,
        policy: &mut Runtime<'_>,
        modes: &[Mode],
    ) -> Result<(&[Command], &[AgentStep]), TrainError> {
        for ((obs, cmd), mode) in self.env.observations().iter().zip(self.commands.iter_mut()).zip(modes) {
            policy.step(obs, *mode, obs.header.timestamp_ns, cmd);
        }
        self.steps.clear();
        self.steps.extend_from_slice(self.env.step(&self.commands)?);
        Ok((&self.commands, &self.steps))
    }
}
