//! Perception noise: ≈5% of pixels, mostly within 2 px of a class boundary, reproducible.

use egodrive_shared::CameraModel;
use egodrive_sim::camera::{Camera, ClassFrame, PIXELS, TaggedSolid};
use egodrive_sim::noise::{apply, boundary_distance};
use egodrive_sim::rng::{Purpose, stream};
use egodrive_sim::track::Track;
use egodrive_sim::{SimConfig, TrackLayout};

/// Clean frames from poses all round the lap, some across lanes and askew, with cones.
fn clean_frames() -> Vec<ClassFrame> {
    let track = Track::new(TrackLayout::default());
    let camera = Camera::new(CameraModel::default());
    (0..120)
        .map(|i| {
            let s = track.lap_length() * i as f32 / 120.0;
            let d = [-3.5, 0.0, 3.5, 1.0][i % 4];
            let mut pose = track.pose(s, d);
            pose.yaw += [0.0, 0.05, -0.08][i % 3];
            let (cx, cy) = track.pose(s + 15.0, d).to_world(0.0, 0.0);
            let cone = egodrive_sim::geometry::Solid::Cylinder { x: cx, y: cy, radius: 0.25, height: 0.75 };
            let solids = [TaggedSolid { solid: cone, class: egodrive_shared::Class::Cone }];
            let mut frame = ClassFrame::default();
            camera.render(&pose, &track, &solids, &mut frame, &mut Vec::new());
            frame
        })
        .collect()
}

#[test]
fn five_percent_of_pixels_flip_and_most_flips_sit_at_class_boundaries() {
    let config = SimConfig::default();
    let (mut flipped, mut near_boundary, mut total) = (0u64, 0u64, 0u64);
    let mut noisy = ClassFrame::default();
    for (i, clean) in clean_frames().iter().enumerate() {
        let mut rng = stream(42, Purpose::Noise, 0, i as u64);
        let stats = apply(clean, &mut noisy, config.noise_rate, config.noise_boundary_share, &mut rng);
        let distance = boundary_distance(clean, 3);
        let mut frame_flips = 0;
        for ((before, after), dist) in clean.classes.iter().zip(&noisy.classes).zip(&distance) {
            if before != after {
                frame_flips += 1;
                near_boundary += u64::from(*dist <= 2);
            }
        }
        assert_eq!(frame_flips, stats.flipped);
        flipped += frame_flips as u64;
        total += PIXELS as u64;
    }
    let rate = flipped as f64 / total as f64;
    let share = near_boundary as f64 / flipped as f64;
    println!("noise rate {rate:.4}, within 2 px of a boundary {share:.3}");
    assert!((rate - 0.05).abs() <= 0.005, "rate {rate}");
    assert!(share >= 0.70, "boundary share {share}");
}

#[test]
fn noise_repeats_for_the_same_seed_agent_and_step_and_changes_otherwise() {
    let frames = clean_frames();
    let clean = &frames[3];
    let run = |seed, agent, step| {
        let mut out = ClassFrame::default();
        apply(clean, &mut out, 0.05, 0.85, &mut stream(seed, Purpose::Noise, agent, step));
        out
    };
    assert_eq!(run(1, 0, 5), run(1, 0, 5));
    assert_ne!(run(1, 0, 5), run(1, 0, 6));
    assert_ne!(run(1, 0, 5), run(1, 1, 5));
    assert_ne!(run(1, 0, 5), run(2, 0, 5));
}

#[test]
fn zero_rate_leaves_the_frame_clean() {
    let frames = clean_frames();
    let mut out = ClassFrame::default();
    let stats = apply(&frames[0], &mut out, 0.0, 0.85, &mut stream(1, Purpose::Noise, 0, 0));
    assert_eq!((stats.flipped, &out), (0, &frames[0]));
}
