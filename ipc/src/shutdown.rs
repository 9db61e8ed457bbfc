//! Orderly stops on SIGINT and SIGTERM for the long-running binaries (`egodrive-sim serve`,
//! `egodrive-node`).
//!
//! iceoryx2's own signal handling stays off in [`crate::Services`] (the trainer opens the same
//! services in-process and must keep its Ctrl-C), and it would not be enough here: its flag is
//! installed only on the first check and is reset by unrelated iceoryx2 calls. Instead the first
//! SIGINT or SIGTERM sets the process's stop flag, which the serving loops poll at least once per
//! decision period or watchdog deadline, so they return, print their summary and drop their
//! iceoryx2 node (which removes it from the domain). A second signal while the first is being
//! handled ends the process at once with exit status 1, in case a stop ever hangs.

use std::sync::Mutex;
use std::sync::atomic::AtomicBool;

use signal_hook::consts::signal::{SIGINT, SIGTERM};

use crate::{IpcError, Result};

/// The process's stop flag, set by SIGINT and SIGTERM once [`stop_on_termination_signals`] ran.
static STOP: AtomicBool = AtomicBool::new(false);

/// Whether the handlers are registered (a second call must not register them twice).
static INSTALLED: Mutex<bool> = Mutex::new(false);

/// Registers the SIGINT and SIGTERM handlers (once per process) and returns the stop flag
/// they set; pass it as the `stop` argument of the serving loop. Call it first thing in
/// `main`, before opening any service, so no signal finds the default action (which would
/// kill the process and leave its node behind as a dead one).
pub fn stop_on_termination_signals() -> Result<&'static AtomicBool> {
    let mut installed = INSTALLED.lock().unwrap_or_else(|e| e.into_inner());
    if !*installed {
        for signal in [SIGINT, SIGTERM] {
            // The conditional exit must be registered first: it sees the flag as the previous
            // signal left it, so only a second signal exits.
            signal_hook::flag::register_conditional_shutdown(signal, 1, &STOP)
                .and_then(|_| signal_hook::flag::register(signal, &STOP))
                .map_err(|source| IpcError::Signal { signal, source })?;
        }
        *installed = true;
    }
    Ok(&STOP)
}
