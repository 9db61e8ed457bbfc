//! The policy weight file (DESIGN §3): bytes, not models.
//!
//! ```text
//! offset  size  field
//! 0       8     magic  b"EGODRVW\0"
//! 8       4     format version (u32 LE) = 4 (1 to 3 are still read: see `legacy`)
//! 12      4     header length H (u32 LE), ≤ MAX_HEADER_LEN
//! 16      4     tensor data length D (u32 LE), multiple of 16
//! 20      4     reserved, 0
//! 24      H     header, postcard-encoded WeightHeader
//! …             zero padding to the next multiple of 16 = data offset
//! data    D     little-endian f32 tensors, each at a 16-byte-aligned offset, in table order
//! end-4   4     CRC-32/ISO-HDLC of every byte before it (u32 LE)
//! ```
//!
//! Decoding and validation need no allocator: [`WeightFile::parse`] borrows the tensors in
//! place from the byte slice (flash-friendly), which must start 16-byte aligned. A reader
//! refuses a version it does not know rather than guessing.

#[cfg(feature = "std")]
mod encode;
mod legacy;

#[cfg(feature = "std")]
pub use encode::{AlignedBytes, EncodeError, PolicyMetadata, assemble, encode, restamp};

use serde::{Deserialize, Serialize};

use crate::config::RuntimeSettings;
use crate::network::{Activation, NetworkShape, ShapeError, TENSOR_COUNT, TensorKind, TensorSpec, layout_fingerprint};

/// File magic.
pub const MAGIC: [u8; 8] = *b"EGODRVW\0";
/// The format version this crate writes. Version 2 added [`NetworkShape::ego_inputs`] to the
/// header, version 3 [`NetworkShape::plans`], version 4 [`WeightHeader::settings`]; files of
/// versions 1 (image-only networks), 2 (networks of one plan) and 3 (no recorded settings)
/// are still read.
pub const FORMAT_VERSION: u32 = 4;
/// Bytes of the fixed preamble before the header.
pub const PREAMBLE_LEN: usize = 24;
/// Largest accepted header.
pub const MAX_HEADER_LEN: usize = 4096;
/// Alignment of the data region and of every tensor, bytes.
pub const TENSOR_ALIGN: usize = 16;
/// Longest training-run id.
pub const RUN_ID_MAX: usize = 48;
/// Longest hyperparameter name.
pub const HYPERPARAMETER_NAME_MAX: usize = 32;
/// Most hyperparameters recorded in a header.
pub const MAX_HYPERPARAMETERS: usize = 16;
/// Largest accepted tensor data region (the paper network needs ≈5.4 MB).
pub const MAX_DATA_LEN: usize = 16 << 20;

const MAGIC_RANGE: core::ops::Range<usize> = 0..8;
const VERSION_RANGE: core::ops::Range<usize> = 8..12;
const HEADER_LEN_RANGE: core::ops::Range<usize> = 12..16;
const DATA_LEN_RANGE: core::ops::Range<usize> = 16..20;

/// The CRC used for the trailer and fingerprints.
pub(crate) const CRC32: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

/// One recorded training hyperparameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Hyperparameter {
    /// Name, e.g. `learning_rate`.
    pub name: heapless::String<HYPERPARAMETER_NAME_MAX>,
    /// Value.
    pub value: f64,
}

/// Where one tensor sits in the data region.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct TensorDescriptor {
    /// Kind and shape.
    pub spec: TensorSpec,
    /// Byte offset from the start of the data region; a multiple of 16.
    pub offset: u32,
}

/// The postcard-encoded header.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WeightHeader {
    /// Layer sizes.
    pub network: NetworkShape,
    /// Hidden activation.
    pub activation: Activation,
    /// [`layout_fingerprint`] of the writer's layout.
    pub layout_fingerprint: u32,
    /// Training run that produced the weights.
    pub run_id: heapless::String<RUN_ID_MAX>,
    /// Seed of that run.
    pub seed: u64,
    /// PPO update after which the weights were exported.
    pub update: u32,
    /// Hyperparameters of the run.
    pub hyperparameters: heapless::Vec<Hyperparameter, MAX_HYPERPARAMETERS>,
    /// Tensor table, in [`NetworkShape::tensors`] order.
    pub tensors: heapless::Vec<TensorDescriptor, TENSOR_COUNT>,
    /// The runtime settings the policy was trained with (trajectory scaling and frame, safety
    /// limits, camera): what a node or an evaluation runs it with unless told otherwise.
    /// `None` in files of versions 1 to 3, and in files written without them.
    pub settings: Option<RuntimeSettings>,
}

