//! # egodrive-sim
//!
//! The host simulator of the three-lane oval proving ground (DESIGN §5), replacing the
//! paper's Unity3D replica: fast, deterministic by seed, N agents on one track.
//!
//! Read it as a table of contents:
//! - [`config`]: [`SimConfig`] with units and defaults, checked by [`SimConfig::validate`];
//! - [`track`]: the stadium oval ([`Track`]): station → pose, world → (station, offset),
//!   lanes and surface classes;
//! - [`obstacle`] and [`spawn`]: cones, barricades, cars and bicycles, placed ahead of their
//!   owners and placed again once passed or hit;
//! - [`geometry`]: solids (boxes, cylinders), their overlaps and ray hits;
//! - [`vehicle`]: the kinematic bicycle with actuator lag;
//! - [`controller`]: the car controller's acceptance check ([`RejectReason`]) and its
//!   pure-pursuit / PI tracking;
//! - [`camera`] and [`noise`]: the ray-cast segmentation camera (the shared
//!   [`CameraModel`](egodrive_shared::CameraModel)) and the perception noise;
//! - [`reward`]: every reward term, weighted, with a [`RewardBreakdown`] per step;
//! - [`world`]: the state of everything, the stage order of a step and what it meant for each
//!   agent ([`AgentStep`]);
//! - [`env`]: [`VecEnv`], the N-agent interface (reset, step, observations);
//! - [`drivers`]: the scripted [`BaselineDriver`] (privileged ground truth), a uniform random
//!   driver and a policy-file driver, all emitting [`Command`](egodrive_shared::Command)s;
//! - [`eval`]: episode statistics for drivers;
//! - [`serve`]: the world behind iceoryx2 (`egodrive-sim serve`, hardware-in-the-loop);
//! - [`viewer`] and [`export`]: top-down drawing beside the camera image, PNG and GIF files.
//!
//! ```
//! use egodrive_sim::{BaselineDriver, SimConfig, VecEnv};
//! let mut env = VecEnv::new(SimConfig { agents: 1, ..SimConfig::default() }).unwrap();
//! env.reset(1);
//! let mut driver = BaselineDriver::default();
//! for _ in 0..20 {
//!     let commands = driver.commands(&env);
//!     let steps = env.step(&commands).unwrap();
//!     assert!(steps[0].controller.is_accepted());
//! }
//! ```
#![warn(missing_docs)]

pub mod camera;
pub mod config;
pub mod controller;
pub mod drivers;
pub mod env;
pub mod error;
pub mod eval;
pub mod export;
pub mod geometry;
pub mod lane;
pub mod noise;
pub mod obstacle;
pub mod reward;
pub mod rng;
pub mod serve;
pub mod spawn;
pub mod track;
pub mod vehicle;
pub mod viewer;
pub mod world;

pub use egodrive_shared as shared;

pub use camera::{Camera, ClassFrame};
pub use config::{
    ControllerLimits, ObstacleConfig, RewardWeights, SimConfig, TrackLayout, TrackingGains, VehicleParams,
};
pub use controller::{ControllerVerdict, RejectReason, RejectionCounts};
pub use drivers::{BaselineDriver, PolicyDriver, RandomDriver};
pub use env::VecEnv;
pub use error::{ConfigError, SimError};
pub use reward::RewardBreakdown;
pub use track::{Frenet, Pose, Track};
pub use world::AgentStep;
pub use world::World;
