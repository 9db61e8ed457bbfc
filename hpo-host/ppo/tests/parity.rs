#[path = "../../../runtime/tests/support/mod.rs"]
mod support;

use burn::prelude::*;
use burn::tensor::TensorData;
use egodrive_ppo::ActorCritic;
use egodrive_runtime::{Policy, Scratch};
use egodrive_shared::{CameraModel, EgoState, NetworkShape, WeightFile};

#[test]
fn burn_and_runtime_agree() {
    let device = Device::flex();
    let with_ego = NetworkShape { ego_inputs: 4, ..support::SMALL };
    let with_plans = NetworkShape { plans: 3, ..with_ego };
    let ego = EgoState { speed: 7.3, accel: -0.8, yaw_rate: 0.05, steering: 0.02, timestamp_ns: 0 };
    let mut chosen = Vec::new();
    for shape in [NetworkShape::PAPER, support::SMALL, with_ego, with_plans] {
        let w = support::random_policy(&shape, 3);
        let file = WeightFile::parse(&w).unwrap();
        let policy = Policy::new(&file);
        let model = ActorCritic::from_weight_file(&file, &device);
        let d = shape.downsample as usize;
        let side = 84 / d;
        for obstacle in [None, Some((12.0, 0.5))] {
            let img = support::road_scene(&CameraModel::default(), obstacle);
            let mut s = Scratch::new();
            let fwd = policy.forward(&img, &ego, &mut s);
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
            let e = ego.features()[..shape.ego_inputs as usize].to_vec();
            let out = model.forward(x, egodrive_ppo::model::ego_tensor(&e, 1, &device));
            let mean: Vec<f32> = out.mean.into_data().try_to_vec::<f32>().unwrap();
            let head: Vec<f32> = out.head.into_data().try_to_vec::<f32>().unwrap();
            assert_eq!(head.len(), shape.mean_outputs());
            if shape.plans > 1 {
                // The runtime drives the plan burn scores highest, and burn's mean is its knots.
                let p = shape.plans as usize;
                let scores = &head[p * 12..];
                let best = (0..p).fold(0, |b, k| if scores[k] > scores[b] { k } else { b });
                assert_eq!(fwd.plan as usize, best, "scores {scores:?}");
                assert_eq!(&mean[..], &head[best * 12..(best + 1) * 12]);
                chosen.push(best);
            } else {
                assert_eq!(fwd.plan, 0);
            }
            let value: Vec<f32> = out.value.into_data().try_to_vec::<f32>().unwrap();
            let log_std: Vec<f32> = out.log_std.into_data().try_to_vec::<f32>().unwrap();
            let max_diff = mean.iter().zip(fwd.mean).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
            println!("{shape:?}: max |Δmean| {max_diff:e}, value {} vs {}", value[0], fwd.value);
            assert!(max_diff <= 1e-4);
            assert!((value[0] - fwd.value).abs() <= 1e-4);
            assert!(log_std.iter().zip(fwd.log_std).all(|(a, b)| (a - b).abs() <= 1e-6));
        }
    }
    assert_eq!(chosen.len(), 2, "both scenes ran the network of three plans");
}

/// A network with ego inputs reads them: the same image at another speed gives another
/// plan and value, and a network without ignores the ego state.
#[test]
fn the_ego_inputs_reach_both_heads() {
    let img = support::road_scene(&CameraModel::default(), None);
    let (slow, fast) = (EgoState { speed: 2.0, ..EgoState::default() }, EgoState { speed: 9.0, ..EgoState::default() });
    for (shape, reads) in [(support::SMALL, false), (NetworkShape { ego_inputs: 1, ..support::SMALL }, true)] {
        let w = support::random_policy(&shape, 5);
        let file = WeightFile::parse(&w).unwrap();
        let policy = Policy::new(&file);
        let mut s = Scratch::new();
        let (a, b) = (policy.forward(&img, &slow, &mut s), policy.forward(&img, &fast, &mut s));
        assert_eq!(a.mean != b.mean, reads, "{shape:?}");
        assert_eq!(a.value != b.value, reads, "{shape:?}");
    }
}

