//! Obstacles: static cones and barricades, movable cars and bicycles, placed in lanes.

use egodrive_shared::Class;

use crate::geometry::Solid;
use crate::track::{Frenet, Pose, Track};

/// What an obstacle is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ObstacleKind {
    /// A traffic cone (static cylinder).
    Cone,
    /// A barricade across most of a lane (static box).
    Barricade,
    /// A car driving slowly in its lane (movable box).
    Car,
    /// A bicycle with rider riding slowly in its lane (movable box).
    Bicycle,
}

impl ObstacleKind {
    /// The camera class it renders as.
    pub fn class(self) -> Class {
        match self {
            ObstacleKind::Cone => Class::Cone,
            ObstacleKind::Barricade => Class::Barricade,
            ObstacleKind::Car => Class::Car,
            ObstacleKind::Bicycle => Class::Bicycle,
        }
    }

    /// Whether it moves along its lane.
    pub fn is_movable(self) -> bool {
        matches!(self, ObstacleKind::Car | ObstacleKind::Bicycle)
    }

    /// Footprint and height: (half length along the lane, half width, height), m; a cone is
    /// a cylinder of radius `half width`.
    pub fn dimensions(self) -> (f32, f32, f32) {
        match self {
            ObstacleKind::Cone => (0.25, 0.25, 0.75),
            ObstacleKind::Barricade => (0.3, 1.2, 1.0),
            ObstacleKind::Car => (2.25, 0.9, 1.5),
            ObstacleKind::Bicycle => (0.9, 0.35, 1.7),
        }
    }

    /// Its solid standing at `pose` (centre and heading): a cylinder for a cone, else a box.
    pub fn solid_at(self, pose: Pose) -> Solid {
        let (hl, hw, h) = self.dimensions();
        match self {
            ObstacleKind::Cone => Solid::Cylinder { x: pose.x, y: pose.y, radius: hw, height: h },
            _ => Solid::Box { centre: pose, half_length: hl, half_width: hw, height: h },
        }
    }
}

/// One obstacle on the track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obstacle {
    /// What it is.
    pub kind: ObstacleKind,
    /// The agent whose spawner placed it (it respawns once that agent has passed it).
    pub owner: u32,
    /// Its lane.
    pub lane: usize,
    /// Its footprint centre in track coordinates.
    pub at: Frenet,
    /// Its speed along the lane, m/s (0 for static kinds).
    pub speed: f32,
    /// Its current speed after yielding to what is ahead, m/s.
    pub current_speed: f32,
    /// Whether it is on the track (an obstacle with no free spawn place waits off-track).
    pub active: bool,
}

impl Obstacle {
    /// Its pose in the world.
    pub fn pose(&self, track: &Track) -> Pose {
        track.pose(self.at.s, self.at.d)
    }

    /// Its solid in the world.
    pub fn solid(&self, track: &Track) -> Solid {
        self.kind.solid_at(self.pose(track))
    }
}
