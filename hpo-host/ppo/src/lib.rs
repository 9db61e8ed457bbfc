//! # egodrive-ppo
//!
//! The PPO trainer (Unity ML-Agents semantics, DESIGN §6). The no_std runtime acts in every
//! rollout, fed the trainer's seeded normal draws; after each update the weights reach it
//! through the real weight-file format. burn recomputes the forward pass only for gradients.
//!
//! - [`bench`]: update and end-to-end training throughput probes;
//! - [`config`]: [`TrainConfig`] from TOML, with the `quick` and `paper` presets;
//! - [`exploration`]: the seeded, optionally time-correlated noise of sampled actions;
//! - [`dagger`]: DAgger pretraining from the scripted expert, the quick preset's first stage;
//! - [`imitation`]: a scripted expert's labels and the behaviour-cloning term kept in the loss;
//! - [`input`]: what the network reads of an observation, as the runtime reads it;
//! - [`error`]: [`TrainError`], why training could not run;
//! - [`eval`]: the deterministic policy on held-out seeds ([`eval::evaluate_policy`]);
//! - [`metrics`]: [`UpdateMetrics`], the objective pooled over updates, the per-update CSV and
//!   the learning-curve SVG;
//! - [`first_conv`]: the first convolution as a burn operation with its own backward pass;
//! - [`row_conv`]: the second convolution, on the first's output rows, with its own backward pass;
//! - [`flex`]: where those two operations run (burn's flex CPU backend), and their matrix product;
//! - [`model`]: the [`ActorCritic`] in burn, with weight-file import and export;
//! - [`loss`]: clipped surrogate (per-dimension or joint ratio), clipped value loss, entropy;
//! - [`learner`]: one minibatch step (forward, loss, backward, Adam), data-parallel over shards;
//! - [`gae`]: advantages with horizon-cut, time-out and terminal bootstrapping;
//! - [`buffer`]: per-agent segments and the update buffer;
//! - [`ipc`]: [`IpcRollout`](ipc::IpcRollout), experience over iceoryx2 from `egodrive-sim serve` and `egodrive-node`;
//! - [`rollout`]: where experience comes from ([`Rollout`], in-process or over a transport);
//! - [`run`]: a run's stages in order (DAgger, then PPO: [`train`]), in this process or in a run
//!   folder (config, metrics CSV, best/final policy, checkpoint, learning curve);
//! - [`schedule`]: linear decay of learning rate, β and ε;
//! - [`seeding`]: draws from burn's process-wide generator, each right after its seed;
//! - [`trainer`]: the PPO loop ([`train_from`]): its start policy, collection, updates,
//!   checkpoints and early stop.
#![warn(missing_docs)]
// One audited exception: the `gemm` call in `flex`.
#![deny(unsafe_code)]

pub mod bench;
pub mod buffer;
pub mod config;
pub mod dagger;
pub mod error;
pub mod eval;
pub mod exploration;
pub mod first_conv;
pub mod flex;
pub mod gae;
pub mod imitation;
pub mod input;
pub mod ipc;
pub mod learner;
pub mod loss;
pub mod metrics;
pub mod model;
pub mod rollout;
pub mod row_conv;
pub mod run;
pub mod schedule;
pub mod seeding;
pub mod trainer;
pub mod value_norm;

pub use config::{PlanChoice, PpoConfig, Preset, TrainConfig};
pub use error::TrainError;
pub use metrics::UpdateMetrics;
pub use model::{ActorCritic, ActorCriticOutput};
pub use rollout::{InProcess, Rollout};
pub use run::{train, train_with};
pub use trainer::train_from;
