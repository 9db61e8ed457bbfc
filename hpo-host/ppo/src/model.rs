//! The actor-critic of DESIGN §4 in burn: the network the trainer differentiates. Acting
//! never goes through it: the runtime acts, and a test proves both forward passes agree.
//!
//! Initialisation: burn's defaults (Kaiming-uniform weights with gain 1/√3, i.e.
//! U(±1/√fan_in), the PyTorch convention ML-Agents inherits), except the mean head, drawn
//! from N(0, [`MEAN_HEAD_STD`]²) so that the first policy's mean is nearly the same for
//! every image (straight ahead at half the speed range: the CleanRL/SB3 practice of a
//! small final actor layer), and a state-independent log-std of [`INITIAL_LOG_STD`].
//!
//! A network of three plans starts as three manoeuvres ([`ActorCritic::with_manoeuvres`]):
//! the mean head's biases make plan 0 keep the lane, plans 1 and 2 change one lane to the
//! left and to the right ([`LANE_CHANGE`]), and plan 0 scores highest, so the runtime drives
//! the keep plan and swaps a change in where the cage would stop it for an obstacle.

use crate::row_conv::{PatchGrid, row_conv};
use crate::seeding::seeded_draw;
use burn::module::{ModuleVisitor, Param};
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{Initializer, Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::TensorData;
use burn::tensor::activation::relu;
use egodrive_shared::dims::{
    ACTION_DIM, CONV1_KERNEL, CONV1_STRIDE, CONV2_KERNEL, CONV2_STRIDE, IMAGE_CHANNELS, KNOTS,
};
use egodrive_shared::network::TensorKind;
use egodrive_shared::{NetworkShape, WeightFile};

/// ML-Agents' clamp of the log standard deviation (the runtime applies the same).
pub const LOG_STD_RANGE: (f32, f32) = (-20.0, 2.0);

/// Initial log standard deviation of the policy.
pub const INITIAL_LOG_STD: f32 = -1.6;

/// Standard deviation of the mean head's initial weights and biases.
pub const MEAN_HEAD_STD: f64 = 0.01;

/// A lane change's lateral offsets at the six knots (0.5 s apart), m: one 3.5 m lane to the
/// left in 3 s, the initial shape of the change plans ([`ActorCritic::with_manoeuvres`]).
pub const LANE_CHANGE: [f32; KNOTS] = [0.3, 1.1, 2.2, 3.0, 3.4, 3.5];

/// The keep plan's initial score above the changes' (0): about 2.7 to 1 in a softmax, and
/// far above what the score weights' N(0, 0.01²) draws add.
pub const KEEP_SCORE: f32 = 1.0;

/// The actor-critic of DESIGN §4.
#[derive(Module, Debug)]
pub struct ActorCritic {
    conv1: Conv2d,
    conv2: Conv2d,
    actor1: Linear,
    actor2: Linear,
    mean: Linear,
    pub(crate) log_std: Param<Tensor<1>>,
    critic1: Linear,
    critic2: Linear,
    value: Linear,
    /// Ego inputs joined to the flattened encoding ([`NetworkShape::ego_inputs`]).
    ego_inputs: usize,
    /// Plans of the mean head ([`NetworkShape::plans`]).
    plans: usize,
}

/// Outputs of one batched forward pass.
pub struct ActorCriticOutput {
    /// `[batch, 12]`: the highest-scoring plan's, as the runtime chooses.
    pub mean: Tensor<2>,
    /// `[batch, NetworkShape::mean_outputs]`: the mean head as it is, every plan's 12 outputs
    /// and then the plans' scores (the same as `mean` for a network of one plan).
    pub head: Tensor<2>,
    /// `[12]`, clamped
    pub log_std: Tensor<1>,
    /// `[batch]`
    pub value: Tensor<1>,
}

/// The values of a tensor this crate made as f32 (every one is). A tensor of another dtype
/// here is a bug in this crate, and stops the run with its dtype named, rather than
/// continuing on an empty vector.
pub(crate) fn f32_values(data: TensorData) -> Vec<f32> {
    let dtype = data.dtype();
    match data.try_into_vec::<f32>() {
        Ok(v) => v,
        Err(e) => panic!("a tensor of the model holds {dtype:?}, not f32: {e:?}"),
    }
}

/// Initialises every parameter now: burn defers a parameter's random draw to its first use,
/// which would put the draws outside [`seeded_draw`]'s lock, in whatever order the threads
/// first used their networks (seen: two trainings of one seed on parallel threads ended with
/// different policies although both seeded and built their networks under the lock).
struct Materialise;

impl ModuleVisitor for Materialise {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let _ = param.val();
    }
}

