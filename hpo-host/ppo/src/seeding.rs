//! Random draws from burn's process-wide generator, each right after its seed.

use std::sync::{Mutex, PoisonError};

use burn::prelude::*;

/// Runs `draw` right after seeding burn's random number generator with `seed`, with no other
/// seeded draw of this process in between; `draw` must not call this again (it would wait
/// on itself).
///
/// burn's CPU backend keeps one generator per process (`Device::seed` resets it), so two
/// threads that each seed and then draw, the tests of one test binary or a caller's pool of
/// trainings, interleave their draws and start from weights that no seed names. Every draw
/// from it in this crate goes through here.
pub fn seeded_draw<T>(device: &Device, seed: u64, draw: impl FnOnce() -> T) -> T {
    static GENERATOR: Mutex<()> = Mutex::new(());
    let _turn = GENERATOR.lock().unwrap_or_else(PoisonError::into_inner);
    device.seed(seed);
    draw()
}
