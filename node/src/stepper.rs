//! The decision function the node serves: the runtime, or a stand-in for benches.

use egodrive_runtime::{Mode, Runtime, Status};
use egodrive_shared::{Command, Observation};

/// The decision function the node serves: the runtime, or a stand-in for benches.
pub trait Stepper {
    /// One decision (see [`Runtime::step`]).
    fn step(&mut self, obs: &Observation, mode: Mode, now_ns: u64, cmd: &mut Command) -> Status;
    /// The oldest observation age the stepper accepts, ns (the watchdog steps past it).
    fn max_age_ns(&self) -> u64;
}

/// The runtime with its observation-age limit.
pub struct RuntimeStepper<'w> {
    /// The runtime.
    pub runtime: Runtime<'w>,
    /// `SafetyLimits::max_observation_age` in ns.
    pub max_age_ns: u64,
}

impl Stepper for RuntimeStepper<'_> {
    fn step(&mut self, obs: &Observation, mode: Mode, now_ns: u64, cmd: &mut Command) -> Status {
        self.runtime.step(obs, mode, now_ns, cmd)
    }
    fn max_age_ns(&self) -> u64 {
        self.max_age_ns
    }
}

/// A stepper that only answers the header (the bench's measure of the transport alone).
#[derive(Debug, Default)]
pub struct EchoStepper;

impl Stepper for EchoStepper {
    fn step(&mut self, obs: &Observation, _mode: Mode, _now_ns: u64, cmd: &mut Command) -> Status {
        cmd.header.agent = obs.header.agent;
        cmd.header.sequence = obs.header.sequence;
        cmd.header.timestamp_ns = obs.header.timestamp_ns;
        Status::Nominal
    }
    fn max_age_ns(&self) -> u64 {
        u64::MAX / 4
    }
}
