//! Throughput probes: the PPO update alone (samples/s through forward, loss, backward and
//! Adam on one minibatch) and whole training runs (environment steps/s, updates included).
//! `bench/ppo_update.py` measures the same update in PyTorch for comparison.

use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use burn::tensor::TensorData;
use egodrive_shared::NetworkShape;
use egodrive_shared::dims::ACTION_DIM;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::config::TrainConfig;
use crate::loss::{RatioMode, Targets, ppo_loss};
use crate::model::ActorCritic;
use crate::trainer::{TrainError, train};

/// PPO update throughput.
#[derive(Debug, Clone, Serialize)]
pub struct UpdateThroughput {
    /// Input side after downsampling, px.
    pub input_side: usize,
    /// Width of each hidden layer of the heads.
    pub hidden: u16,
    /// Minibatch size.
    pub batch: usize,
    /// Timed minibatch updates (after warm-up).
    pub iterations: usize,
    /// Samples per second through a full update step.
    pub samples_per_second: f64,
    /// Mean time of one minibatch update, ms.
    pub ms_per_minibatch: f64,
}

/// Times `iterations` minibatch updates of `batch` random samples for `shape` (two warm-up
/// updates first).
pub fn update_throughput(shape: &NetworkShape, batch: usize, iterations: usize, seed: u64) -> UpdateThroughput {
    let device = Device::flex().autodiff();
    device.seed(seed);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut model = ActorCritic::init(shape, &device);
    let mut optim = AdamConfig::new().with_epsilon(1e-8).init();
    let side = shape.input_side();
    let x: Vec<f32> = (0..batch * 3 * side * side).map(|_| rng.random_range(0u8..=255) as f32 / 255.0).collect();
    let normal = |rng: &mut ChaCha8Rng, n: usize| -> Vec<f32> { (0..n).map(|_| rng.random_range(-1.0..1.0)).collect() };
    let (a, olp) = (normal(&mut rng, batch * ACTION_DIM), normal(&mut rng, batch * ACTION_DIM));
    let (adv, ret, ov) = (normal(&mut rng, batch), normal(&mut rng, batch), normal(&mut rng, batch));
    let mut step = |model: ActorCritic| {
        let images = Tensor::<4>::from_data(TensorData::new(x.clone(), [batch, 3, side, side]), &device);
        let t = Targets {
            actions: Tensor::from_data(TensorData::new(a.clone(), [batch, ACTION_DIM]), &device),
            old_log_prob: Tensor::from_data(TensorData::new(olp.clone(), [batch, ACTION_DIM]), &device),
            advantages: Tensor::from_data(TensorData::new(adv.clone(), [batch]), &device),
            returns: Tensor::from_data(TensorData::new(ret.clone(), [batch]), &device),
            old_values: Tensor::from_data(TensorData::new(ov.clone(), [batch]), &device),
        };
        let loss = ppo_loss(model.forward(images), t, 0.2, 1e-3, RatioMode::PerDimension);
        let grads = GradientsParams::from_grads(loss.total.backward(), &model);
        optim.step(3e-4, model, grads)
    };
    for _ in 0..2 {
        model = step(model);
    }
    let started = std::time::Instant::now();
    for _ in 0..iterations {
        model = step(model);
    }
    let secs = started.elapsed().as_secs_f64();
    UpdateThroughput {
        input_side: side,
        hidden: shape.actor_hidden[0],
        batch,
        iterations,
        samples_per_second: (batch * iterations) as f64 / secs,
        ms_per_minibatch: secs * 1e3 / iterations as f64,
    }
}

/// End-to-end training throughput.
#[derive(Debug, Clone, Serialize)]
pub struct TrainingThroughput {
    /// Input side after downsampling, px.
    pub input_side: usize,
    /// Width of each hidden layer of the heads.
    pub hidden: u16,
    /// Updates run.
    pub updates: usize,
    /// Environment steps taken.
    pub env_steps: u64,
    /// Environment steps per second of wall time, rollouts and updates included.
    pub env_steps_per_second: f64,
}

/// Trains `cfg` for `updates` updates and reports environment steps per second.
pub fn training_throughput(cfg: &TrainConfig, updates: usize) -> Result<TrainingThroughput, TrainError> {
    let mut cfg = cfg.clone();
    cfg.ppo.max_updates = updates;
    cfg.ppo.patience = usize::MAX;
    let started = std::time::Instant::now();
    let report = train(&cfg, |_| {})?;
    let secs = started.elapsed().as_secs_f64();
    let env_steps = report.metrics.last().map_or(0, |m| m.env_steps);
    Ok(TrainingThroughput {
        input_side: cfg.network.input_side(),
        hidden: cfg.network.actor_hidden[0],
        updates: report.metrics.len(),
        env_steps,
        env_steps_per_second: env_steps as f64 / secs,
    })
}
