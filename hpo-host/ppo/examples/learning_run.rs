//! A training run printing one line per update, for experiments before the CLI lands:
//! `cargo run --release -p egodrive-ppo --example learning_run -- quick 40`.

use egodrive_ppo::{Preset, TrainConfig, train};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let preset: Preset = args.next().unwrap_or_else(|| "quick".into()).parse()?;
    let mut cfg = TrainConfig::preset(preset);
    if let Some(n) = args.next() {
        cfg.ppo.max_updates = n.parse()?;
    }
    let t = std::time::Instant::now();
    let report = train(&cfg, |m| {
        println!(
            "{:4} steps {:7} eps {:3} ret {:8.2} ±{:6.2} max {:8.2} len {:6.1} pl {:+.4} vl {:.4} ent {:.3} kl {:.4} clip {:.3} rej {:.3} int {:.3} {:.0} steps/s t={:.0}s",
            m.update,
            m.env_steps,
            m.episodes,
            m.mean_return,
            m.std_return,
            m.max_return,
            m.mean_length,
            m.policy_loss,
            m.value_loss,
            m.entropy,
            m.approx_kl,
            m.clip_fraction,
            m.reject_rate,
            m.intervention_rate,
            m.steps_per_second,
            t.elapsed().as_secs_f32()
        )
    })?;
    println!("best objective {:.2} at update {}", report.best_return, report.best_update);
    Ok(())
}
