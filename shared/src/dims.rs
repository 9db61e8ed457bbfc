//! Dimensions every egodrive component agrees on, as constants.
//!
//! The camera frame, the action and the trajectory have one size across the stack; the
//! network maxima bound every buffer of the runtime so one build serves the quick and the
//! paper-sized networks.

/// Camera image height in pixels.
pub const IMAGE_HEIGHT: usize = 84;
/// Camera image width in pixels.
pub const IMAGE_WIDTH: usize = 84;
/// Colour channels per pixel (RGB, HWC order).
pub const IMAGE_CHANNELS: usize = 3;
/// Bytes of one camera frame.
pub const IMAGE_LEN: usize = IMAGE_HEIGHT * IMAGE_WIDTH * IMAGE_CHANNELS;

/// Trajectory knots the policy places.
pub const KNOTS: usize = 6;
/// Network outputs: per knot a lateral position and a speed.
pub const ACTION_DIM: usize = 2 * KNOTS;
/// Points of the trajectory handed to the car controller.
pub const TRAJECTORY_POINTS: usize = 23;
/// Values per trajectory point (x, y, heading, curvature, s, dκ/ds, v, a, t, jerk).
pub const TRAJECTORY_VALUES: usize = 10;

/// Largest channel count of the first convolution.
pub const MAX_CONV1_CHANNELS: usize = 16;
/// Largest channel count of the second convolution.
pub const MAX_CONV2_CHANNELS: usize = 32;
/// Kernel size and stride of the first convolution (fixed by the topology).
pub const CONV1_KERNEL: usize = 8;
/// Stride of the first convolution.
pub const CONV1_STRIDE: usize = 4;
/// Kernel size of the second convolution.
pub const CONV2_KERNEL: usize = 4;
/// Stride of the second convolution.
pub const CONV2_STRIDE: usize = 2;
/// Largest width of a hidden dense layer.
pub const MAX_HIDDEN: usize = 256;
/// Largest input downsampling factor (84 must be divisible by it).
pub const MAX_DOWNSAMPLE: usize = 4;
/// Most ego-state values a network may join to its visual encoding
/// ([`EgoState::features`](crate::messages::EgoState::features)).
pub const MAX_EGO_INPUTS: usize = 4;

/// Most plans (knot sets) a network's mean head may offer ([`NetworkShape::plans`]).
pub const MAX_PLANS: usize = 3;
/// Largest mean-head output: every plan's knots, then one score per plan.
pub const MAX_MEAN_OUTPUTS: usize = MAX_PLANS * ACTION_DIM + MAX_PLANS;

/// Output side of a valid (unpadded) convolution.
pub const fn conv_out(input: usize, kernel: usize, stride: usize) -> usize {
    if input < kernel || stride == 0 { 0 } else { (input - kernel) / stride + 1 }
}

/// Largest first-convolution output side (at 84×84 input).
pub const MAX_CONV1_SIDE: usize = conv_out(IMAGE_HEIGHT, CONV1_KERNEL, CONV1_STRIDE);
/// Largest second-convolution output side.
pub const MAX_CONV2_SIDE: usize = conv_out(MAX_CONV1_SIDE, CONV2_KERNEL, CONV2_STRIDE);
/// Largest flattened encoder output (2592 for the paper's network).
pub const MAX_FLAT: usize = MAX_CONV2_SIDE * MAX_CONV2_SIDE * MAX_CONV2_CHANNELS;

const _: () = assert!(MAX_CONV1_SIDE == 20 && MAX_CONV2_SIDE == 9 && MAX_FLAT == 2592);
const _: () =
    assert!(IMAGE_HEIGHT.is_multiple_of(2) && IMAGE_HEIGHT.is_multiple_of(3) && IMAGE_HEIGHT.is_multiple_of(4));
