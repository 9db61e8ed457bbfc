//! How many pixels of the network's input each obstacle kind covers at each gap ahead, at
//! the paper's 84×84 and at the quick preset's 42×42 (centre-pixel downsampling, as the
//! trainer and the runtime do it), from the real camera without noise, labelling pixels by
//! their centre ray (1×1, the default) and by a 2×2 grid of sub-samples
//! (`sim.obstacle_supersampling = 2`). Under the training
//! limits (curvature rate ≤ 0.018 1/m² at any speed) moving 3.5 m sideways takes at least
//! 18 m of road and clearing a centred cone 13 m, so a policy must see an obstacle in its lane
//! at least that far ahead to drive round it.
//!
//! `cargo run --release -p egodrive-sim --example obstacle_visibility`

use egodrive_shared::CameraModel;
use egodrive_sim::camera::{Camera, ClassFrame, TaggedSolid};
use egodrive_sim::obstacle::ObstacleKind;
use egodrive_sim::track::Track;
use egodrive_sim::{TrackLayout, VehicleParams};

const GAPS: [f32; 7] = [10.0, 15.0, 20.0, 25.0, 30.0, 40.0, 50.0];

fn main() {
    let track = Track::new(TrackLayout::default());
    let pose = track.pose(60.0, 0.0);
    let front = VehicleParams::default().front_overhang;
    let cameras = [1u32, 2].map(|n| Camera::new(CameraModel::default()).with_supersampling(n));
    print!("{:<10} {:>6} {:>4}", "kind", "side", "ss");
    for g in GAPS {
        print!(" {:>5}", format!("{g:.0} m"));
    }
    println!();
    for kind in [ObstacleKind::Cone, ObstacleKind::Bicycle, ObstacleKind::Car, ObstacleKind::Barricade] {
        for (camera, d) in cameras.iter().flat_map(|c| [(c, 1usize), (c, 2)]) {
            let ss = camera.supersampling();
            print!("{:<10} {:>6} {:>4}", format!("{kind:?}"), format!("{}²", 84 / d), format!("{ss}×{ss}"));
            for gap in GAPS {
                let (hl, _, _) = kind.dimensions();
                let solid = kind.solid_at(egodrive_sim::Pose { x: pose.x + front + gap + hl, ..pose });
                let mut frame = ClassFrame::default();
                camera.render(
                    &pose,
                    &track,
                    &[TaggedSolid { solid, class: kind.class() }],
                    &mut frame,
                    &mut Vec::new(),
                );
                let side = 84 / d;
                let seen = (0..side * side)
                    .filter(|k| frame.at((k / side) * d + d / 2, (k % side) * d + d / 2).is_obstacle())
                    .count();
                print!(" {seen:>5}");
            }
            println!();
        }
    }
}
