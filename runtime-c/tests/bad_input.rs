//! Bad arguments over the C interface get a status (the C side's own checks, under
//! sanitizers, are in c/host_harness.c).

use core::ffi::{CStr, c_void};
use core::ptr::null;

use egodrive_runtime_c::ffi::*;
use egodrive_runtime_c::{EGODRIVE_RUNTIME_MEMORY_SIZE, EgodriveRuntimeConfig, EgodriveStatus};
use egodrive_shared::weights::AlignedBytes;
use egodrive_shared::{Class, Command, EgoState, LateralFrame, Observation, SegmentationImage};

const WEIGHTS: &[u8] = include_bytes!("../../runtime/tests/fixtures/golden-small.policy");

#[repr(C, align(16))]
struct Memory([u8; EGODRIVE_RUNTIME_MEMORY_SIZE + 16]);

fn memory(fill: u8) -> Box<Memory> {
    Box::new(Memory([fill; EGODRIVE_RUNTIME_MEMORY_SIZE + 16]))
}

fn message(mem: *const c_void) -> String {
    let mut buf = [0 as core::ffi::c_char; 128];
    // SAFETY: a live buffer of its stated length.
    unsafe { egodrive_runtime_error_message(mem, buf.as_mut_ptr(), buf.len()) };
    // SAFETY: the function NUL-terminates within the buffer.
    unsafe { CStr::from_ptr(buf.as_ptr()) }.to_string_lossy().into_owned()
}

#[test]
fn every_bad_argument_gets_its_status() {
    let weights = AlignedBytes::from_slice(WEIGHTS);
    let obs = Observation::new(
        0,
        1,
        0,
        EgoState { speed: 5.0, ..EgoState::default() },
        SegmentationImage::filled(Class::Road),
    );
    let mut cmd = Command::default();
    for fill in [0x00, 0xa5] {
        let mut m = memory(fill);
        let mem = m.0.as_mut_ptr().cast::<c_void>();
        // SAFETY (all calls below): pointers are null, or to live values of the stated sizes.
        unsafe {
            assert_eq!(
                egodrive_runtime_step(mem, &obs, null(), 0, &mut cmd, core::ptr::null_mut()),
                EgodriveStatus::NotInitialized
            );
            assert_eq!(message(mem), "not initialized");
            assert_eq!(
                egodrive_runtime_init(core::ptr::null_mut(), 1 << 20, weights.as_ptr(), weights.len(), null()),
                EgodriveStatus::NullPointer
            );
            assert_eq!(
                egodrive_runtime_init(mem.byte_add(1), m.0.len() - 1, weights.as_ptr(), weights.len(), null()),
                EgodriveStatus::Misaligned
            );
            assert_eq!(
                egodrive_runtime_init(mem, egodrive_runtime_memory_size() - 1, weights.as_ptr(), weights.len(), null()),
                EgodriveStatus::MemoryTooSmall
            );
            assert_eq!(egodrive_runtime_init(mem, m.0.len(), null(), 0, null()), EgodriveStatus::NullPointer);
            assert_eq!(
                egodrive_runtime_init(mem, m.0.len(), weights.as_ptr(), 100, null()),
                EgodriveStatus::WeightsTruncated
            );
            assert!(message(mem).contains("truncated: needs"), "{}", message(mem));
            assert_eq!(
                egodrive_runtime_step(mem, &obs, null(), 0, &mut cmd, core::ptr::null_mut()),
                EgodriveStatus::NotInitialized
            );
            assert_eq!(
                egodrive_runtime_init(mem, m.0.len(), weights.as_ptr(), weights.len(), null()),
                EgodriveStatus::Ok
            );
            assert_eq!(message(mem), "ready");
            assert_eq!(
                egodrive_runtime_step(mem, null(), null(), 0, &mut cmd, core::ptr::null_mut()),
                EgodriveStatus::NullPointer
            );
            assert_eq!(
                egodrive_runtime_step(mem, &obs, null(), 0, core::ptr::null_mut(), core::ptr::null_mut()),
                EgodriveStatus::NullPointer
            );
            assert_eq!(
                egodrive_runtime_step(mem, &obs, null(), 0, &mut cmd, core::ptr::null_mut()),
                EgodriveStatus::Ok
            );
        }
    }
}

#[test]
fn an_unknown_lateral_frame_is_refused_at_init() {
    let weights = AlignedBytes::from_slice(WEIGHTS);
    let mut m = memory(0);
    let mem = m.0.as_mut_ptr().cast::<c_void>();
    let mut config = EgodriveRuntimeConfig::default();
    // SAFETY (all calls below): pointers to live values of the stated sizes.
    unsafe {
        assert_eq!(egodrive_runtime_config_default(&mut config), EgodriveStatus::Ok);
        assert_eq!(config.trajectory.lateral_frame, LateralFrame::LANE);
        config.trajectory.lateral_frame = LateralFrame(7);
        assert_eq!(
            egodrive_runtime_init(mem, m.0.len(), weights.as_ptr(), weights.len(), &config),
            EgodriveStatus::TrajectoryConfig
        );
        config.trajectory.lateral_frame = LateralFrame::EGO;
        assert_eq!(egodrive_runtime_init(mem, m.0.len(), weights.as_ptr(), weights.len(), &config), EgodriveStatus::Ok);
    }
}

#[test]
fn every_status_code_has_its_own_message() {
    let mut seen = std::collections::HashSet::new();
    for code in -1..64 {
        // SAFETY: the function returns a static NUL-terminated string for any code.
        let m = unsafe { CStr::from_ptr(egodrive_status_message(code)) }.to_str().unwrap().to_owned();
        assert!(!m.is_empty());
        seen.insert(m);
    }
    // 23 codes, each its own text, and one text for every unknown code.
    assert_eq!(seen.len(), 24);
}
