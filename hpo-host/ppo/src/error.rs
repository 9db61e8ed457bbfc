//! Why training could not run: one error type for the trainer, its rollouts and its stages.

/// Why training could not run.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The config was refused.
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    /// The simulator refused its config or a step.
    #[error("simulator: {0}")]
    Sim(#[from] egodrive_sim::SimError),
    /// The exported policy did not encode.
    #[error("exporting the policy: {0}")]
    Export(#[from] egodrive_shared::weights::EncodeError),
    /// The runtime refused the exported policy.
    #[error("the runtime refused the exported policy: {0}")]
    Runtime(egodrive_runtime::LoadError),
    /// A checkpoint to resume from cannot be used.
    #[error("the checkpoint cannot be resumed: {0}")]
    Checkpoint(String),
    /// The policy to start from (`init_policy`) cannot be used.
    #[error("init_policy {path}: {reason}")]
    InitPolicy {
        /// The weight file.
        path: std::path::PathBuf,
        /// Why it is refused.
        reason: String,
    },
    /// The iceoryx2 transport to the simulator and node failed (`--transport ipc`).
    #[error("transport: {0}")]
    Transport(#[from] egodrive_ipc::IpcError),
    /// A minibatch did not match the network (a bug, reported rather than a panic).
    #[error("learner: {0}")]
    Shape(#[from] crate::learner::ShapeError),
    /// Imitation needs the simulated world in this process (a scripted expert reads it).
    #[error("imitation needs the in-process simulator; this rollout does not expose its world")]
    ImitationNeedsWorld,
    /// The DAgger stage failed.
    #[error("dagger: {0}")]
    Dagger(String),
    /// A truncated step came without its final observation.
    #[error("a truncated episode of agent {agent} carried no final observation")]
    MissingFinalObservation {
        /// The agent.
        agent: usize,
    },
}
