//! The bare-metal panic handler: one that cannot link if a panic is reachable.

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    // Declared inside the handler, so that cbindgen (which reads no function bodies) does
    // not put it in the header.
    unsafe extern "C" {
        /// Defined nowhere: a program whose link keeps a reference to it has a reachable
        /// panic in the runtime or this interface (bounds check, overflow, unwrap, ...).
        fn egodrive_runtime_panic_is_reachable() -> !;
    }
    // SAFETY: never executed in a linked image: if this call survives optimisation and
    // `--gc-sections`, the link fails on the undefined symbol, which is the point.
    unsafe { egodrive_runtime_panic_is_reachable() }
}
