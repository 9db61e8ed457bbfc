#[path = "../../../runtime/tests/support/mod.rs"]
mod support;

use burn::prelude::*;
use burn::tensor::TensorData;
use egodrive_ppo::ActorCritic;
use egodrive_runtime::{Policy, Scratch};
use egodrive_shared::{CameraModel, NetworkShape, WeightFile};

#[test]
fn burn_and_runtime_agree() {
    let device = Device::flex();
    for shape in [NetworkShape::PAPER, support::SMALL] {
        let w = support::random_policy(&shape, 3);
        let file = WeightFile::parse(&w).unwrap();
        let policy = Policy::new(&file);
        let model = ActorCritic::from_weight_file(&file, &device);
        let d = shape.downsample as usize;
        let side = 84 / d;
        for obstacle in [None, Some((12.0, 0.5))] {
            let img = support::road_scene(&CameraModel::default(), obstacle);
            let mut s = Scratch::new();
            let fwd = policy.forward(&img, &mut s);
            let mut chw = vec![0f32; 3 * side * side];
            for r in 0..side {
                for c in 0..side {
                    let rgb = img.rgb(r * d + d / 2, c * d + d / 2).unwrap();
                    for ch in 0..3 {
                        chw[ch * side * side + r * side + c] = rgb[ch] as f32 / 255.0;
                    }
                }
            }
            let x = Tensor::<4>::from_data(TensorData::new(chw, [1, 3, side, side]), &device);
            let out = model.forward(x);
            let mean: Vec<f32> = out.mean.into_data().try_to_vec::<f32>().unwrap();
            let value: Vec<f32> = out.value.into_data().try_to_vec::<f32>().unwrap();
            let log_std: Vec<f32> = out.log_std.into_data().try_to_vec::<f32>().unwrap();
            let max_diff = mean.iter().zip(fwd.mean).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
            println!("{shape:?}: max |Δmean| {max_diff:e}, value {} vs {}", value[0], fwd.value);
            assert!(max_diff <= 1e-4);
            assert!((value[0] - fwd.value).abs() <= 1e-4);
            assert!(log_std.iter().zip(fwd.log_std).all(|(a, b)| (a - b).abs() <= 1e-6));
        }
    }
}
