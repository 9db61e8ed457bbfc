//! # egodrive-hpo
//!
//! The PPO trainer and the EGO hyperparameter study. They are built by issues #4–#6; until
//! then this crate offers no training and no study.
#![warn(missing_docs)]

pub use egodrive_runtime as runtime;
