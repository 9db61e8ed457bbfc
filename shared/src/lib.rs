//! # egodrive-shared
//!
//! The contracts every egodrive component agrees on, in a `no_std`, allocation-free crate
//! that builds for the ECU (`thumbv7em-none-eabihf`) and the hosts alike:
//!
//! - [`dims`]: image, action, trajectory and network dimensions as constants;
//! - [`palette`]: the semantic [`Class`]es and their colours;
//! - [`messages`]: [`Observation`] (header + ego state + 84×84×3 image) and [`Command`]
//!   (23×10 [`Trajectory`] + [`SafetyReport`] + [`PolicyOutput`]);
//! - [`network`]: the single architecture table ([`NetworkShape`]) of the policy;
//! - [`weights`]: the weight-file format; [`WeightFile::parse`] validates in place without
//!   std, encoding is behind the `std` feature;
//! - [`config`]: trajectory scaling ([`TrajectoryConfig`]) and safety limits
//!   ([`SafetyLimits`]) with documented defaults, and the [`RuntimeSettings`] a policy was
//!   trained with, which its weight file records;
//! - [`vehicle`]: the car controller's acceptance ranges ([`ControllerLimits`]) and the check
//!   that a runtime's safety limits sit inside them;
//! - [`camera`]: the pinhole [`CameraModel`] the simulator renders with and the safety cage
//!   maps pixels to the ground with.
//!
//! ```
//! use egodrive_shared::{network::NetworkShape, dims::MAX_FLAT};
//! assert_eq!(NetworkShape::PAPER.flat_len(), MAX_FLAT);
//! ```
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

#[cfg(feature = "std")]
extern crate std;

#[cfg(target_endian = "big")]
compile_error!("egodrive weight files are little-endian and used in place: big-endian targets are not supported");

pub mod camera;
pub mod config;
pub mod dims;
pub mod messages;
pub mod network;
pub mod palette;
pub mod vehicle;
pub mod weights;

pub use camera::CameraModel;
pub use config::{LateralFrame, RuntimeSettings, SafetyLimits, TrajectoryConfig};
pub use messages::{
    Command, CommandHeader, EgoState, LaneModel, MESSAGE_VERSION, Observation, ObservationHeader, PolicyOutput,
    SafetyFlags, SafetyReport, SafetyRule, SegmentationImage, Trajectory, TrajectoryPoint,
};
pub use network::{NetworkShape, TensorKind};
pub use palette::Class;
pub use vehicle::ControllerLimits;
pub use weights::{WeightError, WeightFile, WeightHeader};
