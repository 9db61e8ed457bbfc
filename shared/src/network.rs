//! The one architecture table of the policy network (DESIGN §4), read by the exporter, the
//! weight-file validator and the runtime, so layer sizes are written down exactly once.
//!
//! Layouts: convolution kernels HWIO (`[kh][kw][in][out]`), dense weights IO
//! (`[in][out]`), activations HWC, and the encoder is flattened in HWC order.

use serde::{Deserialize, Serialize};

use crate::dims::{
    ACTION_DIM, CONV1_KERNEL, CONV1_STRIDE, CONV2_KERNEL, CONV2_STRIDE, IMAGE_CHANNELS, IMAGE_HEIGHT, IMAGE_WIDTH,
    MAX_CONV1_CHANNELS, MAX_CONV2_CHANNELS, MAX_DOWNSAMPLE, MAX_EGO_INPUTS, MAX_HIDDEN, MAX_PLANS, conv_out,
};

/// Hidden activation of every layer but the heads' outputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Activation {
    /// max(0, x).
    Relu,
}

/// The sizes of one policy network of the egodrive topology.
///
/// Unknown keys are refused: a training config's `[network]` table with a misspelt key is an
/// error, not a default. (The weight file's postcard header is positional, so this changes
/// nothing there.)
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkShape {
    /// Input downsampling factor (1 = 84×84, 2 = 42×42), nearest-neighbour.
    pub downsample: u8,
    /// Output channels of the first convolution (8×8, stride 4).
    pub conv1_channels: u16,
    /// Output channels of the second convolution (4×4, stride 2).
    pub conv2_channels: u16,
    /// Widths of the actor's two hidden layers.
    pub actor_hidden: [u16; 2],
    /// Widths of the critic's two hidden layers.
    pub critic_hidden: [u16; 2],
    /// Ego-state values joined to the flattened encoding before both heads' first dense
    /// layer, as ML-Agents joins vector observations: the first `ego_inputs` of
    /// [`EgoState::features`](crate::messages::EgoState::features). 0 (the default, and the
    /// paper's network) sees the image only.
    #[serde(default)]
    pub ego_inputs: u8,
    /// Plans the actor's mean head offers: 1 (the default, the paper's, and every network PPO
    /// trains) is one set of knots. More is one set per manoeuvre (for 3: keep the lane, change
    /// to the lane of higher index, to the lane of lower index) followed by one score each;
    /// the runtime drives the highest-scoring plan. Why: a single set of knots fitted to
    /// demonstrations that sometimes keep and sometimes change lanes in states that look alike
    /// learns their average, half a lane change (docs/lap-target.md, "The hedge committed").
    #[serde(default = "one_plan")]
    pub plans: u8,
}

fn one_plan() -> u8 {
    1
}

/// Why a [`NetworkShape`] is not one the runtime can run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShapeError {
    /// The downsampling factor is 0, above the maximum, or does not divide 84.
    Downsample(u8),
    /// A layer width is 0 or above its compile-time maximum.
    LayerWidth {
        /// Index of the layer in the table.
        layer: u8,
        /// The offending width.
        width: u16,
    },
    /// The convolutions leave no output at this input size.
    EmptyEncoder,
    /// More ego inputs than [`MAX_EGO_INPUTS`].
    EgoInputs(u8),
    /// No plan, or more than [`MAX_PLANS`].
    Plans(u8),
}

impl NetworkShape {
    /// The paper's network: 84×84 input, 16/32 channels, 256-unit layers.
    pub const PAPER: NetworkShape = NetworkShape {
        downsample: 1,
        conv1_channels: 16,
        conv2_channels: 32,
        actor_hidden: [256, 256],
        critic_hidden: [256, 256],
        ego_inputs: 0,
        plans: 1,
    };

    /// Checks the shape against the topology and the runtime's maxima.
    pub fn validate(&self) -> Result<(), ShapeError> {
        let d = self.downsample as usize;
        if d == 0 || d > MAX_DOWNSAMPLE || !IMAGE_HEIGHT.is_multiple_of(d) || !IMAGE_WIDTH.is_multiple_of(d) {
            return Err(ShapeError::Downsample(self.downsample));
        }
        let widths = [
            (self.conv1_channels, MAX_CONV1_CHANNELS),
            (self.conv2_channels, MAX_CONV2_CHANNELS),
            (self.actor_hidden[0], MAX_HIDDEN),
            (self.actor_hidden[1], MAX_HIDDEN),
            (self.critic_hidden[0], MAX_HIDDEN),
            (self.critic_hidden[1], MAX_HIDDEN),
        ];
        for (layer, (width, max)) in widths.into_iter().enumerate() {
            if width == 0 || width as usize > max {
                return Err(ShapeError::LayerWidth { layer: layer as u8, width });
            }
        }
        if self.conv2_side() == 0 {
            return Err(ShapeError::EmptyEncoder);
        }
        if self.ego_inputs as usize > MAX_EGO_INPUTS {
            return Err(ShapeError::EgoInputs(self.ego_inputs));
        }
        if self.plans == 0 || self.plans as usize > MAX_PLANS {
            return Err(ShapeError::Plans(self.plans));
        }
        Ok(())
    }

    /// Side of the (downsampled) network input.
    pub const fn input_side(&self) -> usize {
        if self.downsample == 0 { 0 } else { IMAGE_HEIGHT / self.downsample as usize }
    }

