//! A policy weight file driving, through the deployed runtime (network, expansion, cage).

use egodrive_runtime::{LoadError, Mode, Runtime, RuntimeConfig};
use egodrive_shared::{Command, SafetyLimits};

use super::Driver;
use crate::env::VecEnv;

/// Runs a policy (deterministic mode) for every agent.
#[derive(Debug, Clone)]
pub struct PolicyDriver<'w> {
    runtime: Runtime<'w>,
}

impl<'w> PolicyDriver<'w> {
    /// Loads `weights` (16-byte aligned, e.g. from `AlignedBytes`) with the trajectory scaling
    /// and the camera of `env`'s config and the default safety limits.
    pub fn new(weights: &'w [u8], env: &VecEnv) -> Result<Self, LoadError> {
        Self::with_limits(weights, env, SafetyLimits::default())
    }

    /// [`new`](Self::new) with the cage's `limits` (a policy is evaluated with the limits
    /// it was trained under).
    pub fn with_limits(weights: &'w [u8], env: &VecEnv, limits: SafetyLimits) -> Result<Self, LoadError> {
        let c = env.config();
        let config = RuntimeConfig { trajectory: c.trajectory, camera: c.camera, limits };
        Ok(Self { runtime: Runtime::new(weights, config)? })
    }
}

impl Driver for PolicyDriver<'_> {
    fn drive(&mut self, env: &VecEnv, agent: usize) -> Command {
        let obs = &env.observations()[agent];
        let mut cmd = Command::default();
        self.runtime.step(obs, Mode::Deterministic, obs.header.timestamp_ns, &mut cmd);
        cmd
    }
}
