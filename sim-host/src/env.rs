//! [`VecEnv`]: N agents stepping together, the interface the trainer and the tools use.
//!
//! ```
//! use egodrive_sim::{SimConfig, VecEnv};
//! use egodrive_shared::Command;
//! let mut env = VecEnv::new(SimConfig { agents: 2, ..SimConfig::default() }).unwrap();
//! env.reset(7);
//! // Answer each observation (here with an empty trajectory, which the controller rejects).
//! let commands: Vec<Command> = env
//!     .observations()
//!     .iter()
//!     .map(|obs| {
//!         let mut cmd = Command::default();
//!         cmd.header.agent = obs.header.agent;
//!         cmd.header.sequence = obs.header.sequence;
//!         cmd
//!     })
//!     .collect();
//! let steps = env.step(&commands).unwrap();
//! assert_eq!(steps.len(), 2);
//! assert!(!steps[0].controller.is_accepted());
//! ```

use egodrive_shared::{Class, Command, EgoState, Observation, SegmentationImage};

use crate::config::SimConfig;
use crate::error::SimError;
use crate::world::{AgentState, AgentStep, World};

/// N agents on one proving ground, stepping together, with automatic episode restarts.
/// The same seed and commands give bit-identical states, images and rewards.
#[derive(Debug, Clone)]
pub struct VecEnv {
    world: World,
    observations: Vec<Observation>,
    steps: Vec<AgentStep>,
}

impl VecEnv {
    /// Validates `config` and builds the environment, reset with seed 0.
    pub fn new(config: SimConfig) -> Result<Self, SimError> {
        config.validate()?;
        let n = config.agents;
        let blank = Observation::new(0, 0, 0, EgoState::default(), SegmentationImage::filled(Class::Sky));
        let mut env = Self { world: World::new(config), observations: vec![blank; n], steps: Vec::with_capacity(n) };
        env.reset(0);
        Ok(env)
    }

    /// Restarts every agent from `seed` and renders the first observations.
    pub fn reset(&mut self, seed: u64) {
        self.world.reset(seed);
        for i in 0..self.observations.len() {
            if let Some(obs) = self.world.observe(i) {
                self.observations[i] = obs;
            }
        }
        self.steps.clear();
    }

    /// The current observation of every agent.
    pub fn observations(&self) -> &[Observation] {
        &self.observations
    }

    /// One decision for all agents; `commands[i]` answers `observations()[i]`.
    pub fn step(&mut self, commands: &[Command]) -> Result<&[AgentStep], SimError> {
        if commands.len() != self.observations.len() {
            return Err(SimError::CommandCount { got: commands.len(), agents: self.observations.len() });
        }
        self.world.step(commands, &mut self.observations, &mut self.steps);
        Ok(&self.steps)
    }

    /// The results of the last step.
    pub fn last_steps(&self) -> &[AgentStep] {
        &self.steps
    }

    /// The agents' states (privileged ground truth).
    pub fn agents(&self) -> &[AgentState] {
        self.world.agents()
    }

    /// The number of agents.
    pub fn len(&self) -> usize {
        self.observations.len()
    }

    /// Whether there are no agents (never, for a validated config).
    pub fn is_empty(&self) -> bool {
        self.observations.is_empty()
    }

    /// The whole world (privileged ground truth, for baselines and viewers).
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        self.world.config()
    }
}