    /// Side of the first convolution's output.
    pub const fn conv1_side(&self) -> usize {
        conv_out(self.input_side(), CONV1_KERNEL, CONV1_STRIDE)
    }

    /// Side of the second convolution's output.
    pub const fn conv2_side(&self) -> usize {
        conv_out(self.conv1_side(), CONV2_KERNEL, CONV2_STRIDE)
    }

    /// Length of the flattened encoder output.
    pub const fn flat_len(&self) -> usize {
        self.conv2_side() * self.conv2_side() * self.conv2_channels as usize
    }

    /// Length of the heads' first dense input: the flattened encoding, then the ego inputs.
    pub const fn dense_input_len(&self) -> usize {
        self.flat_len() + self.ego_inputs as usize
    }

    /// Outputs of the actor's mean head: [`ACTION_DIM`] per plan, then one score per plan
    /// when there is more than one.
    pub const fn mean_outputs(&self) -> usize {
        let plans = self.plans as usize;
        if plans > 1 { plans * (ACTION_DIM + 1) } else { ACTION_DIM }
    }

    /// The tensor table: every parameter tensor, in file order, with its shape. The heads'
    /// first weights have one row per flattened value, then one per ego input.
    pub fn tensors(&self) -> [TensorSpec; TENSOR_COUNT] {
        let (c1, c2) = (self.conv1_channels as u32, self.conv2_channels as u32);
        let flat = self.dense_input_len() as u32;
        let [a1, a2] = self.actor_hidden.map(u32::from);
        let [k1, k2] = self.critic_hidden.map(u32::from);
        let (ck1, ck2, ic, act) = (CONV1_KERNEL as u32, CONV2_KERNEL as u32, IMAGE_CHANNELS as u32, ACTION_DIM as u32);
        let means = self.mean_outputs() as u32;
        use TensorKind::*;
        [
            TensorSpec::new(Conv1Weight, &[ck1, ck1, ic, c1]),
            TensorSpec::new(Conv1Bias, &[c1]),
            TensorSpec::new(Conv2Weight, &[ck2, ck2, c1, c2]),
            TensorSpec::new(Conv2Bias, &[c2]),
            TensorSpec::new(ActorFc1Weight, &[flat, a1]),
            TensorSpec::new(ActorFc1Bias, &[a1]),
            TensorSpec::new(ActorFc2Weight, &[a1, a2]),
            TensorSpec::new(ActorFc2Bias, &[a2]),
            TensorSpec::new(ActorMeanWeight, &[a2, means]),
            TensorSpec::new(ActorMeanBias, &[means]),
            TensorSpec::new(ActorLogStd, &[act]),
            TensorSpec::new(CriticFc1Weight, &[flat, k1]),
            TensorSpec::new(CriticFc1Bias, &[k1]),
            TensorSpec::new(CriticFc2Weight, &[k1, k2]),
            TensorSpec::new(CriticFc2Bias, &[k2]),
            TensorSpec::new(CriticValueWeight, &[k2, 1]),
            TensorSpec::new(CriticValueBias, &[1]),
        ]
    }

    /// Total number of parameters.
    pub fn parameter_count(&self) -> usize {
        self.tensors().iter().map(|t| t.len()).sum()
    }
}

/// Number of parameter tensors of the topology.
pub const TENSOR_COUNT: usize = 17;

/// Which parameter a tensor is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[repr(u8)]
#[allow(missing_docs)] // the names are the documentation; layouts are in the module doc
pub enum TensorKind {
    Conv1Weight,
    Conv1Bias,
    Conv2Weight,
    Conv2Bias,
    ActorFc1Weight,
    ActorFc1Bias,
    ActorFc2Weight,
    ActorFc2Bias,
    ActorMeanWeight,
    ActorMeanBias,
    ActorLogStd,
    CriticFc1Weight,
    CriticFc1Bias,
    CriticFc2Weight,
    CriticFc2Bias,
    CriticValueWeight,
    CriticValueBias,
}

/// One tensor's kind and shape (rank ≤ 4; unused dimensions are 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct TensorSpec {
    /// Which parameter.
    pub kind: TensorKind,
    /// Number of dimensions used.
    pub rank: u8,
    /// Dimensions, outermost first.
    pub dims: [u32; 4],
}

impl TensorSpec {
    fn new(kind: TensorKind, shape: &[u32]) -> Self {
        let mut dims = [1u32; 4];
        for (d, s) in dims.iter_mut().zip(shape) {
            *d = *s;
        }
        Self { kind, rank: shape.len() as u8, dims }
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.dims.iter().map(|d| *d as usize).product()
    }

    /// Whether the tensor has no elements.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// A fingerprint of the layout convention and tensor table for `shape`: a reader refuses a
/// file whose writer laid tensors out differently, even if every size happens to match.
pub fn layout_fingerprint(shape: &NetworkShape) -> u32 {
    let crc = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);
    let mut digest = crc.digest();
    digest.update(b"egodrive-policy/conv=HWIO/dense=IO/act=HWC/flatten=HWC/v1");
    for t in shape.tensors() {
        digest.update(&[t.kind as u8, t.rank]);
        for d in t.dims {
            digest.update(&d.to_le_bytes());
        }
    }
    digest.finalize()
}
