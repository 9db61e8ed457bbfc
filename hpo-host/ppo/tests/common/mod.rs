//! What the trainer's integration tests share.

use egodrive_ppo::{Preset, TrainConfig};

/// The quick PPO preset (`quick-ppo`) cut to a run of `updates` updates that takes a second or two: 2 agents,
/// 20-decision episodes (so time-outs, bootstrapped with the final observation, happen),
/// 64-step buffers of two 32-sample minibatches, one epoch.
pub fn tiny_run(updates: usize) -> TrainConfig {
    let mut cfg = TrainConfig::preset(Preset::QuickPpo);
    cfg.sim.agents = 2;
    cfg.sim.max_episode_steps = 20;
    cfg.ppo.batch_size = 32;
    cfg.ppo.buffer_size = 64;
    cfg.ppo.time_horizon = 16;
    cfg.ppo.num_epoch = 1;
    cfg.ppo.max_updates = updates;
    // The image alone, as the tests that use it were written for.
    cfg.network.ego_inputs = 0;
    // The network's own log σ (an init policy's is kept), not the preset's starting one.
    cfg.ppo.initial_log_std = None;
    cfg
}