/// Why a weight file was refused. Each failure has its own variant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WeightError {
    /// Shorter than its preamble or than the lengths it declares.
    Truncated {
        /// Bytes the file needs.
        needed: usize,
        /// Bytes present.
        got: usize,
    },
    /// Longer than the lengths it declares.
    TrailingBytes {
        /// Bytes the file needs.
        expected: usize,
        /// Bytes present.
        got: usize,
    },
    /// Not an egodrive weight file.
    BadMagic,
    /// A format version this reader does not know.
    UnsupportedVersion(u32),
    /// Header or data length above the reader's limits, or data not a multiple of 16.
    BadLength,
    /// The CRC-32 trailer does not match: the file was corrupted.
    CrcMismatch {
        /// CRC stored in the file.
        stored: u32,
        /// CRC of the bytes.
        computed: u32,
    },
    /// The header is not valid postcard for [`WeightHeader`].
    HeaderDecode,
    /// The layout fingerprint differs from this reader's for the declared shape.
    LayoutMismatch {
        /// Fingerprint in the file.
        stored: u32,
        /// Fingerprint this reader expects.
        expected: u32,
    },
    /// The declared network shape is not one the runtime can run.
    Shape(ShapeError),
    /// Tensor `index` of the table has the wrong kind or shape for the declared network.
    TensorShape {
        /// Position in the tensor table.
        index: u8,
    },
    /// Tensor `index` lies outside the data region or is not 16-byte aligned.
    TensorPlacement {
        /// Position in the tensor table.
        index: u8,
    },
    /// The byte slice does not start on a 16-byte boundary, so tensors cannot be used in place.
    Misaligned,
    /// The recorded runtime settings are not usable: a limit not finite and positive, or a
    /// lateral frame no runtime knows.
    BadSettings,
    /// A parameter is NaN or infinite.
    NonFinite {
        /// The tensor holding it.
        kind: TensorKind,
    },
}

impl core::fmt::Display for WeightError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            WeightError::Truncated { needed, got } => {
                write!(f, "weight file truncated: needs {needed} bytes, has {got}")
            }
            WeightError::TrailingBytes { expected, got } => {
                write!(f, "weight file has trailing bytes: expected {expected}, has {got}")
            }
            WeightError::BadMagic => write!(f, "not an egodrive weight file (bad magic)"),
            WeightError::UnsupportedVersion(v) => {
                write!(f, "weight format version {v} is not supported (this reader knows 1 to {FORMAT_VERSION})")
            }
            WeightError::BadLength => write!(f, "weight file declares an invalid header or data length"),
            WeightError::CrcMismatch { stored, computed } => {
                write!(f, "weight file corrupted: CRC {computed:#010x} does not match stored {stored:#010x}")
            }
            WeightError::HeaderDecode => write!(f, "weight file header does not decode"),
            WeightError::LayoutMismatch { stored, expected } => {
                write!(f, "weight layout fingerprint {stored:#010x} differs from expected {expected:#010x}")
            }
            WeightError::Shape(e) => write!(f, "network shape not supported: {e:?}"),
            WeightError::TensorShape { index } => write!(f, "tensor {index} has the wrong kind or shape"),
            WeightError::TensorPlacement { index } => write!(f, "tensor {index} is misplaced in the data region"),
            WeightError::Misaligned => write!(f, "weight bytes must start on a 16-byte boundary"),
            WeightError::BadSettings => write!(f, "weight file records runtime settings that are not usable"),
            WeightError::NonFinite { kind } => write!(f, "tensor {kind:?} holds a non-finite value"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for WeightError {}

/// A validated weight file, borrowing its tensors in place.
#[derive(Debug, Clone)]
pub struct WeightFile<'a> {
    header: WeightHeader,
    data: &'a [f32],
    crc: u32,
}

fn read_u32(bytes: &[u8], range: core::ops::Range<usize>) -> Option<u32> {
    let b: [u8; 4] = bytes.get(range)?.try_into().ok()?;
    Some(u32::from_le_bytes(b))
}

/// Rounds `n` up to a multiple of [`TENSOR_ALIGN`].
pub const fn align_up(n: usize) -> usize {
    n.div_ceil(TENSOR_ALIGN) * TENSOR_ALIGN
}

