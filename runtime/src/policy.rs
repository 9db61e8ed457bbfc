//! The policy network's forward pass (DESIGN §4), on weights borrowed in place.
//!
//! input/255 → conv 8×8/4 → ReLU → conv 4×4/2 → ReLU → flatten (HWC) → actor FC → ReLU →
//! FC → ReLU → FC12 (mean) with a state-independent log-std; critic FC → ReLU → FC → ReLU
//! → FC1 (value) on the same encoder. A network with ego inputs joins the first
//! `ego_inputs` of [`EgoState::features`] to the flattened encoder before both heads. A network
//! of several plans has a wider mean head, every plan's 12 outputs and then one score per
//! plan; its mean is the highest-scoring plan's (the first of equal scores).
//!
//! Speed comes from the input being a segmentation image: a pixel takes one of nine
//! palette colours, so the first convolution's per-pixel term (3 inputs × C outputs) is a
//! table lookup, precomputed at load, and a kernel row of eight same-class pixels is one
//! lookup of a precomputed row sum. A non-palette pixel is computed with the very same
//! expressions, so every path gives the same bits. Later layers skip the zeros ReLU leaves
//! (about half), and every inner loop is a contiguous multiply-add over output channels
//! that the compiler vectorises without reordering any sum: results are the same bits at
//! every opt-level and on every target.

use egodrive_shared::dims::{
    ACTION_DIM, CONV1_KERNEL, CONV1_STRIDE, CONV2_KERNEL, CONV2_STRIDE, IMAGE_CHANNELS, IMAGE_HEIGHT, IMAGE_WIDTH,
    MAX_CONV1_CHANNELS, MAX_CONV1_SIDE, MAX_CONV2_CHANNELS, MAX_EGO_INPUTS, MAX_FLAT, MAX_HIDDEN, MAX_MEAN_OUTPUTS,
    MAX_PLANS,
};
use egodrive_shared::palette::CLASS_COUNT;
use egodrive_shared::{Class, EgoState, NetworkShape, SegmentationImage, TensorKind, WeightFile};

/// ML-Agents' clamp of the log standard deviation.
pub const LOG_STD_RANGE: (f32, f32) = (-20.0, 2.0);
/// Marks a network-input pixel whose colour is not in the palette.
const NOT_PALETTE: u8 = u8::MAX;
const CONV1_TAPS: usize = CONV1_KERNEL * CONV1_KERNEL;
/// First-convolution outputs for one input, padded to the maximum (unused lanes stay 0).
type Lanes = [f32; MAX_CONV1_CHANNELS];

/// The parameter tensors, borrowed from the weight file.
#[derive(Debug, Clone, Copy)]
struct Tensors<'w> {
    conv1_w: &'w [f32],
    conv1_b: &'w [f32],
    conv2_w: &'w [f32],
    conv2_b: &'w [f32],
    actor: [&'w [f32]; 6],
    log_std: &'w [f32],
    critic: [&'w [f32]; 6],
}

/// Activations of one forward pass: a fixed arena sized for the largest network.
#[derive(Clone)]
pub struct Scratch {
    classes: [u8; IMAGE_HEIGHT * IMAGE_WIDTH],
    conv1: [f32; MAX_CONV1_SIDE * MAX_CONV1_SIDE * MAX_CONV1_CHANNELS],
    /// The flattened encoder, then the ego inputs: the heads' first dense input.
    flat: [f32; MAX_DENSE_INPUT],
    h1: [f32; MAX_HIDDEN],
    h2: [f32; MAX_HIDDEN],
    /// The mean head's outputs: every plan's, then the plans' scores.
    head: [f32; MAX_MEAN_OUTPUTS],
    patch: [f32; CONV2_PATCH],
    nz: NonZero,
}

/// Inputs of one second-convolution output: 4×4 taps × the first convolution's channels.
const CONV2_PATCH: usize = CONV2_KERNEL * CONV2_KERNEL * MAX_CONV1_CHANNELS;

impl Scratch {
    /// A zeroed arena.
    pub const fn new() -> Self {
        Self {
            classes: [0; IMAGE_HEIGHT * IMAGE_WIDTH],
            conv1: [0.0; MAX_CONV1_SIDE * MAX_CONV1_SIDE * MAX_CONV1_CHANNELS],
            flat: [0.0; MAX_DENSE_INPUT],
            h1: [0.0; MAX_HIDDEN],
            h2: [0.0; MAX_HIDDEN],
            head: [0.0; MAX_MEAN_OUTPUTS],
            patch: [0.0; CONV2_PATCH],
            nz: NonZero::new(),
        }
    }
}

impl Default for Scratch {
    fn default() -> Self {
        Self::new()
    }
}

/// What one forward pass yields.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Forward {
    /// Mean of the Gaussian policy.
    pub mean: [f32; ACTION_DIM],
    /// Clamped log standard deviation.
    pub log_std: [f32; ACTION_DIM],
    /// Critic value.
    pub value: f32,
    /// Which plan the mean is (0 for a network of one plan).
    pub plan: u8,
    /// Every plan's knots, in plan order (only the first for a network of one plan).
    pub plans: [[f32; ACTION_DIM]; MAX_PLANS],
    /// Every plan's score (all 0 for a network of one plan).
    pub scores: [f32; MAX_PLANS],
}

