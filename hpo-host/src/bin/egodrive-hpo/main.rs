//! `egodrive-hpo`: the EGO hyperparameter study, its trial children and the optimiser benchmark.
//!
//! Exit codes: 0 success, 1 error, 2 usage error (clap).

mod cli;
mod cluster;
mod policy;

use std::process::ExitCode;

/// Keeps the trainer's large tensor buffers mapped between minibatches (see Cargo.toml).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    match cli::run() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}
