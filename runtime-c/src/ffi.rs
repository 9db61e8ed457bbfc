//! The `extern "C"` functions: the only `unsafe` code of the crate.
//!
//! Every function checks each pointer it is given (null, alignment) and each length before
//! it turns it into a reference, and answers a bad argument with an [`EgodriveStatus`], never
//! with undefined behaviour that the library could have detected. What it cannot detect is
//! the caller's part of the contract, stated in the header: pointers point to memory of the
//! stated size that no other thread writes during the call, and the weight bytes stay alive
//! and unchanged for as long as the runtime is used.

use core::ffi::{c_char, c_void};
use core::ptr;

use egodrive_runtime::{Mode, Runtime, RuntimeConfig};
use egodrive_shared::dims::ACTION_DIM;
use egodrive_shared::{Command, MESSAGE_VERSION, Observation};

use crate::config::EgodriveRuntimeConfig;
use crate::layout::{EGODRIVE_ABI_VERSION, EGODRIVE_PAYLOAD_LAYOUT_FINGERPRINT};
use crate::memory::{Slot, TAG_FAILED, TAG_READY, memory_align, memory_size};
use crate::status::{EgodriveOutcome, EgodriveStatus};

/// `p` as a reference-able pointer to `T`: non-null and aligned.
fn checked<T>(p: *const T) -> Result<*const T, EgodriveStatus> {
    if p.is_null() {
        Err(EgodriveStatus::NullPointer)
    } else if !p.is_aligned() {
        Err(EgodriveStatus::Misaligned)
    } else {
        Ok(p)
    }
}

/// `memory` as a slot pointer, checked for null and alignment.
fn slot_ptr(memory: *const c_void) -> Result<*const Slot, EgodriveStatus> {
    checked(memory.cast::<Slot>())
}

/// The slot's tag. SAFETY (caller): `slot` passed [`slot_ptr`] and points to at least
/// 8 readable bytes, the header's contract for runtime memory.
unsafe fn tag(slot: *const Slot) -> u64 {
    // SAFETY: aligned and non-null (checked), readable (the caller's contract). Read
    // volatile: the block may never have been written by Rust, so the compiler must not
    // assume anything about its content.
    unsafe { ptr::read_volatile(ptr::addr_of!((*slot).tag)) }
}

/// Bytes of runtime memory this library needs on this target (at most
/// `EGODRIVE_RUNTIME_MEMORY_SIZE`).
#[unsafe(no_mangle)]
pub extern "C" fn egodrive_runtime_memory_size() -> usize {
    memory_size()
}

/// Alignment of runtime memory this library needs on this target (at most
/// `EGODRIVE_RUNTIME_MEMORY_ALIGN`).
#[unsafe(no_mangle)]
pub extern "C" fn egodrive_runtime_memory_align() -> usize {
    memory_align()
}

/// Version of the observation and command messages (`MESSAGE_VERSION`, which an
/// observation's header must carry).
#[unsafe(no_mangle)]
pub extern "C" fn egodrive_message_version() -> u32 {
    MESSAGE_VERSION
}

/// Version of this C interface (`EGODRIVE_ABI_VERSION` of the header it was built with).
#[unsafe(no_mangle)]
pub extern "C" fn egodrive_abi_version() -> u32 {
    // The control of the bare-metal panic check: with `panic-canary` a reachable bounds check
    // is added, and the Cortex-M image's link must fail (scripts/c-abi.sh asserts it).
    #[cfg(feature = "panic-canary")]
    core::hint::black_box([1u8, 2, 3][core::hint::black_box(7usize)]);
    EGODRIVE_ABI_VERSION
}

/// The layout fingerprint of the payloads as this library lays them out: compare with the
/// header's `EGODRIVE_PAYLOAD_LAYOUT_FINGERPRINT` at start-up.
#[unsafe(no_mangle)]
pub extern "C" fn egodrive_payload_layout_fingerprint() -> u32 {
    EGODRIVE_PAYLOAD_LAYOUT_FINGERPRINT
}

/// A static, NUL-terminated description of a status code (of an unknown code, too).
#[unsafe(no_mangle)]
pub extern "C" fn egodrive_status_message(status: i32) -> *const c_char {
    match EgodriveStatus::from_code(status) {
        Some(s) => s.message().as_ptr(),
        None => c"unknown status code".as_ptr(),
    }
}

