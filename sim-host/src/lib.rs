//! # egodrive-sim
//!
//! The host simulator of the three-lane oval proving ground. It is built by issue #3
//! (world, camera, controller, reward, N agents); until then this crate only re-exports the
//! shared contracts it will speak, and offers no simulation.
#![warn(missing_docs)]

pub use egodrive_shared as shared;