impl ActorCritic {
    /// A freshly initialised network of `shape`, drawn from `seed` (the same weights whatever
    /// else the process draws at the time: [`seeded_draw`]).
    pub fn init(shape: &NetworkShape, seed: u64, device: &Device) -> Self {
        seeded_draw(device, seed, || {
            let model = Self::draw(shape, device);
            // burn draws a parameter lazily, at its first use; drawn here, under the lock.
            model.visit(&mut Materialise);
            model
        })
    }

    fn draw(shape: &NetworkShape, device: &Device) -> Self {
        let (c1, c2) = (shape.conv1_channels as usize, shape.conv2_channels as usize);
        let [a1, a2] = shape.actor_hidden.map(usize::from);
        let [k1, k2] = shape.critic_hidden.map(usize::from);
        let flat = shape.dense_input_len();
        Self {
            conv1: Conv2dConfig::new([IMAGE_CHANNELS, c1], [CONV1_KERNEL; 2])
                .with_stride([CONV1_STRIDE; 2])
                .init(device),
            conv2: Conv2dConfig::new([c1, c2], [CONV2_KERNEL; 2]).with_stride([CONV2_STRIDE; 2]).init(device),
            actor1: LinearConfig::new(flat, a1).init(device),
            actor2: LinearConfig::new(a1, a2).init(device),
            mean: LinearConfig::new(a2, shape.mean_outputs())
                .with_initializer(Initializer::Normal { mean: 0.0, std: MEAN_HEAD_STD })
                .init(device),
            // σ ≈ 0.2: on a lateral knot ±2.4 m, which the cage's smooth repair turns into a
            // curvature spread of about ±0.005 1/m (a 200 m radius), the scale of the bends;
            // σ ≈ 0.37 made the executed curvature a random ±limit every step.
            log_std: Param::from_tensor(Tensor::full([ACTION_DIM], INITIAL_LOG_STD, device)),
            critic1: LinearConfig::new(flat, k1).init(device),
            critic2: LinearConfig::new(k1, k2).init(device),
            value: LinearConfig::new(k2, 1).init(device),
            ego_inputs: shape.ego_inputs as usize,
            plans: (shape.plans as usize).max(1),
        }
    }

    /// Plans the mean head offers ([`NetworkShape::plans`]).
    pub fn plans(&self) -> usize {
        self.plans
    }

    /// Ego inputs the network takes per sample after its image ([`NetworkShape::ego_inputs`]).
    pub fn ego_inputs(&self) -> usize {
        self.ego_inputs
    }

