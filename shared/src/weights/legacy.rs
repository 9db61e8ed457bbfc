//! Version 1 of the weight file, still read: its header is version 2's without
//! [`NetworkShape::ego_inputs`], so every version-1 file is an image-only network. Its tensor
//! table and layout fingerprint are those of that shape with `ego_inputs = 0`, so nothing but
//! the header's decoding differs.

use serde::Deserialize;

use super::{Hyperparameter, MAX_HYPERPARAMETERS, RUN_ID_MAX, TensorDescriptor, WeightHeader};
use crate::network::{Activation, NetworkShape, TENSOR_COUNT};

/// The format version this module reads.
pub const VERSION: u32 = 1;

#[derive(Deserialize)]
struct ShapeV1 {
    downsample: u8,
    conv1_channels: u16,
    conv2_channels: u16,
    actor_hidden: [u16; 2],
    critic_hidden: [u16; 2],
}

/// A version-1 header, field for field.
#[derive(Deserialize)]
pub struct HeaderV1 {
    network: ShapeV1,
    activation: Activation,
    layout_fingerprint: u32,
    run_id: heapless::String<RUN_ID_MAX>,
    seed: u64,
    update: u32,
    hyperparameters: heapless::Vec<Hyperparameter, MAX_HYPERPARAMETERS>,
    tensors: heapless::Vec<TensorDescriptor, TENSOR_COUNT>,
}

impl From<HeaderV1> for WeightHeader {
    fn from(h: HeaderV1) -> Self {
        let n = h.network;
        WeightHeader {
            network: NetworkShape {
                downsample: n.downsample,
                conv1_channels: n.conv1_channels,
                conv2_channels: n.conv2_channels,
                actor_hidden: n.actor_hidden,
                critic_hidden: n.critic_hidden,
                ego_inputs: 0,
            },
            activation: h.activation,
            layout_fingerprint: h.layout_fingerprint,
            run_id: h.run_id,
            seed: h.seed,
            update: h.update,
            hyperparameters: h.hyperparameters,
            tensors: h.tensors,
        }
    }
}