/// A loaded policy: tensor views plus the first convolution's palette table.
#[derive(Clone)]
pub struct Policy<'w> {
    shape: NetworkShape,
    t: Tensors<'w>,
    /// `[tap][class]`: the first convolution's term for a palette pixel.
    table: [Lanes; CONV1_TAPS * CLASS_COUNT],
    /// `[kernel row][class]`: the sum over a kernel row whose eight pixels share one class,
    /// summed exactly as the general path sums (so both give the same bits).
    row_table: [Lanes; CONV1_KERNEL * CLASS_COUNT],
}

impl core::fmt::Debug for Policy<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Policy").field("shape", &self.shape).finish_non_exhaustive()
    }
}

/// The first convolution's term of one pixel at one tap: Σ_c w[c][o]·x_c, c in order.
#[inline(always)]
fn pixel_term(w_tap: &[f32], c1: usize, rgb: [u8; 3]) -> Lanes {
    let x = rgb.map(|b| b as f32 / 255.0);
    let mut out = [0.0f32; MAX_CONV1_CHANNELS];
    let (Some(w0), Some(w1), Some(w2)) = (w_tap.get(..c1), w_tap.get(c1..2 * c1), w_tap.get(2 * c1..3 * c1)) else {
        return out;
    };
    for (((o, a), b), c) in out.iter_mut().zip(w0).zip(w1).zip(w2) {
        *o = a * x[0] + b * x[1] + c * x[2];
    }
    out
}

#[inline(always)]
fn add_lanes(acc: &mut Lanes, term: &Lanes) {
    for (a, t) in acc.iter_mut().zip(term) {
        *a += *t;
    }
}

/// Output columns a dense layer accumulates in registers at a time.
const BLOCK: usize = 32;
/// Longest input of any dense product: the flattened encoder and the ego inputs (conv2's
/// per-position input, 16 taps × 16 channels, is shorter).
const MAX_DENSE_INPUT: usize = MAX_FLAT + MAX_EGO_INPUTS;

/// The non-zero entries of an input vector, gathered once per layer so the column blocks
/// skip ReLU's zeros without re-testing them.
#[derive(Clone)]
struct NonZero {
    index: [u16; MAX_DENSE_INPUT],
    value: [f32; MAX_DENSE_INPUT],
}

impl NonZero {
    const fn new() -> Self {
        Self { index: [0; MAX_DENSE_INPUT], value: [0.0; MAX_DENSE_INPUT] }
    }

    /// Gathers the non-zeros of `x`; returns how many.
    fn gather(&mut self, x: &[f32]) -> usize {
        let mut n = 0;
        for (i, &xi) in x.iter().enumerate() {
            if xi != 0.0
                && let (Some(slot_i), Some(slot_v)) = (self.index.get_mut(n), self.value.get_mut(n))
            {
                *slot_i = i as u16;
                *slot_v = xi;
                n += 1;
            }
        }
        n
    }
}

