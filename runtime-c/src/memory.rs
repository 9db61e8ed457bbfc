//! The caller-provided block the runtime lives in.
//!
//! C cannot see the Rust `Runtime`'s layout, so the caller provides a block of at least
//! [`EGODRIVE_RUNTIME_MEMORY_SIZE`] bytes aligned to [`EGODRIVE_RUNTIME_MEMORY_ALIGN`]
//! (`egodrive_runtime_memory_size()` gives the exact need of the target, which may be less)
//! and the library writes a [`Slot`] into it. The slot starts with a tag, so that a block
//! never initialised, or whose `init` failed, is refused by `step` rather than read.

use egodrive_runtime::{LoadError, Runtime};

/// Bytes of runtime memory the caller provides: an upper bound for every supported target
/// (`egodrive_runtime_memory_size()` is the exact figure of the target it runs on).
pub const EGODRIVE_RUNTIME_MEMORY_SIZE: usize = 106_496;

/// Alignment, in bytes, of the runtime memory the caller provides.
pub const EGODRIVE_RUNTIME_MEMORY_ALIGN: usize = 16;

/// Tag of a block holding a runtime ready to step.
pub(crate) const TAG_READY: u64 = 0x4547_4f44_5256_5244; // "EGODRVRD"
/// Tag of a block whose `init` failed: it holds the load error, for its message.
pub(crate) const TAG_FAILED: u64 = 0x4547_4f44_5256_4641; // "EGODRVFA"

/// What the library keeps in the caller's block.
#[repr(C, align(16))]
pub(crate) struct Slot {
    /// [`TAG_READY`], [`TAG_FAILED`], or anything else (not initialised).
    pub(crate) tag: u64,
    /// Meaningful only under the two tags above.
    pub(crate) body: Body,
}

/// The slot's content: the runtime, borrowing weights the caller keeps alive (hence
/// `'static` here: the header's contract, not the compiler's), or why `init` failed. The
/// result of `Runtime::new` itself, so that it is built in the caller's block rather than on
/// the stack and moved (measured: the stack peak of init, README).
pub(crate) type Body = Result<Runtime<'static>, LoadError>;

const _: () = assert!(size_of::<Slot>() <= EGODRIVE_RUNTIME_MEMORY_SIZE);
const _: () = assert!(align_of::<Slot>() <= EGODRIVE_RUNTIME_MEMORY_ALIGN);
const _: () = assert!(EGODRIVE_RUNTIME_MEMORY_SIZE.is_multiple_of(EGODRIVE_RUNTIME_MEMORY_ALIGN));

/// Exact bytes of runtime memory on this target.
pub const fn memory_size() -> usize {
    size_of::<Slot>()
}

/// Exact alignment of runtime memory on this target.
pub const fn memory_align() -> usize {
    align_of::<Slot>()
}