    /// `images`: `[batch, 3, side, side]` in [0, 1] (already downsampled); `ego`: `[batch,
    /// ego_inputs]`, the first values of `EgoState::features`, for a network with ego inputs
    /// (`None` for one without: the paper's).
    ///
    /// On burn's flex CPU backend each convolution is an operation of our own with its own
    /// backward pass ([`crate::first_conv`], [`crate::row_conv`]): per image, patches built
    /// in cache and multiplied by burn flex's matrix product (the `gemm` crate). Elsewhere
    /// each is one matrix product over all its patches (the first's copied on the host, the
    /// second's gathered by one `select`). burn flex's direct convolution was the trainer's
    /// bottleneck at our small channel counts, its matrix product is not. Measured with
    /// `bench ppo`, one minibatch update of 256: 42×42 network 74 → 32 ms, 84×84 324 → 254
    /// ms with the patch matrices (2026-12-13, with a training run beside it; the allocator
    /// did the rest, see the binary's Cargo.toml); the two operations took the 84×84 update
    /// from 107 to 77 ms on one core (2026-12-18, README).
    /// [`ActorCritic::forward_reference`] keeps burn's `Conv2d` as the test oracle, for values
    /// and gradients (`tests/parity.rs`).
    pub fn forward(&self, images: Tensor<4>, ego: Option<Tensor<2>>) -> ActorCriticOutput {
        let [b, _, side, _] = images.dims();
        let out = (side - CONV1_KERNEL) / CONV1_STRIDE + 1;
        let (rows, pitch) = self.conv1_rows(images);
        let x = self.conv2_rows(rows, b, out, pitch);
        let [b, h, w, c] = x.dims();
        // NHWC already: flattening gives the runtime's HWC order.
        self.heads(x.reshape([b, h * w * c]), ego)
    }

    /// The first convolution and its ReLU as rows of channels, `[batch·out·pitch, c1]` in
    /// (batch, y, x) order with x < pitch (positions x ≥ out lie past the output), and the
    /// pitch.
    fn conv1_rows(&self, images: Tensor<4>) -> (Tensor<2>, usize) {
        let [b, _, side, _] = images.dims();
        let device = images.device();
        let out = (side - CONV1_KERNEL) / CONV1_STRIDE + 1;
        let c1 = self.conv1.weight.dims()[0];
        let bias = self.conv1.bias.as_ref().map(Param::val);
        if crate::flex::supported(&device) {
            let bias = bias.unwrap_or_else(|| Tensor::zeros([c1], &device));
            let rows = relu(crate::first_conv::first_conv(images, self.conv1.weight.val(), bias));
            return (rows, crate::first_conv::row_pitch(side));
        }
        let pixels = f32_values(images.into_data());
        let patch = IMAGE_CHANNELS * CONV1_KERNEL * CONV1_KERNEL;
        let cols =
            Tensor::<2>::from_data(TensorData::new(image_patches(&pixels, b, side), [b * out * out, patch]), &device);
        let w1: Tensor<2> = self.conv1.weight.val().reshape([c1, patch]);
        (dense_conv(bias, cols, w1.transpose()), out)
    }

    /// [`ActorCritic::forward`] on `batch` CHW images of `side`² pixels in [0, 1] and their
    /// ego inputs (`ego.len() / batch` each; empty for a network without) held on the host.
    pub fn forward_pixels(
        &self,
        pixels: &[f32],
        ego: &[f32],
        batch: usize,
        side: usize,
        device: &Device,
    ) -> ActorCriticOutput {
        let n = (batch * IMAGE_CHANNELS * side * side).min(pixels.len());
        let images = TensorData::new(pixels[..n].to_vec(), [batch, IMAGE_CHANNELS, side, side]);
        let ego = ego_tensor(ego, batch, device);
        self.forward(Tensor::from_data(images, device), ego)
    }

    /// The same network through burn's own `Conv2d` (the oracle of [`ActorCritic::forward`]).
    pub fn forward_reference(&self, images: Tensor<4>, ego: Option<Tensor<2>>) -> ActorCriticOutput {
        let x = relu(self.conv1.forward(images));
        let x = relu(self.conv2.forward(x));
        let [b, c, h, w] = x.dims();
        // Flatten in HWC order, the runtime's layout.
        self.heads(x.permute([0, 2, 3, 1]).reshape([b, h * w * c]), ego)
    }

