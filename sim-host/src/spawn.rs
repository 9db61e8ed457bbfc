//! Spawning: agent start poses and obstacle placement ahead of their owners.
//!
//! Each agent's spawner keeps the configured obstacles somewhere between `spawn_ahead_min`
//! and `spawn_ahead_max` ahead of it, at random lanes, no two obstacles closer than
//! `min_spacing` along the track (so two lanes are always free at any station when spawned),
//! and never close in front of any agent. Once its owner has passed an obstacle by
//! `pass_distance` (or hit it), it is placed ahead again.

use crate::config::ObstacleConfig;
use crate::obstacle::{Obstacle, ObstacleKind};
use crate::rng::SplitMix;
use crate::track::{Frenet, Track};

/// Tries per placement before an obstacle waits off-track for the next step.
const PLACEMENT_TRIES: u32 = 24;

/// The obstacle kinds one agent's spawner keeps, in a fixed order.
pub fn obstacle_kinds(config: &ObstacleConfig) -> Vec<ObstacleKind> {
    let mut kinds = Vec::with_capacity(config.per_agent());
    for (kind, n) in [
        (ObstacleKind::Cone, config.cones),
        (ObstacleKind::Barricade, config.barricades),
        (ObstacleKind::Car, config.cars),
        (ObstacleKind::Bicycle, config.bicycles),
    ] {
        kinds.extend((0..n).map(|_| kind));
    }
    kinds
}

/// Where obstacle `index` goes next: ahead of `owner_s`, clear of `others` (obstacle stations)
/// and of every agent in `agents_s`. `None` when no try found room.
pub fn place(
    track: &Track,
    config: &ObstacleConfig,
    kind: ObstacleKind,
    owner_s: f32,
    others: &[f32],
    agents_s: &[f32],
    rng: &mut SplitMix,
) -> Option<(usize, Frenet, f32)> {
    for _ in 0..PLACEMENT_TRIES {
        let s = track.wrap(owner_s + rng.range(config.spawn_ahead_min, config.spawn_ahead_max));
        let lane = rng.below(track.lanes() as u32) as usize;
        let speed = match kind {
            ObstacleKind::Car => rng.range(config.car_speed_min, config.car_speed_max),
            ObstacleKind::Bicycle => rng.range(config.bicycle_speed_min, config.bicycle_speed_max),
            ObstacleKind::Cone | ObstacleKind::Barricade => 0.0,
        };
        let spaced = others.iter().all(|o| track.delta_s(*o, s).abs() >= config.min_spacing);
        // Not right in front of (or on) any agent.
        let clear = agents_s.iter().all(|a| {
            let ahead = track.delta_s(*a, s);
            !(-config.pass_distance..config.spawn_ahead_min).contains(&ahead)
        });
        if spaced && clear {
            return Some((lane, Frenet { s, d: track.lane_offset(lane) }, speed));
        }
    }
    None
}

/// Moves obstacle `index` of `obstacles` to a new place (or off-track if none is free).
pub fn respawn(
    track: &Track,
    config: &ObstacleConfig,
    obstacles: &mut [Obstacle],
    index: usize,
    owner_s: f32,
    agents_s: &[f32],
    rng: &mut SplitMix,
) {
    let others: Vec<f32> =
        obstacles.iter().enumerate().filter(|(i, o)| *i != index && o.active).map(|(_, o)| o.at.s).collect();
    let Some(ob) = obstacles.get_mut(index) else { return };
    match place(track, config, ob.kind, owner_s, &others, agents_s, rng) {
        Some((lane, at, speed)) => {
            ob.lane = lane;
            ob.at = at;
            ob.speed = speed;
            ob.current_speed = speed;
            ob.active = true;
        }
        None => ob.active = false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::TrackLayout;

    #[test]
    fn placements_keep_their_spacing_and_stay_ahead_of_the_owner() {
        let track = Track::new(TrackLayout::default());
        let config = ObstacleConfig::default();
        let mut rng = SplitMix::new(11);
        let mut placed: Vec<f32> = Vec::new();
        for _ in 0..5 {
            let (lane, at, _) = place(&track, &config, ObstacleKind::Cone, 100.0, &placed, &[100.0], &mut rng)
                .expect("room on an empty track");
            assert!(lane < 3 && at.d == track.lane_offset(lane));
            let ahead = track.delta_s(100.0, at.s);
            assert!((config.spawn_ahead_min..config.spawn_ahead_max).contains(&ahead), "{ahead}");
            assert!(placed.iter().all(|o| track.delta_s(*o, at.s).abs() >= config.min_spacing));
            placed.push(at.s);
        }
    }
}
