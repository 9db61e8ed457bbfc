//! Solids of the world (boxes and upright cylinders standing on the ground), their overlap
//! tests for collisions and their ray intersections for the camera.

use crate::track::Pose;

/// A solid standing on the ground (z from 0 to `height`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Solid {
    /// An oriented box.
    Box {
        /// Centre of the footprint and heading of the long axis.
        centre: Pose,
        /// Half the length along the heading, m.
        half_length: f32,
        /// Half the width across the heading, m.
        half_width: f32,
        /// Height, m.
        height: f32,
    },
    /// An upright cylinder.
    Cylinder {
        /// Centre x, m.
        x: f32,
        /// Centre y, m.
        y: f32,
        /// Radius, m.
        radius: f32,
        /// Height, m.
        height: f32,
    },
}

impl Solid {
    /// Centre of the footprint.
    pub fn centre(&self) -> (f32, f32) {
        match *self {
            Solid::Box { centre, .. } => (centre.x, centre.y),
            Solid::Cylinder { x, y, .. } => (x, y),
        }
    }

    /// Radius of a circle around the footprint.
    pub fn bounding_radius(&self) -> f32 {
        match *self {
            Solid::Box { half_length, half_width, .. } => half_length.hypot(half_width),
            Solid::Cylinder { radius, .. } => radius,
        }
    }

    /// Height, m.
    pub fn height(&self) -> f32 {
        match *self {
            Solid::Box { height, .. } | Solid::Cylinder { height, .. } => height,
        }
    }

    /// This solid expressed in `frame`'s coordinates (forward, left).
    pub fn in_frame(&self, frame: &Pose) -> Solid {
        match *self {
            Solid::Box { centre, half_length, half_width, height } => {
                let (x, y) = frame.to_local(centre.x, centre.y);
                Solid::Box { centre: Pose { x, y, yaw: centre.yaw - frame.yaw }, half_length, half_width, height }
            }
            Solid::Cylinder { x, y, radius, height } => {
                let (x, y) = frame.to_local(x, y);
                Solid::Cylinder { x, y, radius, height }
            }
        }
    }

    /// The footprint's corners (a box's four; a cylinder's bounding square's four).
    pub fn corners(&self) -> [(f32, f32); 4] {
        let (centre, hl, hw) = match *self {
            Solid::Box { centre, half_length, half_width, .. } => (centre, half_length, half_width),
            Solid::Cylinder { x, y, radius, .. } => (Pose { x, y, yaw: 0.0 }, radius, radius),
        };
        [(hl, hw), (hl, -hw), (-hl, -hw), (-hl, hw)].map(|(fx, fy)| centre.to_world(fx, fy))
    }

    /// Whether the footprints of `self` and `other` overlap.
    pub fn overlaps(&self, other: &Solid) -> bool {
        let (ax, ay) = self.centre();
        let (bx, by) = other.centre();
        let reach = self.bounding_radius() + other.bounding_radius();
        if (ax - bx) * (ax - bx) + (ay - by) * (ay - by) > reach * reach {
            return false;
        }
        match (self, other) {
            (Solid::Cylinder { radius: ra, .. }, Solid::Cylinder { radius: rb, .. }) => {
                (ax - bx).hypot(ay - by) <= ra + rb
            }
            (b @ Solid::Box { .. }, Solid::Cylinder { x, y, radius, .. })
            | (Solid::Cylinder { x, y, radius, .. }, b @ Solid::Box { .. }) => box_circle(b, *x, *y, *radius),
            (a @ Solid::Box { .. }, b @ Solid::Box { .. }) => box_box(a, b),
        }
    }

    /// Distance along the ray from `origin` in unit direction `dir` (same frame as the
    /// solid, z up) to the first point of the solid, if the ray hits it.
    pub fn ray_hit(&self, origin: [f32; 3], dir: [f32; 3]) -> Option<f32> {
        match *self {
            Solid::Box { centre, half_length, half_width, height } => {
                let (ox, oy) = centre.to_local(origin[0], origin[1]);
                let (s, c) = centre.yaw.sin_cos();
                let dx = c * dir[0] + s * dir[1];
                let dy = -s * dir[0] + c * dir[1];
                let mut lo = 0.0f32;
                let mut hi = f32::INFINITY;
                for (o, d, min, max) in [
                    (ox, dx, -half_length, half_length),
                    (oy, dy, -half_width, half_width),
                    (origin[2], dir[2], 0.0, height),
                ] {
                    if d.abs() < 1e-9 {
                        if o < min || o > max {
                            return None;
                        }
                        continue;
                    }
                    let (t0, t1) = ((min - o) / d, (max - o) / d);
                    let (t0, t1) = if t0 < t1 { (t0, t1) } else { (t1, t0) };
                    lo = lo.max(t0);
                    hi = hi.min(t1);
                    if lo > hi {
                        return None;
                    }
                }
                Some(lo)
            }
            Solid::Cylinder { x, y, radius, height } => {
                let (px, py) = (origin[0] - x, origin[1] - y);
                let a = dir[0] * dir[0] + dir[1] * dir[1];
                let mut best = f32::INFINITY;
                if a > 1e-12 {
                    let b = px * dir[0] + py * dir[1];
                    let c = px * px + py * py - radius * radius;
                    let disc = b * b - a * c;
                    if disc >= 0.0 {
                        let t = (-b - disc.sqrt()) / a;
                        let z = origin[2] + t * dir[2];
                        if t >= 0.0 && (0.0..=height).contains(&z) {
                            best = t;
                        }
                    }
                }
                if dir[2] < -1e-9 && origin[2] > height {
                    let t = (height - origin[2]) / dir[2];
                    let (hx, hy) = (px + t * dir[0], py + t * dir[1]);
                    if hx * hx + hy * hy <= radius * radius {
                        best = best.min(t);
                    }
                }
                best.is_finite().then_some(best)
            }
        }
    }
}

