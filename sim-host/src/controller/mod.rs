//! The car controller, a black box the policy must learn to please (DESIGN §5).
//!
//! [`acceptance`] checks each trajectory against the controller's value ranges and names the
//! first violation; [`tracking`] follows the last accepted one with pure-pursuit steering and
//! a PI speed loop. [`Controller`] joins them: a rejected trajectory leaves the last accepted
//! one running, and with none (or once it has run out) the car brakes.

pub mod acceptance;
pub mod tracking;

pub use acceptance::{ControllerVerdict, RejectReason, RejectionCounts, check};
pub use tracking::{Tracker, WorldPlan};

use egodrive_shared::Trajectory;

use crate::config::{ControllerLimits, TrackingGains, VehicleParams};
use crate::vehicle::{Actuation, VehicleState};

/// One car's controller: its acceptance check, its current plan and its rejection tally.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Controller {
    tracker: Tracker,
    counts: RejectionCounts,
}

impl Controller {
    /// A controller with no plan (it brakes until it accepts one).
    pub fn new() -> Self {
        Self::default()
    }

    /// Offers `trajectory`, given in the ego frame of `vehicle` (the state at the observation
    /// the trajectory answers). On acceptance it replaces the running plan; on rejection the
    /// running plan stays and the reason is logged and counted.
    pub fn offer(
        &mut self,
        trajectory: &Trajectory,
        vehicle: &VehicleState,
        limits: &ControllerLimits,
        agent: u32,
    ) -> ControllerVerdict {
        match check(trajectory, vehicle.speed, limits) {
            Ok(()) => {
                self.tracker.accept(WorldPlan::from_ego(trajectory, &vehicle.pose));
                ControllerVerdict::Accepted
            }
            Err(reason) => self.reject(reason, agent),
        }
    }

    /// Records a rejection decided outside the value check (e.g. a mismatched command).
    pub fn reject(&mut self, reason: RejectReason, agent: u32) -> ControllerVerdict {
        self.counts.record(reason);
        log::debug!("agent {agent}: controller rejected the trajectory: {reason}");
        ControllerVerdict::Rejected(reason)
    }

    /// Pedals and steering for the next physics step of `dt` seconds.
    pub fn actuate(
        &mut self,
        vehicle: &VehicleState,
        params: &VehicleParams,
        gains: &TrackingGains,
        dt: f32,
    ) -> Actuation {
        self.tracker.actuate(vehicle, params, gains, dt)
    }

    /// The running plan, if any.
    pub fn plan(&self) -> Option<&WorldPlan> {
        self.tracker.plan()
    }

    /// Rejections so far, per reason.
    pub fn rejections(&self) -> &RejectionCounts {
        &self.counts
    }

    /// Forgets the plan (a new episode), keeping the rejection tally.
    pub fn clear_plan(&mut self) {
        self.tracker = Tracker::default();
    }
}