    /// Both heads on the flattened encoding, joined by the ego inputs (ML-Agents' order:
    /// the visual encoding, then the vector observation).
    fn heads(&self, flat: Tensor<2>, ego: Option<Tensor<2>>) -> ActorCriticOutput {
        let b = flat.dims()[0];
        let flat = match ego {
            Some(ego) => Tensor::cat(vec![flat, ego], 1),
            None => flat,
        };
        let a = relu(self.actor1.forward(flat.clone()));
        let a = relu(self.actor2.forward(a));
        let head = self.mean.forward(a);
        let mean = chosen_plan(head.clone(), self.plans);
        let v = relu(self.critic1.forward(flat));
        let v = relu(self.critic2.forward(v));
        let value = self.value.forward(v).reshape([b]);
        let log_std = self.log_std.val().clamp(LOG_STD_RANGE.0, LOG_STD_RANGE.1);
        ActorCriticOutput { mean, head, log_std, value }
    }

    /// The parameters of the critic's own layers (not the shared encoder's).
    pub fn critic_parameters(&self) -> Vec<burn::module::ParamId> {
        [&self.critic1, &self.critic2, &self.value]
            .into_iter()
            .flat_map(|l| std::iter::once(l.weight.id).chain(l.bias.as_ref().map(|b| b.id)))
            .collect()
    }

    /// A network of three plans as three manoeuvres: adds [`LANE_CHANGE`] (scaled to outputs
    /// by `lateral_range`, m per unit output) to the lateral biases of plan 1 and subtracts it
    /// from plan 2's, and sets the scores' biases to [`KEEP_SCORE`], 0, 0. Any other network
    /// is returned as it is.
    ///
    /// Why: the runtime drives a plan other than the best-scoring one only where the cage
    /// would stop that one for an obstacle and the other is clean; plans drawn alike would
    /// all keep the lane, so there would be nothing to swap in, and PPO would never see a
    /// change driven. Started as a change, each plan is trained by PPO on the decisions it
    /// was driven in (`driven_plan`).
    pub fn with_manoeuvres(mut self, lateral_range: f32) -> Self {
        if self.plans != 3 || !(lateral_range > 0.0) {
            return self;
        }
        let Some(bias) = self.mean.bias.take() else { return self };
        let device = bias.val().device();
        let mut b = f32_values(bias.val().into_data());
        for (plan, side) in [(1usize, 1.0f32), (2, -1.0)] {
            for (knot, y) in LANE_CHANGE.iter().enumerate() {
                // Outputs alternate lateral offset and speed, knot by knot.
                if let Some(v) = b.get_mut(plan * ACTION_DIM + 2 * knot) {
                    *v += side * y / lateral_range;
                }
            }
        }
        for (k, v) in b.iter_mut().skip(3 * ACTION_DIM).enumerate() {
            *v = if k == 0 { KEEP_SCORE } else { 0.0 };
        }
        let n = b.len();
        self.mean.bias = Some(Param::from_tensor(Tensor::from_data(TensorData::new(b, [n]), &device)));
        self
    }

    /// The same network with the log σ of the lateral outputs of knot k (1–6) set to
    /// `lateral + growth·ln(k/6)` (σ growing as (t/T)^growth along the horizon) and of the
    /// speed outputs to `speed`.
    pub fn with_log_std_profile(mut self, lateral: f32, growth: f32, speed: f32, device: &Device) -> Self {
        let profile: Vec<f32> = (0..ACTION_DIM)
            .map(|i| {
                let knot = (i / 2 + 1) as f32 / (ACTION_DIM / 2) as f32;
                if i % 2 == 0 { lateral + growth * knot.ln() } else { speed }
            })
            .collect();
        self.log_std = Param::from_tensor(Tensor::from_floats(profile.as_slice(), device));
        self
    }

    /// The same network with log σ of every action dimension set to `log_std`.
    pub fn with_log_std(mut self, log_std: f32, device: &Device) -> Self {
        self.log_std = Param::from_tensor(Tensor::full([ACTION_DIM], log_std, device));
        self
    }