/// Writes the documented defaults into `*config`.
///
/// # Safety
/// `config` is null (refused) or points to writable memory for one `EgodriveRuntimeConfig`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn egodrive_runtime_config_default(config: *mut EgodriveRuntimeConfig) -> EgodriveStatus {
    match checked(config.cast_const()) {
        Ok(_) => {
            // SAFETY: non-null, aligned, writable (the caller's contract).
            unsafe { config.write(RuntimeConfig::default().into()) };
            EgodriveStatus::Ok
        }
        Err(e) => e,
    }
}

/// Creates a runtime in `memory` from a weight file and a config (null: the defaults).
///
/// On success the block holds a runtime that borrows `weights`: keep those bytes alive and
/// unchanged while it is used. On failure the block is marked failed (steps answer
/// `NotInitialized`) and `egodrive_runtime_error_message` gives the details.
///
/// # Safety
/// `memory` points to `memory_len` writable bytes; `weights` to `weights_len` readable bytes
/// (16-byte aligned, or the load fails with `WeightsMisaligned`); `config` is null or points
/// to one readable `EgodriveRuntimeConfig`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn egodrive_runtime_init(
    memory: *mut c_void,
    memory_len: usize,
    weights: *const u8,
    weights_len: usize,
    config: *const EgodriveRuntimeConfig,
) -> EgodriveStatus {
    let slot = match slot_ptr(memory) {
        Ok(s) => s.cast_mut(),
        Err(e) => return e,
    };
    if memory_len < memory_size() {
        return EgodriveStatus::MemoryTooSmall;
    }
    // SAFETY: `slot` is non-null and aligned, and the block is at least a slot long
    // (checked above); the tag goes first so that an early return leaves a block no step
    // takes for a runtime.
    unsafe { ptr::addr_of_mut!((*slot).tag).write_volatile(0) };
    if weights.is_null() {
        return EgodriveStatus::NullPointer;
    }
    if weights_len > isize::MAX as usize {
        return EgodriveStatus::BadLength;
    }
    let config = if config.is_null() {
        RuntimeConfig::default()
    } else {
        match checked(config) {
            // SAFETY: non-null, aligned, readable (the caller's contract); every bit
            // pattern of its fields (f32s, the frame's u32) is a valid value, and
            // `Runtime::new` checks them (an unknown frame is a `TrajectoryConfig` error).
            Ok(c) => unsafe { c.read() }.into(),
            Err(e) => return e,
        }
    };
    // SAFETY: non-null, at most isize::MAX long (checked), readable (the caller's
    // contract). `'static` stands for "as long as the caller keeps the bytes", the header's
    // contract; the runtime borrows them only through the slot the caller owns.
    let bytes: &'static [u8] = unsafe { core::slice::from_raw_parts(weights, weights_len) };
    // The result is written straight into the block, and the tag read back from it: the
    // runtime (about 100 KB) is not built on the stack and then moved.
    // SAFETY: as for the tag above (a place expression: nothing is read).
    let body = unsafe { ptr::addr_of_mut!((*slot).body) };
    // SAFETY: as for the tag above.
    unsafe { body.write(Runtime::new(bytes, config)) };
    // SAFETY: the body was just written by this function.
    let (tag, status) = match unsafe { &*body } {
        Ok(_) => (TAG_READY, EgodriveStatus::Ok),
        Err(e) => (TAG_FAILED, EgodriveStatus::from(*e)),
    };
    // SAFETY: as for the tag above; the tag goes last, so no block is ever tagged with a
    // body not yet written.
    unsafe { ptr::addr_of_mut!((*slot).tag).write_volatile(tag) };
    status
}

