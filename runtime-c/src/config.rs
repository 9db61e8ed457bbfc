//! The runtime's configuration as the C side passes it.

use egodrive_runtime::RuntimeConfig;
use egodrive_shared::{CameraModel, SafetyLimits, TrajectoryConfig};

/// Everything the runtime is configured with besides its weights (the Rust
/// `RuntimeConfig`, laid out for C). Fill it with `egodrive_runtime_config_default` and
/// change what differs; the runtime checks every value at `egodrive_runtime_init`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct EgodriveRuntimeConfig {
    /// Action scaling and knot timing.
    pub trajectory: TrajectoryConfig,
    /// Safety-cage limits: keep them inside the vehicle controller's ranges.
    pub limits: SafetyLimits,
    /// Camera model of incoming images.
    pub camera: CameraModel,
}

impl From<EgodriveRuntimeConfig> for RuntimeConfig {
    fn from(c: EgodriveRuntimeConfig) -> Self {
        RuntimeConfig { trajectory: c.trajectory, limits: c.limits, camera: c.camera }
    }
}

impl From<RuntimeConfig> for EgodriveRuntimeConfig {
    fn from(c: RuntimeConfig) -> Self {
        EgodriveRuntimeConfig { trajectory: c.trajectory, limits: c.limits, camera: c.camera }
    }
}