fn box_circle(b: &Solid, x: f32, y: f32, radius: f32) -> bool {
    let Solid::Box { centre, half_length, half_width, .. } = *b else { return false };
    let (lx, ly) = centre.to_local(x, y);
    let (cx, cy) = (lx.clamp(-half_length, half_length), ly.clamp(-half_width, half_width));
    (lx - cx).hypot(ly - cy) <= radius
}

/// Separating-axis test of two oriented rectangles.
fn box_box(a: &Solid, b: &Solid) -> bool {
    let (ca, cb) = (a.corners(), b.corners());
    let axes = |s: &Solid| match *s {
        Solid::Box { centre, .. } => {
            let (sn, cs) = centre.yaw.sin_cos();
            [(cs, sn), (-sn, cs)]
        }
        Solid::Cylinder { .. } => [(1.0, 0.0), (0.0, 1.0)],
    };
    for (ux, uy) in axes(a).into_iter().chain(axes(b)) {
        let span = |cs: &[(f32, f32); 4]| {
            cs.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), (x, y)| {
                let p = x * ux + y * uy;
                (lo.min(p), hi.max(p))
            })
        };
        let ((alo, ahi), (blo, bhi)) = (span(&ca), span(&cb));
        if ahi < blo || bhi < alo {
            return false;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_box(x: f32, y: f32, yaw: f32) -> Solid {
        Solid::Box { centre: Pose { x, y, yaw }, half_length: 1.0, half_width: 0.5, height: 1.0 }
    }

    #[test]
    fn boxes_overlap_only_when_their_rectangles_do() {
        assert!(unit_box(0.0, 0.0, 0.0).overlaps(&unit_box(1.9, 0.0, 0.0)));
        assert!(!unit_box(0.0, 0.0, 0.0).overlaps(&unit_box(2.1, 0.0, 0.0)));
        assert!(!unit_box(0.0, 0.0, 0.0).overlaps(&unit_box(0.0, 1.05, 0.0)));
        // Rotated 90°, its long axis now reaches across.
        assert!(unit_box(0.0, 0.0, 0.0).overlaps(&unit_box(0.0, 1.4, core::f32::consts::FRAC_PI_2)));
        let cone = Solid::Cylinder { x: 1.2, y: 0.0, radius: 0.25, height: 0.7 };
        assert!(unit_box(0.0, 0.0, 0.0).overlaps(&cone));
        assert!(!unit_box(0.0, 0.0, 0.0).overlaps(&Solid::Cylinder { x: 1.3, y: 0.0, radius: 0.25, height: 0.7 }));
    }

    #[test]
    fn rays_hit_the_near_face_and_miss_beside_and_above() {
        let b = unit_box(10.0, 0.0, 0.0);
        let t = b.ray_hit([0.0, 0.0, 0.5], [1.0, 0.0, 0.0]).unwrap();
        assert!((t - 9.0).abs() < 1e-5);
        assert_eq!(b.ray_hit([0.0, 2.0, 0.5], [1.0, 0.0, 0.0]), None);
        assert_eq!(b.ray_hit([0.0, 0.0, 1.5], [1.0, 0.0, 0.0]), None);
        let cone = Solid::Cylinder { x: 5.0, y: 0.0, radius: 0.5, height: 1.0 };
        assert!((cone.ray_hit([0.0, 0.0, 0.5], [1.0, 0.0, 0.0]).unwrap() - 4.5).abs() < 1e-5);
        // Looking down onto the top cap.
        let down = [0.0, 0.0, -1.0];
        assert!((cone.ray_hit([5.0, 0.0, 3.0], down).unwrap() - 2.0).abs() < 1e-5);
    }
}
