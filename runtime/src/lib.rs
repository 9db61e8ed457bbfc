//! # egodrive-runtime
//!
//! The deployed driving policy: a `no_std`, allocation-free, deterministic runtime that
//! builds for the vehicle ECU (`thumbv7em-none-eabihf`) and is the very code that acts in
//! every training rollout.
//!
//! - [`policy`]: the network's forward pass on weights borrowed in place ([`Policy`]), with
//!   a fixed activation arena ([`Scratch`]);
//! - [`speed`]: monotone-cubic and braking speed profiles;
//! - [`spline`]: centripetal Catmull-Rom path geometry with analytic heading, curvature and
//!   dκ/ds;
//! - [`lane`]: the frame of the knots' lateral offsets ([`KnotFrame`]: the current lane's
//!   centre line, from the observation's lane model, or the car's own axis);
//! - [`approach`]: the outputs read as targets, approached from the car's state within
//!   budgets inside the limits (the lane-targets frame);
//! - [`trajectory`]: 12 outputs → 6 knots → 23×10 trajectory ([`expand`]);
//! - [`safety`]: the [`SafetyCage`] and its minimum-risk manoeuvre;
//! - [`runtime`]: [`Runtime::new`] validates once, [`Runtime::step`] never fails (and, for a
//!   network of several plans whose chosen plan is blocked, drives its best clear other plan).
//!
//! ```
//! use egodrive_runtime::trajectory::expand;
//! use egodrive_shared::TrajectoryConfig;
//! // Straight ahead, every knot at half the speed range.
//! let traj = expand(&[0.0; 12], 10.0, &TrajectoryConfig::default());
//! assert_eq!(traj.points[0].x, 0.0);
//! assert!(traj.points[22].x > 25.0);
//! ```
//!
//! Determinism: one float width (f32), libm for transcendental functions, no FMA
//! contraction (Rust never fuses), fixed iteration order, no threads, and the clock and the
//! random draws passed in as values. The same input bytes give the same output bits across
//! runs, opt-levels and targets (checked by the golden test on x86_64 and aarch64).
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod approach;
pub mod lane;
pub mod policy;
pub mod runtime;
pub mod safety;
pub mod speed;
pub mod spline;
pub mod trajectory;

pub use lane::KnotFrame;
pub use policy::{Forward, Policy, Scratch};
pub use runtime::{LoadError, Mode, Runtime, RuntimeConfig, Status};
pub use safety::{Outcome, SafetyCage};
pub use trajectory::{Knots, Plan, expand, expand_in};
