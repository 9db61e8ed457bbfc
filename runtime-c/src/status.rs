//! Status codes: what went wrong, as a number C can switch on, and a message for each.

use core::ffi::CStr;

use egodrive_runtime::{LoadError, Status};
use egodrive_shared::WeightError;

/// What an `egodrive_*` call returns. 0 is success; every other code names one failure, and
/// `egodrive_status_message` gives its text. The `Weights*` codes and the last three
/// (`TrajectoryConfig`, `SafetyLimits`, `Camera`) are the runtime's load errors, one code per
/// variant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(i32)]
pub enum EgodriveStatus {
    /// Success.
    Ok = 0,
    /// A pointer argument that may not be null was null.
    NullPointer = 1,
    /// A pointer argument was not aligned for its type.
    Misaligned = 2,
    /// The runtime memory is smaller than `egodrive_runtime_memory_size()`.
    MemoryTooSmall = 3,
    /// The runtime memory holds no runtime: `egodrive_runtime_init` was not called on it, or
    /// failed.
    NotInitialized = 4,
    /// A length argument is larger than the address space allows.
    BadLength = 5,
    /// Weight file: shorter than its preamble or than the lengths it declares.
    WeightsTruncated = 10,
    /// Weight file: longer than the lengths it declares.
    WeightsTrailingBytes = 11,
    /// Weight file: not an egodrive weight file.
    WeightsBadMagic = 12,
    /// Weight file: a format version this runtime does not know.
    WeightsUnsupportedVersion = 13,
    /// Weight file: header or data length above the limits, or data not a multiple of 16.
    WeightsBadLength = 14,
    /// Weight file: the CRC-32 trailer does not match (corrupted).
    WeightsCrcMismatch = 15,
    /// Weight file: the header does not decode.
    WeightsHeaderDecode = 16,
    /// Weight file: the layout fingerprint differs from this runtime's.
    WeightsLayoutMismatch = 17,
    /// Weight file: the network shape is not one this runtime can run.
    WeightsShape = 18,
    /// Weight file: a tensor has the wrong kind or shape.
    WeightsTensorShape = 19,
    /// Weight file: a tensor lies outside the data region or is misaligned.
    WeightsTensorPlacement = 20,
    /// Weight file: the bytes do not start on a 16-byte boundary.
    WeightsMisaligned = 21,
    /// Weight file: a parameter is NaN or infinite.
    WeightsNonFinite = 22,
    /// Weight file: the runtime settings it records are not usable.
    WeightsBadSettings = 23,
    /// Config: the trajectory config has a non-finite or non-positive value, or a lateral
    /// frame that is none of `EgodriveLateralFrame_EGO`, `EgodriveLateralFrame_LANE` and
    /// `EgodriveLateralFrame_LANE_TARGETS`.
    TrajectoryConfig = 30,
    /// Config: the safety limits have a non-finite or non-positive value.
    SafetyLimits = 31,
    /// Config: the camera model is not usable.
    Camera = 32,
}

impl From<LoadError> for EgodriveStatus {
    fn from(e: LoadError) -> Self {
        // Exhaustive on purpose: a new load error must get a code of its own.
        match e {
            LoadError::Weights(w) => match w {
                WeightError::Truncated { .. } => Self::WeightsTruncated,
                WeightError::TrailingBytes { .. } => Self::WeightsTrailingBytes,
                WeightError::BadMagic => Self::WeightsBadMagic,
                WeightError::UnsupportedVersion(_) => Self::WeightsUnsupportedVersion,
                WeightError::BadLength => Self::WeightsBadLength,
                WeightError::CrcMismatch { .. } => Self::WeightsCrcMismatch,
                WeightError::HeaderDecode => Self::WeightsHeaderDecode,
                WeightError::LayoutMismatch { .. } => Self::WeightsLayoutMismatch,
                WeightError::Shape(_) => Self::WeightsShape,
                WeightError::TensorShape { .. } => Self::WeightsTensorShape,
                WeightError::TensorPlacement { .. } => Self::WeightsTensorPlacement,
                WeightError::Misaligned => Self::WeightsMisaligned,
                WeightError::NonFinite { .. } => Self::WeightsNonFinite,
                WeightError::BadSettings => Self::WeightsBadSettings,
            },
            LoadError::TrajectoryConfig => Self::TrajectoryConfig,
            LoadError::SafetyLimits => Self::SafetyLimits,
            LoadError::Camera => Self::Camera,
        }
    }
}

