//! # egodrive-ppo
//!
//! The PPO trainer (Unity ML-Agents semantics, DESIGN §6). The no_std runtime acts in every
//! rollout, fed the trainer's seeded normal draws; after each update the weights reach it
//! through the real weight-file format. burn recomputes the forward pass only for gradients.
//!
//! - [`config`]: [`TrainConfig`] from TOML, with the `quick` and `paper` presets;
//! - [`metrics`]: the per-update CSV and the learning-curve SVG;
//! - [`model`]: the [`ActorCritic`] in burn, with weight-file import and export;
//! - [`loss`]: clipped surrogate (per-dimension or joint ratio), clipped value loss, entropy;
//! - [`gae`]: advantages with horizon-cut, time-out and terminal bootstrapping;
//! - [`buffer`]: per-agent segments and the update buffer;
//! - [`run`]: a run folder: config, metrics CSV, best/final policy, learning curve;
//! - [`schedule`]: linear decay of learning rate, β and ε;
//! - [`trainer`]: rollouts, updates and early stopping ([`train`]).
#![warn(missing_docs)]

pub mod buffer;
pub mod config;
pub mod gae;
pub mod loss;
pub mod metrics;
pub mod model;
pub mod run;
pub mod schedule;
pub mod trainer;

pub use config::{PpoConfig, Preset, TrainConfig};
pub use model::{ActorCritic, ActorCriticOutput};
pub use trainer::{UpdateMetrics, train};
