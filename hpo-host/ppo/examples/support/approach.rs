//! What the lap-target examples (`approaches`, `self_imitation`) call an approach of an
//! obstacle, written once so that their counts mean the same thing.

use egodrive_sim::World;

/// Ahead of the car along the track, m: where an approach begins.
pub const AHEAD: f32 = 30.0;
/// Lateral distance between the car's and the obstacle's track offsets, m: "in the path".
pub const IN_PATH: f32 = 1.8;

/// The obstacle agent `i` is approaching, if any: its index and distance ahead.
pub fn in_path(world: &World, i: usize) -> Option<(usize, f32)> {
    let me = world.agents().get(i)?;
    world.obstacles().iter().enumerate().filter(|(_, o)| o.active).find_map(|(k, o)| {
        let x = world.track().delta_s(me.frenet.s, o.at.s);
        ((0.0..AHEAD).contains(&x) && (o.at.d - me.frenet.d).abs() < IN_PATH).then_some((k, x))
    })
}
