//! `egodrive-hpo`: the EGO hyperparameter study, its trial children and the optimiser benchmark.
//!
//! Exit codes: 0 success, 1 error, 2 usage error (clap).

mod cli;
mod cluster;
mod policy;
mod presets;

use std::process::ExitCode;

/// Keeps the trainer's large tensor buffers mapped between minibatches (see Cargo.toml).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// `mi_option_purge_delay`: its index in mimalloc's `mi_option_t` (mimalloc.h, the same in
/// its v2 and v3 lines); the Rust bindings name no constant for it.
const MI_OPTION_PURGE_DELAY: libmimalloc_sys::mi_option_t = 15;

/// Tells mimalloc never to return freed memory to the kernel (purge delay −1), unless
/// `MIMALLOC_PURGE_DELAY` says otherwise. With its default 10 ms delay the PPO update's
/// buffers, freed and reallocated every minibatch, were handed back and zero-faulted in again:
/// 21 ms per quick minibatch instead of 13 over 200 minibatches (`bench ppo`). The cost is a
/// process that keeps its peak heap until it exits, which a training run reaches anyway.
fn keep_freed_memory_mapped() {
    if std::env::var_os("MIMALLOC_PURGE_DELAY").is_none() {
        // SAFETY: mi_option_set only stores a value in mimalloc's option table (an atomic
        // store); mimalloc documents options as settable at any time, and no thread runs yet.
        unsafe { libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, -1) }
    }
}

fn main() -> ExitCode {
    keep_freed_memory_mapped();
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    match cli::run() {
        Ok(code) => code,
        // A reader that stopped early (`trials | head`) is not an error, as for other tools.
        Err(e) if is_broken_pipe(&e) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}

/// Whether `e` comes from writing to a closed pipe (EPIPE: Rust ignores SIGPIPE).
fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| c.downcast_ref::<std::io::Error>().is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe))
}