    /// Loads every parameter from a validated weight file.
    pub fn from_weight_file(file: &WeightFile<'_>, device: &Device) -> Self {
        let shape = *file.shape();
        // Every parameter is replaced below before any is used, so burn's lazy draws of the
        // modules' own parameters never run (and any eager one is under the generator's lock).
        let mut m = seeded_draw(device, 0, || Self::draw(&shape, device));
        let t = |kind: TensorKind| file.tensor(kind).to_vec();
        let conv = |kind: TensorKind, k: usize, cin: usize, cout: usize| -> Param<Tensor<4>> {
            // HWIO on file → OIHW in burn.
            let hwio = Tensor::<4>::from_data(TensorData::new(t(kind), [k, k, cin, cout]), device);
            Param::from_tensor(hwio.permute([3, 2, 0, 1]))
        };
        let dense = |kind: TensorKind, i: usize, o: usize| {
            Param::from_tensor(Tensor::<2>::from_data(TensorData::new(t(kind), [i, o]), device))
        };
        let vector = |kind: TensorKind| {
            let v = t(kind);
            let n = v.len();
            Param::from_tensor(Tensor::<1>::from_data(TensorData::new(v, [n]), device))
        };
        let (c1, c2) = (shape.conv1_channels as usize, shape.conv2_channels as usize);
        let [a1, a2] = shape.actor_hidden.map(usize::from);
        let [k1, k2] = shape.critic_hidden.map(usize::from);
        let flat = shape.dense_input_len();
        use TensorKind::*;
        m.conv1.weight = conv(Conv1Weight, CONV1_KERNEL, IMAGE_CHANNELS, c1);
        m.conv1.bias = Some(vector(Conv1Bias));
        m.conv2.weight = conv(Conv2Weight, CONV2_KERNEL, c1, c2);
        m.conv2.bias = Some(vector(Conv2Bias));
        m.actor1.weight = dense(ActorFc1Weight, flat, a1);
        m.actor1.bias = Some(vector(ActorFc1Bias));
        m.actor2.weight = dense(ActorFc2Weight, a1, a2);
        m.actor2.bias = Some(vector(ActorFc2Bias));
        m.mean.weight = dense(ActorMeanWeight, a2, shape.mean_outputs());
        m.mean.bias = Some(vector(ActorMeanBias));
        m.log_std = vector(ActorLogStd);
        m.critic1.weight = dense(CriticFc1Weight, flat, k1);
        m.critic1.bias = Some(vector(CriticFc1Bias));
        m.critic2.weight = dense(CriticFc2Weight, k1, k2);
        m.critic2.bias = Some(vector(CriticFc2Bias));
        m.value.weight = dense(CriticValueWeight, k2, 1);
        m.value.bias = Some(vector(CriticValueBias));
        m
    }
}

impl ActorCritic {
    /// Exports every parameter in the weight-file layouts (conv HWIO, dense IO).
    pub fn to_weight_file(
        &self,
        shape: &NetworkShape,
        meta: &egodrive_shared::weights::PolicyMetadata,
    ) -> Result<Vec<u8>, egodrive_shared::weights::EncodeError> {
        fn data<const D: usize>(t: Tensor<D>) -> Vec<f32> {
            f32_values(t.into_data())
        }
        let conv = |p: &Param<Tensor<4>>| data(p.val().permute([2, 3, 1, 0]));
        let bias = |b: &Option<Param<Tensor<1>>>| b.as_ref().map(|p| data(p.val())).unwrap_or_default();
        use TensorKind::*;
        let tensors: Vec<(TensorKind, Vec<f32>)> = vec![
            (Conv1Weight, conv(&self.conv1.weight)),
            (Conv1Bias, bias(&self.conv1.bias)),
            (Conv2Weight, conv(&self.conv2.weight)),
            (Conv2Bias, bias(&self.conv2.bias)),
            (ActorFc1Weight, data(self.actor1.weight.val())),
            (ActorFc1Bias, bias(&self.actor1.bias)),
            (ActorFc2Weight, data(self.actor2.weight.val())),
            (ActorFc2Bias, bias(&self.actor2.bias)),
            (ActorMeanWeight, data(self.mean.weight.val())),
            (ActorMeanBias, bias(&self.mean.bias)),
            (ActorLogStd, data(self.log_std.val())),
            (CriticFc1Weight, data(self.critic1.weight.val())),
            (CriticFc1Bias, bias(&self.critic1.bias)),
            (CriticFc2Weight, data(self.critic2.weight.val())),
            (CriticFc2Bias, bias(&self.critic2.bias)),
            (CriticValueWeight, data(self.value.weight.val())),
            (CriticValueBias, bias(&self.value.bias)),
        ];
        egodrive_shared::weights::encode(shape, meta, |k| {
            tensors.iter().find(|(t, _)| *t == k).map_or(&[][..], |(_, v)| v)
        })
    }
}