impl<'a> WeightFile<'a> {
    /// Validates `bytes` completely: magic, version, lengths, CRC, header, layout
    /// fingerprint, shape, tensor table, alignment and finiteness.
    pub fn parse(bytes: &'a [u8]) -> Result<Self, WeightError> {
        let got = bytes.len();
        if got < PREAMBLE_LEN + 4 {
            return Err(WeightError::Truncated { needed: PREAMBLE_LEN + 4, got });
        }
        if bytes.get(MAGIC_RANGE) != Some(&MAGIC[..]) {
            return Err(WeightError::BadMagic);
        }
        let version = read_u32(bytes, VERSION_RANGE).ok_or(WeightError::BadMagic)?;
        if !(legacy::VERSION_1..=FORMAT_VERSION).contains(&version) {
            return Err(WeightError::UnsupportedVersion(version));
        }
        let header_len = read_u32(bytes, HEADER_LEN_RANGE).ok_or(WeightError::BadLength)? as usize;
        let data_len = read_u32(bytes, DATA_LEN_RANGE).ok_or(WeightError::BadLength)? as usize;
        if header_len > MAX_HEADER_LEN || data_len > MAX_DATA_LEN || !data_len.is_multiple_of(TENSOR_ALIGN) {
            return Err(WeightError::BadLength);
        }
        let data_offset = align_up(PREAMBLE_LEN + header_len);
        let total = data_offset + data_len + 4;
        if got < total {
            return Err(WeightError::Truncated { needed: total, got });
        }
        if got > total {
            return Err(WeightError::TrailingBytes { expected: total, got });
        }
        let body = bytes.get(..total - 4).ok_or(WeightError::Truncated { needed: total, got })?;
        let stored = read_u32(bytes, total - 4..total).ok_or(WeightError::Truncated { needed: total, got })?;
        let computed = CRC32.checksum(body);
        if stored != computed {
            return Err(WeightError::CrcMismatch { stored, computed });
        }
        let header_bytes = bytes.get(PREAMBLE_LEN..PREAMBLE_LEN + header_len).ok_or(WeightError::BadLength)?;
        let header = if version == legacy::VERSION_1 {
            match postcard::take_from_bytes::<legacy::HeaderV1>(header_bytes) {
                Ok((h, [])) => h.upgrade(),
                _ => return Err(WeightError::HeaderDecode),
            }
        } else if version == legacy::VERSION_2 {
            match postcard::take_from_bytes::<legacy::HeaderV2>(header_bytes) {
                Ok((h, [])) => h.upgrade(),
                _ => return Err(WeightError::HeaderDecode),
            }
        } else if version == legacy::VERSION_3 {
            match postcard::take_from_bytes::<legacy::HeaderV3>(header_bytes) {
                Ok((h, [])) => h.upgrade(),
                _ => return Err(WeightError::HeaderDecode),
            }
        } else {
            match postcard::take_from_bytes::<WeightHeader>(header_bytes) {
                Ok((h, [])) => h,
                _ => return Err(WeightError::HeaderDecode),
            }
        };
        header.network.validate().map_err(WeightError::Shape)?;
        if header.settings.is_some_and(|r| !(r.limits.is_valid() && r.trajectory.lateral_frame.is_known())) {
            return Err(WeightError::BadSettings);
        }
        let expected = layout_fingerprint(&header.network);
        if header.layout_fingerprint != expected {
            return Err(WeightError::LayoutMismatch { stored: header.layout_fingerprint, expected });
        }
        let table = header.network.tensors();
        if header.tensors.len() != table.len() {
            return Err(WeightError::TensorShape { index: header.tensors.len().min(table.len()) as u8 });
        }
        for (index, (desc, spec)) in header.tensors.iter().zip(table.iter()).enumerate() {
            if desc.spec != *spec {
                return Err(WeightError::TensorShape { index: index as u8 });
            }
            let offset = desc.offset as usize;
            if !offset.is_multiple_of(TENSOR_ALIGN) || offset + spec.len() * 4 > data_len {
                return Err(WeightError::TensorPlacement { index: index as u8 });
            }
        }
        let data_bytes = bytes.get(data_offset..data_offset + data_len).ok_or(WeightError::BadLength)?;
        if !(data_bytes.as_ptr() as usize).is_multiple_of(TENSOR_ALIGN) {
            return Err(WeightError::Misaligned);
        }
        let data: &'a [f32] = bytemuck::try_cast_slice(data_bytes).map_err(|_| WeightError::Misaligned)?;
        let file = WeightFile { header, data, crc: stored };
        for spec in table.iter() {
            if !file.tensor(spec.kind).iter().all(|v| v.is_finite()) {
                return Err(WeightError::NonFinite { kind: spec.kind });
            }
        }
        Ok(file)
    }

    /// The decoded header.
    pub fn header(&self) -> &WeightHeader {
        &self.header
    }

    /// The network shape.
    pub fn shape(&self) -> &NetworkShape {
        &self.header.network
    }

    /// The file's CRC-32, a stable identifier of these exact weights.
    pub fn crc(&self) -> u32 {
        self.crc
    }

    /// The elements of tensor `kind`, borrowed in place (empty if absent, which
    /// validation rules out).
    pub fn tensor(&self, kind: TensorKind) -> &'a [f32] {
        let Some(desc) = self.header.tensors.get(kind as usize) else { return &[] };
        let start = desc.offset as usize / 4;
        self.data.get(start..start + desc.spec.len()).unwrap_or(&[])
    }
}
