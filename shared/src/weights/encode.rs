//! Writing weight files (hosts only).

use std::string::String;
use std::vec::Vec;

use super::{
    CRC32, FORMAT_VERSION, HYPERPARAMETER_NAME_MAX, Hyperparameter, MAGIC, MAX_HEADER_LEN, PREAMBLE_LEN, RUN_ID_MAX,
    TENSOR_ALIGN, TensorDescriptor, WeightHeader, align_up,
};
use crate::config::RuntimeSettings;
use crate::network::{Activation, NetworkShape, ShapeError, TensorKind, layout_fingerprint};

/// Provenance recorded in a weight file.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PolicyMetadata {
    /// Training run id (≤ 48 bytes).
    pub run_id: String,
    /// The run's seed.
    pub seed: u64,
    /// PPO update after which the weights were exported.
    pub update: u32,
    /// Hyperparameters, name and value (≤ 16, names ≤ 32 bytes).
    pub hyperparameters: Vec<(String, f64)>,
    /// The runtime settings the policy was trained with; a trainer always records them.
    pub settings: Option<RuntimeSettings>,
}

/// Why weights could not be encoded.
#[derive(Debug, Clone, PartialEq)]
pub enum EncodeError {
    /// The shape is not one the runtime can run.
    Shape(ShapeError),
    /// A tensor has the wrong number of elements.
    TensorLength {
        /// Which tensor.
        kind: TensorKind,
        /// Elements the shape needs.
        expected: usize,
        /// Elements given.
        got: usize,
    },
    /// The metadata does not fit the header's fixed capacities.
    MetadataTooLarge(&'static str),
    /// The header does not encode or exceeds the size limit.
    Header,
}

impl std::fmt::Display for EncodeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            EncodeError::Shape(e) => write!(f, "network shape not supported: {e:?}"),
            EncodeError::TensorLength { kind, expected, got } => {
                write!(f, "tensor {kind:?} has {got} elements, the shape needs {expected}")
            }
            EncodeError::MetadataTooLarge(what) => write!(f, "metadata too large: {what}"),
            EncodeError::Header => write!(f, "weight header does not encode within {MAX_HEADER_LEN} bytes"),
        }
    }
}

impl std::error::Error for EncodeError {}

/// Encodes a policy: `tensor(kind)` yields each parameter tensor in the module's layouts.
pub fn encode<'t>(
    shape: &NetworkShape,
    metadata: &PolicyMetadata,
    mut tensor: impl FnMut(TensorKind) -> &'t [f32],
) -> Result<Vec<u8>, EncodeError> {
    shape.validate().map_err(EncodeError::Shape)?;
    let mut run_id = heapless::String::<RUN_ID_MAX>::new();
    run_id.push_str(&metadata.run_id).map_err(|_| EncodeError::MetadataTooLarge("run_id longer than 48 bytes"))?;
    let mut hyperparameters = heapless::Vec::new();
    for (name, value) in &metadata.hyperparameters {
        let mut n = heapless::String::<HYPERPARAMETER_NAME_MAX>::new();
        n.push_str(name).map_err(|_| EncodeError::MetadataTooLarge("hyperparameter name longer than 32 bytes"))?;
        hyperparameters
            .push(Hyperparameter { name: n, value: *value })
            .map_err(|_| EncodeError::MetadataTooLarge("more than 16 hyperparameters"))?;
    }
    let mut data: Vec<u8> = Vec::new();
    let mut tensors = heapless::Vec::new();
    for spec in shape.tensors() {
        let values = tensor(spec.kind);
        if values.len() != spec.len() {
            return Err(EncodeError::TensorLength { kind: spec.kind, expected: spec.len(), got: values.len() });
        }
        data.resize(align_up(data.len()), 0);
        let offset = data.len() as u32;
        for v in values {
            data.extend_from_slice(&v.to_le_bytes());
        }
        // The table has exactly TENSOR_COUNT entries, the Vec's capacity.
        let _ = tensors.push(TensorDescriptor { spec, offset });
    }
    data.resize(align_up(data.len()), 0);
    let header = WeightHeader {
        network: *shape,
        activation: Activation::Relu,
        layout_fingerprint: layout_fingerprint(shape),
        run_id,
        seed: metadata.seed,
        update: metadata.update,
        hyperparameters,
        tensors,
        settings: metadata.settings,
    };
    assemble(&header, &data)
}

/// The same policy with `settings` recorded instead of what `file` records: weights, shape and
/// provenance unchanged (`egodrive-hpo stamp`, for files written before format version 4 or
/// with the wrong settings).
pub fn restamp(file: &super::WeightFile<'_>, settings: Option<RuntimeSettings>) -> Result<Vec<u8>, EncodeError> {
    let h = file.header();
    let metadata = PolicyMetadata {
        run_id: h.run_id.as_str().into(),
        seed: h.seed,
        update: h.update,
        hyperparameters: h.hyperparameters.iter().map(|p| (p.name.as_str().into(), p.value)).collect(),
        settings,
    };
    encode(file.shape(), &metadata, |kind| file.tensor(kind))
}

/// Frames an already-built header and data region: preamble, padding and CRC, with no
/// validation of the contents. For tools and for tests that need deliberately wrong files.
pub fn assemble(header: &WeightHeader, data: &[u8]) -> Result<Vec<u8>, EncodeError> {
    let header_bytes = postcard::to_stdvec(header).map_err(|_| EncodeError::Header)?;
    if header_bytes.len() > MAX_HEADER_LEN {
        return Err(EncodeError::Header);
    }
    let mut out = Vec::with_capacity(PREAMBLE_LEN + header_bytes.len() + data.len() + TENSOR_ALIGN + 4);
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(header_bytes.len() as u32).to_le_bytes());
    out.extend_from_slice(&(data.len() as u32).to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes());
    out.extend_from_slice(&header_bytes);
    out.resize(align_up(out.len()), 0);
    out.extend_from_slice(data);
    let crc = CRC32.checksum(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    Ok(out)
}

/// An owned byte buffer that starts on a 16-byte boundary, so a weight file read from disk
/// can be parsed in place.
#[derive(Clone, Default)]
pub struct AlignedBytes {
    words: Vec<u128>,
    len: usize,
}

impl AlignedBytes {
    /// Copies `bytes` into an aligned buffer.
    pub fn from_slice(bytes: &[u8]) -> Self {
        let mut words = std::vec![0u128; bytes.len().div_ceil(16)];
        bytemuck::cast_slice_mut::<u128, u8>(&mut words)[..bytes.len()].copy_from_slice(bytes);
        Self { words, len: bytes.len() }
    }

    /// The bytes.
    pub fn as_bytes(&self) -> &[u8] {
        &bytemuck::cast_slice::<u128, u8>(&self.words)[..self.len]
    }
}

impl std::ops::Deref for AlignedBytes {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        self.as_bytes()
    }
}

impl std::fmt::Debug for AlignedBytes {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "AlignedBytes({} bytes)", self.len)
    }
}