/// The knots of each sample's highest-scoring plan, `[batch, 12]`, from the mean head's
/// `[batch, plans·13]` (the head itself for one plan).
pub fn chosen_plan(head: Tensor<2>, plans: usize) -> Tensor<2> {
    if plans <= 1 {
        return head;
    }
    let b = head.dims()[0];
    let scores = head.clone().slice([0..b, plans * ACTION_DIM..plans * (ACTION_DIM + 1)]);
    let index = scores.argmax(1).reshape([b, 1, 1]).repeat_dim(2, ACTION_DIM);
    plan_knots(head, plans, index)
}

/// The knots of each sample's plan nearest `driven` (`[batch, 12]`, the knots of the plan the
/// runtime drove, as its command carries them), `[batch, 12]`, from the mean head's
/// `[batch, plans·13]` (the head itself for one plan).
///
/// Why nearest: the runtime drives the best-scoring plan or, where the cage would stop it
/// for an obstacle, another one; the command carries that plan's knots, not its index. At
/// the first minibatch of an update the network is the one that acted, so the plan found is
/// the plan driven (to the runtime's 1e-4); the plans of a network started as manoeuvres
/// differ by a lane change, far more than an update moves them. The choice is detached: the
/// gradient reaches only the knots of the plan found.
pub fn driven_plan(head: Tensor<2>, plans: usize, driven: Tensor<2>) -> Tensor<2> {
    if plans <= 1 {
        return head;
    }
    let index = nearest_plan(head.clone(), plans, driven);
    plan_knots(head, plans, index)
}

/// Each sample's plan nearest `driven` (`[batch, 12]`), as the index [`plan_knots`] takes,
/// `[batch, 1, 12]`; computed on detached values. For a network of several plans.
pub fn nearest_plan(head: Tensor<2>, plans: usize, driven: Tensor<2>) -> Tensor<3, Int> {
    let b = head.dims()[0];
    let knots = head.detach().slice([0..b, 0..plans * ACTION_DIM]).reshape([b, plans, ACTION_DIM]);
    let distance = (knots - driven.detach().unsqueeze_dim::<3>(1)).square().sum_dim(2);
    distance.argmin(1).reshape([b, 1, 1]).repeat_dim(2, ACTION_DIM)
}

/// The knots of plan `index` (from [`nearest_plan`]) of each sample, `[batch, 12]`, from the
/// mean head's `[batch, plans·13]`.
pub fn plan_knots(head: Tensor<2>, plans: usize, index: Tensor<3, Int>) -> Tensor<2> {
    let b = head.dims()[0];
    head.slice([0..b, 0..plans * ACTION_DIM]).reshape([b, plans, ACTION_DIM]).gather(1, index).reshape([b, ACTION_DIM])
}

/// `[batch, ego.len() / batch]` from host values, or `None` when there are none.
pub fn ego_tensor(ego: &[f32], batch: usize, device: &Device) -> Option<Tensor<2>> {
    let width = ego.len() / batch.max(1);
    (width > 0).then(|| Tensor::from_data(TensorData::new(ego[..batch * width].to_vec(), [batch, width]), device))
}

/// ReLU(patches × weight + bias): a convolution once its input is laid out as patches.
fn dense_conv(bias: Option<Tensor<1>>, cols: Tensor<2>, weight: Tensor<2>) -> Tensor<2> {
    let mut y = cols.matmul(weight);
    if let Some(bias) = bias {
        y = y + bias.unsqueeze::<2>();
    }
    relu(y)
}

