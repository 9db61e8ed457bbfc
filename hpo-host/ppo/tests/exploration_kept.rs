//! Exploration the cage keeps (issue #48): with the quick-ppo preset's start (its network, log
//! σ and noise correlations, its outputs read as targets), the cage keeps at least 80 % of each
//! sampled plan. The figure over 5 agents × 400 decisions is `egodrive-hpo bench exploration
//! --preset quick-ppo`.

use egodrive_ppo::{Preset, TrainConfig};

#[test]
fn the_cage_keeps_most_of_each_plan_the_preset_explores() {
    let mut cfg = TrainConfig::preset(Preset::QuickPpo);
    cfg.sim.agents = 3;
    let kept = egodrive_ppo::bench::exploration_kept(&cfg, 120).unwrap();
    println!("kept at the start: {kept:?}");
    assert_eq!(kept.decisions, 360);
    assert!(kept.mean_kept >= 0.8, "the cage kept {:.2} of each plan", kept.mean_kept);
    assert!(kept.minimum_risk <= 0.05, "{:.3} minimum-risk manoeuvres", kept.minimum_risk);
    // The ego frame's independent, equal noise, for scale: the cage keeps a small share.
    let mut before = cfg.clone();
    before.sim.trajectory = egodrive_shared::TrajectoryConfig::ego_frame();
    (before.ppo.knot_noise_length, before.ppo.initial_speed_log_std) = (0.0, None);
    let old = egodrive_ppo::bench::exploration_kept(&before, 120).unwrap();
    println!("kept with ego-frame knots and independent noise: {old:?}");
    assert!(old.mean_kept < 0.5 * kept.mean_kept, "{:.2} against {:.2}", old.mean_kept, kept.mean_kept);
}
