//! The runtime's static memory, weights excluded: everything it needs lives inside
//! `Runtime` (no heap), so its size is the RAM budget an ECU integrator must reserve.

use egodrive_runtime::{Policy, Runtime, Scratch};

/// Budget: a quarter of a Cortex-M7's typical 512 KiB SRAM.
const BUDGET: usize = 128 * 1024;

#[test]
fn static_memory_fits_the_ecu_budget() {
    let (rt, policy, scratch) =
        (std::mem::size_of::<Runtime>(), std::mem::size_of::<Policy>(), std::mem::size_of::<Scratch>());
    println!(
        "static memory: Runtime {rt} B (policy tables {policy} B, activation arena {scratch} B); weights excluded"
    );
    assert!(rt <= BUDGET, "Runtime is {rt} B, over the {BUDGET} B budget");
    assert!(policy + scratch <= rt);
}