/// out = bias + Σ_i x_i · W[i] over the non-zero x_i in index order (W in `[in][out]`
/// layout), then ReLU if asked. Columns go in register blocks of [`BLOCK`]; every output
/// is summed in the same order whatever the blocking, so the bits do not depend on it.
#[inline(always)]
fn dense(x: &[f32], w: &[f32], b: &[f32], out: &mut [f32], relu: bool, nz: &mut NonZero) {
    let n = out.len();
    let count = nz.gather(x);
    let (index, value) = (nz.index.get(..count).unwrap_or(&[]), nz.value.get(..count).unwrap_or(&[]));
    let blocks = n / BLOCK;
    for blk in 0..blocks {
        let base = blk * BLOCK;
        let mut acc = [0.0f32; BLOCK];
        for (a, bias) in acc.iter_mut().zip(b.get(base..).unwrap_or(&[])) {
            *a = *bias;
        }
        for (&i, &xi) in index.iter().zip(value) {
            let at = i as usize * n + base;
            let Some(row) = w.get(at..at + BLOCK).and_then(|r| <&[f32; BLOCK]>::try_from(r).ok()) else { continue };
            for (a, wi) in acc.iter_mut().zip(row) {
                *a += xi * wi;
            }
        }
        for (o, a) in out.iter_mut().skip(base).zip(acc) {
            *o = a;
        }
    }
    for col in blocks * BLOCK..n {
        let mut acc = b.get(col).copied().unwrap_or(0.0);
        for (&i, &xi) in index.iter().zip(value) {
            acc += xi * w.get(i as usize * n + col).copied().unwrap_or(0.0);
        }
        if let Some(o) = out.get_mut(col) {
            *o = acc;
        }
    }
    if relu {
        for o in out.iter_mut() {
            *o = o.max(0.0);
        }
    }
}

/// The highest of `scores` (the first of equal ones).
pub fn best_plan(scores: &[f32]) -> u8 {
    let mut best = 0;
    for (k, score) in scores.iter().enumerate() {
        if *score > scores.get(best).copied().unwrap_or(f32::NEG_INFINITY) {
            best = k;
        }
    }
    best as u8
}

/// The plan whose probability under softmax(`scores`) covers the uniform draw `u`: plan k
/// where P(0) + … + P(k − 1) ≤ u < P(0) + … + P(k) (the inverse of the choice's distribution
/// function, so that a uniform u draws plan k with probability P(k)). A draw outside [0, 1),
/// or scores that are not finite, choose as [`best_plan`] does.
pub fn drawn_plan(scores: &[f32], u: f32) -> u8 {
    let best = best_plan(scores);
    let top = scores.get(best as usize).copied().unwrap_or(0.0);
    if !(0.0..1.0).contains(&u) || !scores.iter().all(|s| s.is_finite()) {
        return best;
    }
    // Shifted by the highest score, so no exponential overflows.
    let total: f32 = scores.iter().map(|s| libm::expf(s - top)).sum();
    let mut below = 0.0;
    for (k, s) in scores.iter().enumerate() {
        below += libm::expf(s - top) / total;
        if u < below {
            return k as u8;
        }
    }
    // Rounding left the last boundary just below u: the last plan.
    scores.len().saturating_sub(1) as u8
}

impl<'w> Policy<'w> {
    /// Borrows the tensors of a validated file and builds the palette table.
    pub fn new(file: &WeightFile<'w>) -> Self {
        use TensorKind::*;
        let t = Tensors {
            conv1_w: file.tensor(Conv1Weight),
            conv1_b: file.tensor(Conv1Bias),
            conv2_w: file.tensor(Conv2Weight),
            conv2_b: file.tensor(Conv2Bias),
            actor: [
                file.tensor(ActorFc1Weight),
                file.tensor(ActorFc1Bias),
                file.tensor(ActorFc2Weight),
                file.tensor(ActorFc2Bias),
                file.tensor(ActorMeanWeight),
                file.tensor(ActorMeanBias),
            ],
            log_std: file.tensor(ActorLogStd),
            critic: [
                file.tensor(CriticFc1Weight),
                file.tensor(CriticFc1Bias),
                file.tensor(CriticFc2Weight),
                file.tensor(CriticFc2Bias),
                file.tensor(CriticValueWeight),
                file.tensor(CriticValueBias),
            ],
        };
        let shape = *file.shape();
        let c1 = (shape.conv1_channels as usize).min(MAX_CONV1_CHANNELS);
        let mut table = [[0.0f32; MAX_CONV1_CHANNELS]; CONV1_TAPS * CLASS_COUNT];
        for (tap, per_class) in table.chunks_exact_mut(CLASS_COUNT).enumerate() {
            let w_tap = t.conv1_w.get(tap * IMAGE_CHANNELS * c1..).unwrap_or(&[]);
            for (entry, class) in per_class.iter_mut().zip(Class::ALL) {
                *entry = pixel_term(w_tap, c1, class.color());
            }
        }
        let mut row_table = [[0.0f32; MAX_CONV1_CHANNELS]; CONV1_KERNEL * CLASS_COUNT];
        for (ky, per_class) in row_table.chunks_exact_mut(CLASS_COUNT).enumerate() {
            for (class, entry) in per_class.iter_mut().enumerate() {
                for kx in 0..CONV1_KERNEL {
                    if let Some(term) = table.get((ky * CONV1_KERNEL + kx) * CLASS_COUNT + class) {
                        add_lanes(entry, term);
                    }
                }
            }
        }
        Self { shape, t, table, row_table }
    }