/// The trainer's convolutions run as matrix products over patches; burn's own `Conv2d` is
/// their oracle, for the outputs and for every parameter's gradient through the PPO loss.
#[test]
fn matmul_convolutions_match_burns_conv2d_in_value_and_gradient() {
    use burn::optim::{GradientsParams, SgdConfig};
    use egodrive_ppo::loss::{RatioMode, Targets, ppo_loss};
    use egodrive_shared::network::TensorKind;
    use egodrive_shared::weights::{AlignedBytes, PolicyMetadata};

    let device = Device::flex().autodiff();
    for shape in [support::SMALL, NetworkShape::PAPER] {
        let side = shape.input_side();
        let b = 3;
        let noise =
            |n: usize, k: f32| -> Vec<f32> { (0..n).map(|i| ((i as f32 * 0.37 + k).sin() * 43.7).fract()).collect() };
        let pixels: Vec<f32> = noise(b * 3 * side * side, 0.1).iter().map(|v| v.abs()).collect();
        let images = Tensor::<4>::from_data(TensorData::new(pixels, [b, 3, side, side]), &device);
        let targets = || Targets {
            actions: Tensor::from_data(TensorData::new(noise(b * 12, 1.0), [b, 12]), &device),
            old_log_prob: Tensor::from_data(TensorData::new(noise(b * 12, 2.0), [b, 12]), &device),
            advantages: Tensor::from_data(TensorData::new(noise(b, 3.0), [b]), &device),
            returns: Tensor::from_data(TensorData::new(noise(b, 4.0), [b]), &device),
            old_values: Tensor::from_data(TensorData::new(noise(b, 5.0), [b]), &device),
        };
        let model = ActorCritic::init(&shape, 7, &device);
        let export =
            |m: &ActorCritic| AlignedBytes::from_slice(&m.to_weight_file(&shape, &PolicyMetadata::default()).unwrap());
        let before = export(&model);

        let fast = model.forward(images.clone(), None);
        let oracle = model.forward_reference(images.clone(), None);
        let diff = |a: Tensor<2>, b: Tensor<2>| -> f32 {
            let (a, b) = (a.into_data().try_to_vec::<f32>().unwrap(), b.into_data().try_to_vec::<f32>().unwrap());
            a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
        };
        assert!(diff(fast.mean.clone(), oracle.mean.clone()) <= 1e-5, "{shape:?} mean");
        assert!(diff(fast.value.clone().unsqueeze(), oracle.value.clone().unsqueeze()) <= 1e-5, "{shape:?} value");

        // One plain SGD step of learning rate 1 per path: weights before minus after is the gradient.
        let stepped = |out| {
            let loss = ppo_loss(out, targets(), 0.2, 1e-3, RatioMode::PerDimension, None);
            let grads = GradientsParams::from_grads(loss.total.backward(), &model);
            export(&SgdConfig::new().init().step(1.0, model.clone(), grads))
        };
        let (after_fast, after_oracle) = (stepped(fast), stepped(oracle));
        let (w0, wf, wo) = (
            WeightFile::parse(&before).unwrap(),
            WeightFile::parse(&after_fast).unwrap(),
            WeightFile::parse(&after_oracle).unwrap(),
        );
        for kind in [
            TensorKind::Conv1Weight,
            TensorKind::Conv1Bias,
            TensorKind::Conv2Weight,
            TensorKind::Conv2Bias,
            TensorKind::ActorFc1Weight,
            TensorKind::CriticFc1Weight,
        ] {
            let grad = |w: &WeightFile<'_>| -> Vec<f32> {
                w0.tensor(kind).iter().zip(w.tensor(kind)).map(|(a, b)| a - b).collect()
            };
            let (gf, go) = (grad(&wf), grad(&wo));
            let scale = go.iter().fold(0.0f32, |m, g| m.max(g.abs()));
            let worst = gf.iter().zip(&go).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
            println!("{shape:?} {kind:?}: max |grad| {scale:e}, max |Δgrad| {worst:e}");
            assert!(scale > 0.0, "{kind:?} gets no gradient");
            assert!(worst <= 1e-3 * scale, "{kind:?}: {worst:e} against {scale:e}");
        }
    }
}
