//! What the network reads of an observation, as the runtime reads it: the (downsampled)
//! image as CHW bytes and the ego inputs.

use egodrive_shared::Observation;

/// CHW bytes of the network input (nearest-neighbour downsampling, like the runtime).
pub fn network_input(obs: &Observation, downsample: usize) -> Vec<u8> {
    let d = downsample.max(1);
    let side = 84 / d;
    let mut out = vec![0u8; 3 * side * side];
    for r in 0..side {
        for c in 0..side {
            let rgb = obs.image.rgb(r * d + d / 2, c * d + d / 2).unwrap_or([0; 3]);
            for ch in 0..3 {
                out[ch * side * side + r * side + c] = rgb[ch];
            }
        }
    }
    out
}

/// The network's ego inputs for `obs`: the first `ego_inputs` of `EgoState::features`, as
/// the runtime joins them (none for the paper's image-only network).
pub fn ego_input(obs: &Observation, ego_inputs: usize) -> Vec<f32> {
    obs.ego.features().into_iter().take(ego_inputs).collect()
}