    /// The network's shape.
    pub fn shape(&self) -> &NetworkShape {
        &self.shape
    }

    /// Runs the network on `image` and, if the shape has ego inputs, on `ego`.
    pub fn forward(&self, image: &SegmentationImage, ego: &EgoState, s: &mut Scratch) -> Forward {
        let shape = &self.shape;
        let d = (shape.downsample as usize).max(1);
        let side = shape.input_side().min(IMAGE_HEIGHT);
        let (c1, c2) = (
            (shape.conv1_channels as usize).min(MAX_CONV1_CHANNELS),
            (shape.conv2_channels as usize).min(MAX_CONV2_CHANNELS),
        );
        let (s1, s2) = (shape.conv1_side().min(MAX_CONV1_SIDE), shape.conv2_side());

        // Network input: one class index per (downsampled, nearest-neighbour) pixel.
        if d == 1 {
            for (cls, px) in s.classes.iter_mut().zip(image.pixels.chunks_exact(IMAGE_CHANNELS)) {
                let rgb = [
                    px.first().copied().unwrap_or(0),
                    px.get(1).copied().unwrap_or(0),
                    px.get(2).copied().unwrap_or(0),
                ];
                *cls = Class::from_color(rgb).map_or(NOT_PALETTE, |c| c as u8);
            }
        }
        for (row, line) in s.classes.chunks_mut(IMAGE_WIDTH).take(if d == 1 { 0 } else { side }).enumerate() {
            for (col, cls) in line.iter_mut().take(side).enumerate() {
                let rgb = image.rgb(row * d + d / 2, col * d + d / 2).unwrap_or([0; 3]);
                *cls = Class::from_color(rgb).map_or(NOT_PALETTE, |c| c as u8);
            }
        }

        // conv1 (8×8, stride 4) + ReLU, HWC. Each kernel row's eight terms are summed into a
        // row segment first; a segment of one palette class (most of a segmentation image)
        // is a single lookup of the precomputed row sum.
        for oy in 0..s1 {
            for ox in 0..s1 {
                let mut acc = [0.0f32; MAX_CONV1_CHANNELS];
                for (a, b) in acc.iter_mut().zip(self.t.conv1_b) {
                    *a = *b;
                }
                for ky in 0..CONV1_KERNEL {
                    let row = oy * CONV1_STRIDE + ky;
                    let at = row * IMAGE_WIDTH + ox * CONV1_STRIDE;
                    let seg: [u8; CONV1_KERNEL] = s
                        .classes
                        .get(at..at + CONV1_KERNEL)
                        .and_then(|c| c.try_into().ok())
                        .unwrap_or([NOT_PALETTE; 8]);
                    let first = seg[0] as usize;
                    let uniform = u64::from_le_bytes(seg) == (first as u64) * 0x0101_0101_0101_0101;
                    if uniform && first < CLASS_COUNT {
                        if let Some(sum) = self.row_table.get(ky * CLASS_COUNT + first) {
                            add_lanes(&mut acc, sum);
                        }
                        continue;
                    }
                    let mut sum = [0.0f32; MAX_CONV1_CHANNELS];
                    for (kx, &cls) in seg.iter().enumerate() {
                        let tap = ky * CONV1_KERNEL + kx;
                        if (cls as usize) < CLASS_COUNT {
                            if let Some(term) = self.table.get(tap * CLASS_COUNT + cls as usize) {
                                add_lanes(&mut sum, term);
                            }
                        } else {
                            let col = ox * CONV1_STRIDE + kx;
                            let rgb = image.rgb(row * d + d / 2, col * d + d / 2).unwrap_or([0; 3]);
                            let w_tap = self.t.conv1_w.get(tap * IMAGE_CHANNELS * c1..).unwrap_or(&[]);
                            add_lanes(&mut sum, &pixel_term(w_tap, c1, rgb));
                        }
                    }
                    add_lanes(&mut acc, &sum);
                }
                let at = (oy * s1 + ox) * c1;
                if let Some(out) = s.conv1.get_mut(at..at + c1) {
                    for (o, a) in out.iter_mut().zip(acc) {
                        *o = a.max(0.0);
                    }
                }
            }
        }

        // conv2 (4×4, stride 2) + ReLU, HWC, straight into the flattened encoder output. The
        // HWIO kernel is a dense [tap·in][out] matrix, so each output position is a dense
        // product of its gathered 4×4×C patch.
        let patch_len = CONV2_KERNEL * CONV2_KERNEL * c1;
        for oy in 0..s2 {
            for ox in 0..s2 {
                for ky in 0..CONV2_KERNEL {
                    for kx in 0..CONV2_KERNEL {
                        let src = ((oy * CONV2_STRIDE + ky) * s1 + ox * CONV2_STRIDE + kx) * c1;
                        let dst = (ky * CONV2_KERNEL + kx) * c1;
                        if let (Some(from), Some(to)) = (s.conv1.get(src..src + c1), s.patch.get_mut(dst..dst + c1)) {
                            for (t, f) in to.iter_mut().zip(from) {
                                *t = *f;
                            }
                        }
                    }
                }
                let at = (oy * s2 + ox) * c2;
                let (Some(patch), Some(out)) = (s.patch.get(..patch_len), s.flat.get_mut(at..at + c2)) else {
                    continue;
                };
                dense(patch, self.t.conv2_w, self.t.conv2_b, out, true, &mut s.nz);
            }
        }

        let ego_len = (shape.ego_inputs as usize).min(MAX_EGO_INPUTS);
        for (slot, f) in s.flat.iter_mut().skip(shape.flat_len()).zip(ego.features()).take(ego_len) {
            *slot = f;
        }
        let flat = s.flat.get(..shape.flat_len() + ego_len).unwrap_or(&[]);
        let mut out = Forward::default();
        let [a1, a2] = shape.actor_hidden.map(|w| (w as usize).min(MAX_HIDDEN));
        let [k1, k2] = shape.critic_hidden.map(|w| (w as usize).min(MAX_HIDDEN));
        let [w1, b1, w2, b2, w3, b3] = self.t.actor;
        dense(flat, w1, b1, &mut s.h1[..a1], true, &mut s.nz);
        dense(&s.h1[..a1], w2, b2, &mut s.h2[..a2], true, &mut s.nz);
        let outputs = shape.mean_outputs().min(MAX_MEAN_OUTPUTS);
        if let Some(head) = s.head.get_mut(..outputs) {
            dense(&s.h2[..a2], w3, b3, head, false, &mut s.nz);
        }
        let plans = (shape.plans as usize).clamp(1, MAX_PLANS);
        for (knots, head) in out.plans.iter_mut().zip(s.head.chunks_exact(ACTION_DIM)).take(plans) {
            for (o, h) in knots.iter_mut().zip(head) {
                *o = *h;
            }
        }
        if plans > 1 {
            for (score, head) in out.scores.iter_mut().zip(s.head.get(plans * ACTION_DIM..outputs).unwrap_or(&[])) {
                *score = *head;
            }
            out.plan = best_plan(&out.scores[..plans]);
        }
        out.mean = out.plans.get(out.plan as usize).copied().unwrap_or_default();
        let [w1, b1, w2, b2, w3, b3] = self.t.critic;
        dense(flat, w1, b1, &mut s.h1[..k1], true, &mut s.nz);
        dense(&s.h1[..k1], w2, b2, &mut s.h2[..k2], true, &mut s.nz);
        let mut value = [0.0f32; 1];
        dense(&s.h2[..k2], w3, b3, &mut value, false, &mut s.nz);
        out.value = value[0];
        for (o, l) in out.log_std.iter_mut().zip(self.t.log_std) {
            *o = l.clamp(LOG_STD_RANGE.0, LOG_STD_RANGE.1);
        }
        out
    }
}