impl EgodriveStatus {
    /// Every code, in numeric order.
    const ALL: [EgodriveStatus; 23] = [
        Self::Ok,
        Self::NullPointer,
        Self::Misaligned,
        Self::MemoryTooSmall,
        Self::NotInitialized,
        Self::BadLength,
        Self::WeightsTruncated,
        Self::WeightsTrailingBytes,
        Self::WeightsBadMagic,
        Self::WeightsUnsupportedVersion,
        Self::WeightsBadLength,
        Self::WeightsCrcMismatch,
        Self::WeightsHeaderDecode,
        Self::WeightsLayoutMismatch,
        Self::WeightsShape,
        Self::WeightsTensorShape,
        Self::WeightsTensorPlacement,
        Self::WeightsMisaligned,
        Self::WeightsNonFinite,
        Self::WeightsBadSettings,
        Self::TrajectoryConfig,
        Self::SafetyLimits,
        Self::Camera,
    ];

    /// The code for a number, if it is one.
    pub fn from_code(code: i32) -> Option<Self> {
        Self::ALL.into_iter().find(|s| *s as i32 == code)
    }

    /// A short, static, NUL-terminated description.
    pub const fn message(self) -> &'static CStr {
        match self {
            Self::Ok => c"ok",
            Self::NullPointer => c"a pointer argument was null",
            Self::Misaligned => c"a pointer argument is not aligned for its type",
            Self::MemoryTooSmall => c"runtime memory is smaller than egodrive_runtime_memory_size()",
            Self::NotInitialized => c"runtime memory holds no runtime (egodrive_runtime_init not called, or it failed)",
            Self::BadLength => c"a length is larger than the address space allows",
            Self::WeightsTruncated => c"weight file truncated",
            Self::WeightsTrailingBytes => c"weight file has trailing bytes",
            Self::WeightsBadMagic => c"not an egodrive weight file (bad magic)",
            Self::WeightsUnsupportedVersion => c"weight format version not supported",
            Self::WeightsBadLength => c"weight file declares an invalid header or data length",
            Self::WeightsCrcMismatch => c"weight file corrupted (CRC mismatch)",
            Self::WeightsHeaderDecode => c"weight file header does not decode",
            Self::WeightsLayoutMismatch => c"weight layout fingerprint differs from this runtime's",
            Self::WeightsShape => c"network shape not supported",
            Self::WeightsTensorShape => c"a tensor has the wrong kind or shape",
            Self::WeightsTensorPlacement => c"a tensor is misplaced in the data region",
            Self::WeightsMisaligned => c"weight bytes must start on a 16-byte boundary",
            Self::WeightsNonFinite => c"a tensor holds a non-finite value",
            Self::WeightsBadSettings => c"weight file records runtime settings that are not usable",
            Self::TrajectoryConfig => {
                c"trajectory config has a non-finite or non-positive value, or an unknown lateral frame"
            }
            Self::SafetyLimits => c"safety limits have a non-finite or non-positive value",
            Self::Camera => c"camera model is not usable",
        }
    }
}

/// What one successful step did (the Rust `Status`): the command's safety report says which
/// rules acted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum EgodriveOutcome {
    /// The policy's trajectory went out untouched.
    Nominal = 0,
    /// A safety rule changed the trajectory.
    Intervened = 1,
    /// The minimum-risk manoeuvre went out.
    MinimumRisk = 2,
}

impl From<Status> for EgodriveOutcome {
    fn from(s: Status) -> Self {
        match s {
            Status::Nominal => Self::Nominal,
            Status::Intervened => Self::Intervened,
            Status::MinimumRisk => Self::MinimumRisk,
        }
    }
}

/// Writes a message into a caller's byte buffer as `snprintf` does: truncated, always
/// NUL-terminated when the buffer has room for it, counting the full length.
pub(crate) struct MessageWriter<'b> {
    buf: &'b mut [u8],
    /// Bytes of the full message so far (may exceed the buffer).
    len: usize,
}

impl<'b> MessageWriter<'b> {
    pub(crate) fn new(buf: &'b mut [u8]) -> Self {
        Self { buf, len: 0 }
    }

    pub(crate) fn push(&mut self, s: &str) {
        // The last byte of the buffer is kept for the NUL.
        let room = self.buf.len().saturating_sub(1);
        let start = self.len.min(room);
        if let Some(dst) = self.buf.get_mut(start..room) {
            for (d, b) in dst.iter_mut().zip(s.bytes()) {
                *d = b;
            }
        }
        self.len = self.len.saturating_add(s.len());
    }

    pub(crate) fn load_error(&mut self, e: &LoadError) {
        use core::fmt::Write;
        // `write_str` below never fails, so neither does this.
        let _ = write!(self, "{e}");
    }

    /// NUL-terminates and returns the full length.
    pub(crate) fn finish(self) -> usize {
        let end = self.len.min(self.buf.len().saturating_sub(1));
        if let Some(b) = self.buf.get_mut(end) {
            *b = 0;
        }
        self.len
    }
}

impl core::fmt::Write for MessageWriter<'_> {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        self.push(s);
        Ok(())
    }
}
