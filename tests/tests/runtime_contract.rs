//! The host-side weight encoder and the no_std runtime agree on the contract, and the
//! runtime is deterministic across independent instances.

use egodrive_runtime::{Mode, Runtime, RuntimeConfig};
use egodrive_shared::{Class, Command, EgoState, NetworkShape, Observation, SegmentationImage};
use egodrive_tests::host_policy;

fn scene(step: u64) -> Observation {
    let mut img = SegmentationImage::filled(Class::Sky);
    for r in 36..84 {
        for c in 0..84 {
            let class = if (c as i64 - 42).abs() < (r as i64 - 30) { Class::Road } else { Class::Terrain };
            img.set(r, c, class);
        }
    }
    // Noise that moves with the step, so each observation differs.
    img.set(40 + (step % 40) as usize, (step * 7 % 84) as usize, Class::Cone);
    let t = step * 100_000_000;
    Observation::new(3, step, t, EgoState { speed: 10.0, timestamp_ns: t, ..Default::default() }, img)
}

#[test]
fn two_runtimes_on_the_same_inputs_give_the_same_bits() {
    for shape in [
        NetworkShape::PAPER,
        NetworkShape { downsample: 2, actor_hidden: [64, 64], critic_hidden: [64, 64], ..NetworkShape::PAPER },
    ] {
        let weights = host_policy(&shape, 42);
        let mut a = Runtime::new(&weights, RuntimeConfig::default()).unwrap();
        let mut b = Runtime::new(&weights, RuntimeConfig::default()).unwrap();
        for step in 0..40 {
            let obs = scene(step);
            let noise: [f32; 12] = core::array::from_fn(|i| ((step as f32) * 0.37 + i as f32).sin());
            let (mut ca, mut cb) = (Command::default(), Command::default());
            let sa = a.step(&obs, Mode::Sampled(noise), obs.header.timestamp_ns, &mut ca);
            let sb = b.step(&obs, Mode::Sampled(noise), obs.header.timestamp_ns, &mut cb);
            assert_eq!(sa, sb);
            let bits =
                |c: &Command| c.trajectory.points.iter().flat_map(|p| p.values()).map(f32::to_bits).collect::<Vec<_>>();
            assert_eq!(bits(&ca), bits(&cb), "step {step}");
            assert_eq!(ca.header.sequence, step);
            assert_eq!(ca.header.agent, 3);
            assert_eq!(ca.header.policy_id, a.policy_id());
        }
    }
}

#[test]
fn sampled_log_probs_match_the_gaussian_density() {
    let weights = host_policy(&NetworkShape::PAPER, 1);
    let mut rt = Runtime::new(&weights, RuntimeConfig::default()).unwrap();
    let obs = scene(5);
    let noise = [0.3, -1.2, 0.0, 2.0, -0.5, 0.7, 1.1, -2.2, 0.05, 0.9, -0.4, 1.6];
    let mut cmd = Command::default();
    rt.step(&obs, Mode::Sampled(noise), obs.header.timestamp_ns, &mut cmd);
    let p = &cmd.policy;
    for i in 0..12 {
        let std = (p.log_std[i] as f64).exp();
        let z = (p.raw_action[i] as f64 - p.mean[i] as f64) / std;
        let expected = -0.5 * z * z - std.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln();
        assert!((p.log_prob[i] as f64 - expected).abs() < 1e-4, "dim {i}: {} vs {expected}", p.log_prob[i]);
    }
}
