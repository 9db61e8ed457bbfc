//! Earlier versions of the weight file, still read. Version 3's header is version 4's without
//! [`WeightHeader::settings`]; version 2's is version 3's without [`NetworkShape::plans`], and
//! version 1's version 2's without [`NetworkShape::ego_inputs`]: every version-1 file is an
//! image-only network of one plan, every version-2 file a network of one plan, and no file
//! before version 4 records the settings it was trained with. The tensor table and layout
//! fingerprint are those of the shape so completed, so nothing but the header's decoding
//! differs.

use serde::Deserialize;

use super::{Hyperparameter, MAX_HYPERPARAMETERS, RUN_ID_MAX, TensorDescriptor, WeightHeader};
use crate::network::{Activation, NetworkShape, TENSOR_COUNT};

/// The format version before ego inputs.
pub const VERSION_1: u32 = 1;
/// The format version before plans.
pub const VERSION_2: u32 = 2;
/// The format version before recorded runtime settings.
pub const VERSION_3: u32 = 3;

/// A version-1 shape.
#[derive(Deserialize)]
pub struct ShapeV1 {
    downsample: u8,
    conv1_channels: u16,
    conv2_channels: u16,
    actor_hidden: [u16; 2],
    critic_hidden: [u16; 2],
}

/// A version-2 shape.
#[derive(Deserialize)]
pub struct ShapeV2 {
    downsample: u8,
    conv1_channels: u16,
    conv2_channels: u16,
    actor_hidden: [u16; 2],
    critic_hidden: [u16; 2],
    ego_inputs: u8,
}

impl From<ShapeV1> for ShapeV2 {
    fn from(n: ShapeV1) -> Self {
        ShapeV2 {
            downsample: n.downsample,
            conv1_channels: n.conv1_channels,
            conv2_channels: n.conv2_channels,
            actor_hidden: n.actor_hidden,
            critic_hidden: n.critic_hidden,
            ego_inputs: 0,
        }
    }
}

impl From<ShapeV2> for NetworkShape {
    fn from(n: ShapeV2) -> Self {
        NetworkShape {
            downsample: n.downsample,
            conv1_channels: n.conv1_channels,
            conv2_channels: n.conv2_channels,
            actor_hidden: n.actor_hidden,
            critic_hidden: n.critic_hidden,
            ego_inputs: n.ego_inputs,
            plans: 1,
        }
    }
}

/// An old header, field for field, with the shape of its version.
#[derive(Deserialize)]
pub struct OldHeader<S> {
    network: S,
    activation: Activation,
    layout_fingerprint: u32,
    run_id: heapless::String<RUN_ID_MAX>,
    seed: u64,
    update: u32,
    hyperparameters: heapless::Vec<Hyperparameter, MAX_HYPERPARAMETERS>,
    tensors: heapless::Vec<TensorDescriptor, TENSOR_COUNT>,
}

/// A version-1 header.
pub type HeaderV1 = OldHeader<ShapeV1>;
/// A version-2 header.
pub type HeaderV2 = OldHeader<ShapeV2>;
/// A version-3 header: the current one without recorded settings.
pub type HeaderV3 = OldHeader<NetworkShape>;

impl From<ShapeV1> for NetworkShape {
    fn from(n: ShapeV1) -> Self {
        ShapeV2::from(n).into()
    }
}

impl<S: Into<NetworkShape>> OldHeader<S> {
    /// The header as the current version states it, with no recorded settings.
    pub fn upgrade(self) -> WeightHeader {
        WeightHeader {
            network: self.network.into(),
            activation: self.activation,
            layout_fingerprint: self.layout_fingerprint,
            run_id: self.run_id,
            seed: self.seed,
            update: self.update,
            hyperparameters: self.hyperparameters,
            tensors: self.tensors,
            settings: None,
        }
    }
}