/// One decision: observation in, command out. `noise` is null for the deterministic mode
/// (the policy's mean, for deployment) or points to 12 standard-normal draws (sampled
/// mode). `outcome` may be null; otherwise it receives what the safety cage did (the
/// command's `safety.flags` say which rules acted). Never fails on the observation's
/// content: bad input yields the minimum-risk manoeuvre, as in Rust.
///
/// # Safety
/// `memory` is a block given to `egodrive_runtime_init`, whose weights are still alive;
/// `observation` points to one readable `EgodriveObservation`, `command` to one writable
/// `EgodriveCommand`, `noise` (if not null) to 12 readable floats, `outcome` (if not null)
/// to one writable `EgodriveOutcome`; no other thread uses them during the call.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn egodrive_runtime_step(
    memory: *mut c_void,
    observation: *const Observation,
    noise: *const f32,
    now_ns: u64,
    command: *mut Command,
    outcome: *mut EgodriveOutcome,
) -> EgodriveStatus {
    let slot = match slot_ptr(memory) {
        Ok(s) => s.cast_mut(),
        Err(e) => return e,
    };
    // SAFETY: checked pointer to the caller's runtime memory (the contract above).
    if unsafe { tag(slot) } != TAG_READY {
        return EgodriveStatus::NotInitialized;
    }
    let (obs, cmd) = match (checked(observation), checked(command.cast_const())) {
        (Ok(o), Ok(c)) => (o, c.cast_mut()),
        (Err(e), _) | (_, Err(e)) => return e,
    };
    if !outcome.is_null() && !outcome.is_aligned() {
        return EgodriveStatus::Misaligned;
    }
    let mode = if noise.is_null() {
        Mode::Deterministic
    } else {
        match checked(noise.cast::<[f32; ACTION_DIM]>()) {
            // SAFETY: non-null, aligned, 12 readable floats (the caller's contract).
            Ok(n) => Mode::Sampled(unsafe { n.read() }),
            Err(e) => return e,
        }
    };
    // SAFETY: the tag says the body holds a runtime this library wrote; the caller does not
    // use the block from another thread during the call. The observation is plain data
    // (every bit pattern valid), read in place.
    let (runtime, obs) = unsafe {
        match &mut *ptr::addr_of_mut!((*slot).body) {
            Ok(rt) => (rt, &*obs),
            Err(_) => return EgodriveStatus::NotInitialized,
        }
    };
    // The command is built here and copied out whole, so the caller's buffer may hold
    // anything before the call.
    let mut out = Command::default();
    let status = runtime.step(obs, mode, now_ns, &mut out);
    // SAFETY: non-null, aligned, writable (checked and the caller's contract).
    unsafe {
        cmd.write(out);
        if !outcome.is_null() {
            outcome.write(status.into());
        }
    }
    EgodriveStatus::Ok
}

/// The CRC-32 of the weight file the runtime in `memory` was created from.
///
/// # Safety
/// As `egodrive_runtime_step` for `memory`; `policy_id` points to one writable `uint32_t`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn egodrive_runtime_policy_id(memory: *const c_void, policy_id: *mut u32) -> EgodriveStatus {
    let (slot, out) = match (slot_ptr(memory), checked(policy_id.cast_const())) {
        (Ok(s), Ok(p)) => (s, p.cast_mut()),
        (Err(e), _) | (_, Err(e)) => return e,
    };
    // SAFETY: checked pointer to the caller's runtime memory; read only under the ready tag.
    unsafe {
        if tag(slot) != TAG_READY {
            return EgodriveStatus::NotInitialized;
        }
        match &*ptr::addr_of!((*slot).body) {
            Ok(rt) => out.write(rt.policy_id()),
            Err(_) => return EgodriveStatus::NotInitialized,
        }
    }
    EgodriveStatus::Ok
}

/// Writes, NUL-terminated and truncated to `len` bytes, why the last `egodrive_runtime_init`
/// on `memory` failed, with its details (lengths, CRCs, the tensor); "ready" for a runtime
/// that loaded, "not initialized" for a block never given to `init`. Returns the length the
/// full message needs, without the NUL (as `snprintf`); 0 when `memory` or `buf` is null or
/// `memory` misaligned.
///
/// # Safety
/// `memory` points to runtime memory (initialised or not); `buf` to `len` writable bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn egodrive_runtime_error_message(memory: *const c_void, buf: *mut c_char, len: usize) -> usize {
    let Ok(slot) = slot_ptr(memory) else { return 0 };
    if buf.is_null() || len > isize::MAX as usize {
        return 0;
    }
    // SAFETY: non-null, at most isize::MAX long (checked), writable (the caller's contract).
    let out = unsafe { core::slice::from_raw_parts_mut(buf.cast::<u8>(), len) };
    let mut w = crate::status::MessageWriter::new(out);
    // SAFETY: checked pointer to the caller's runtime memory; the body is read only under
    // a tag this library wrote.
    unsafe {
        match tag(slot) {
            TAG_READY => w.push("ready"),
            TAG_FAILED => match &*ptr::addr_of!((*slot).body) {
                Err(e) => w.load_error(e),
                Ok(_) => w.push("ready"),
            },
            _ => w.push("not initialized"),
        }
    }
    w.finish()
}
