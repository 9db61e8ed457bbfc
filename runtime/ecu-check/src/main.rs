//! A bare-metal firmware image for a Cortex-M4F/M7 ECU (`thumbv7em-none-eabihf`) that
//! loads a policy and calls `Runtime::step` forever. It exists to be *linked*:
//!
//! - there is no global allocator, so any allocation in the runtime fails the link;
//! - the panic handler calls a symbol that exists nowhere, so the link also fails if the
//!   optimiser leaves any panic path (bounds check, overflow, unwrap, ...) reachable from
//!   `Runtime::new` or `Runtime::step`. Inputs pass through `black_box`, so nothing is
//!   proven by constant folding.
//!
//! `cargo build -p egodrive-ecu-check --profile ecu --target thumbv7em-none-eabihf`
//! (run by `.ci/run`). On a host target it is an empty program.
#![cfg_attr(target_os = "none", no_std, no_main)]

#[cfg(target_os = "none")]
mod firmware {
    use core::hint::black_box;

    use egodrive_runtime::{Mode, Runtime, RuntimeConfig};
    use egodrive_shared::{Class, Command, EgoState, Observation, SegmentationImage};

    #[repr(C, align(16))]
    struct Aligned<const N: usize>([u8; N]);

    /// The golden test's policy, linked into flash.
    static WEIGHTS: Aligned<{ include_bytes!("../../tests/fixtures/golden-small.policy").len() }> =
        Aligned(*include_bytes!("../../tests/fixtures/golden-small.policy"));

    unsafe extern "C" {
        /// Defined nowhere: referencing it means a panic is reachable.
        fn egodrive_runtime_panic_is_reachable() -> !;
    }

    #[cfg(feature = "locate-panics")]
    #[panic_handler]
    fn panic(_: &core::panic::PanicInfo) -> ! {
        loop {
            core::hint::spin_loop();
        }
    }

    #[cfg(not(feature = "locate-panics"))]
    #[panic_handler]
    fn panic(_: &core::panic::PanicInfo) -> ! {
        // SAFETY: never executed in a linked image: if this call survives optimisation the
        // link fails on the undefined symbol, which is the point of this crate.
        unsafe { egodrive_runtime_panic_is_reachable() }
    }

    #[unsafe(no_mangle)]
    pub extern "C" fn _start() -> ! {
        let weights: &[u8] = black_box(&WEIGHTS.0[..]);
        let Ok(mut runtime) = Runtime::new(weights, black_box(RuntimeConfig::default())) else {
            loop {
                core::hint::spin_loop();
            }
        };
        let ego = EgoState { speed: 10.0, ..EgoState::default() };
        let obs = black_box(Observation::new(0, 0, 0, ego, SegmentationImage::filled(Class::Road)));
        let mut cmd = Command::default();
        let mut now = 0u64;
        // The control of the check: with `panic-canary` a reachable bounds check is added,
        // and the link must fail (CI asserts it), proving the check is not vacuous.
        #[cfg(feature = "panic-canary")]
        black_box([1u8, 2, 3][black_box(7usize)]);
        loop {
            let mode = black_box(Mode::Sampled(black_box([0.5; 12])));
            let status = runtime.step(black_box(&obs), mode, black_box(now), &mut cmd);
            black_box((&cmd, status));
            now = now.wrapping_add(100_000_000);
        }
    }
}

#[cfg(not(target_os = "none"))]
fn main() {}
