//! `egodrive-node`: the runtime behind iceoryx2 (see the library docs). Runs until SIGINT or
//! SIGTERM, then prints its summary and leaves the domain (exit status 0).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::{Parser, ValueEnum};
use egodrive_ipc::{RuntimeSettings, WaitMode};
use egodrive_node::{NodeOptions, NoiseSource};

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum WaitArg {
    /// Sleep on iceoryx2 events (WaitSet).
    Blocking,
    /// Spin on the subscribers.
    BusyPoll,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum NoiseArg {
    /// Act on the policy's mean (deployment, HIL).
    Deterministic,
    /// Act in sampled mode with the trainer's draws (training).
    Trainer,
}

#[derive(Parser)]
#[command(name = "egodrive-node", about = "egodrive's runtime behind iceoryx2")]
struct Cli {
    /// iceoryx2 domain: only processes of the same domain see each other.
    #[arg(long, default_value = "default")]
    domain: String,
    /// Weight file to start with, run with the runtime settings it records as trained with
    /// (a file of weight format before 4 records none: then the runtime's defaults, with a
    /// warning); otherwise wait for the policy service, whose policies carry their settings.
    #[arg(long)]
    policy: Option<PathBuf>,
    /// The vehicle's controller ranges, a TOML file of the keys of the simulator's
    /// `[sim.controller]` table (min_speed, max_speed, min_accel, max_accel, max_lateral_accel,
    /// max_jerk, max_curvature, max_dkappa_ds, …; missing keys keep their defaults). A policy
    /// whose safety limits allow more than these is refused: at start-up the node exits with
    /// an error naming the limit; a policy sent later is refused and the previous one kept.
    /// Default: the simulator's default controller (DESIGN §5).
    #[arg(long)]
    vehicle: Option<PathBuf>,
    /// Blocking or busy-poll waiting.
    #[arg(long, value_enum, default_value_t = WaitArg::Blocking)]
    wait: WaitArg,
    /// Noise source.
    #[arg(long, value_enum, default_value_t = NoiseArg::Deterministic)]
    noise: NoiseArg,
    /// Watchdog deadline for observations, ms.
    #[arg(long, default_value_t = 200)]
    deadline_ms: u64,
}

fn run(cli: Cli) -> Result<()> {
    // Before the node exists, so a signal never finds the default action (a dead node left).
    let stop = egodrive_ipc::shutdown::stop_on_termination_signals()?;
    let mut opts = NodeOptions::new(cli.domain.parse()?);
    opts.wait = match cli.wait {
        WaitArg::Blocking => WaitMode::Blocking,
        WaitArg::BusyPoll => WaitMode::BusyPoll,
    };
    opts.noise = match cli.noise {
        NoiseArg::Deterministic => NoiseSource::Deterministic,
        NoiseArg::Trainer => NoiseSource::Trainer,
    };
    opts.deadline = Duration::from_millis(cli.deadline_ms.max(1));
    if let Some(path) = &cli.vehicle {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        opts.vehicle = toml::from_str(&text).with_context(|| format!("in {}", path.display()))?;
    }
    let initial = match &cli.policy {
        Some(p) => {
            let weights = std::fs::read(p).with_context(|| format!("reading {}", p.display()))?;
            let settings = egodrive_node::recorded_settings(&weights).unwrap_or_else(|| {
                log::warn!(
                    "{} records no runtime settings (weight format before 4): running it with the runtime's defaults",
                    p.display()
                );
                RuntimeSettings::default()
            });
            Some((weights, settings))
        }
        None => None,
    };
    let stats = egodrive_node::run(&opts, initial, stop)?;
    println!("node: {} commands, {} watchdog stops, {} policies", stats.commands, stats.watchdog, stats.policies);
    Ok(())
}

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("egodrive-node: {e:#}");
            ExitCode::FAILURE
        }
    }
}