impl ActorCritic {
    /// The second convolution on the first's output rows (`[batch·side·pitch, c1]` in
    /// (batch, y, x) order, x < `pitch`, of which only x < `side` are read) → NHWC `[batch,
    /// out, out, c2]`.
    fn conv2_rows(&self, rows: Tensor<2>, batch: usize, side: usize, pitch: usize) -> Tensor<4> {
        let [cout, cin, k, _] = self.conv2.weight.dims();
        let device = rows.device();
        let grid = PatchGrid { batch, side, pitch, kernel: k, stride: CONV2_STRIDE };
        if crate::flex::supported(&device) {
            let bias = self.conv2.bias.as_ref().map(Param::val).unwrap_or_else(|| Tensor::zeros([cout], &device));
            let out = grid.out();
            return relu(row_conv(rows, self.conv2.weight.val(), bias, grid)).reshape([batch, out, out, cout]);
        }
        let (cols, out) = patches(rows, grid);
        // OIHW → rows in the patches' (ky, kx, c) order.
        let w: Tensor<2> = self.conv2.weight.val().permute([0, 2, 3, 1]).reshape([cout, k * k * cin]).transpose();
        dense_conv(self.conv2.bias.as_ref().map(Param::val), cols, w).reshape([batch, out, out, cout])
    }
}

/// The first convolution's patches of `batch` CHW images of `side`² pixels: one row per
/// output position (batch, oy, ox), columns in (c, ky, kx) order, i.e. the OIHW weight
/// flattened. The images need no gradient, so this is plain copying, a kernel row at a time.
fn image_patches(pixels: &[f32], batch: usize, side: usize) -> Vec<f32> {
    let (c, k, s) = (IMAGE_CHANNELS, CONV1_KERNEL, CONV1_STRIDE);
    let out = (side - k) / s + 1;
    let mut cols = Vec::with_capacity(batch * out * out * c * k * k);
    for image in pixels.chunks_exact(c * side * side).take(batch) {
        for y in 0..out {
            for x in 0..out {
                for plane in image.chunks_exact(side * side) {
                    for ky in 0..k {
                        let start = (y * s + ky) * side + x * s;
                        cols.extend_from_slice(&plane[start..start + k]);
                    }
                }
            }
        }
    }
    cols
}

/// The patches of a `kernel`×`kernel`, stride-`stride` convolution over a `side`² map held
/// as rows of channels (`[batch·side·pitch, c]` in (batch, y, x) order, x < `pitch`): one row per output position (batch,
/// oy, ox), columns in (ky, kx, c) order, and the output side.
///
/// One `select` of whole rows (the path off burn's flex backend; [`crate::row_conv`] on it):
/// a single gather forward, and backward autodiff's one scatter-add into one zeroed tensor
/// of the map's size. The space-to-depth view with four
/// shifted slices and a concatenation it replaced copied the patches three times forward and
/// zeroed four map-sized tensors backward (by `perf`, the slices' backward alone took 8 % of a
/// paper-size update).
fn patches(rows: Tensor<2>, grid: PatchGrid) -> (Tensor<2>, usize) {
    let c = rows.dims()[1];
    let (out, k) = (grid.out(), grid.kernel);
    let mut index = Vec::with_capacity(grid.batch * out * out * k * k);
    for n in 0..grid.batch {
        grid.for_each_in(n, |row| index.push(row as i64));
    }
    let len = index.len();
    let index = Tensor::<1, Int>::from_data(TensorData::new(index, [len]), &rows.device());
    (rows.select(0, index).reshape([grid.batch * out * out, k * k * c]), out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn f32_values_are_read_as_they_are() {
        assert_eq!(f32_values(TensorData::new(vec![1.5f32, -2.0], [2])), vec![1.5, -2.0]);
    }

    #[test]
    #[should_panic(expected = "not f32")]
    fn a_tensor_that_is_not_f32_stops_the_run_by_its_dtype() {
        f32_values(TensorData::new(vec![1.0f64, 2.0], [2]));
    }
}
