//! The segmentation camera: a ray-cast pinhole ([`CameraModel`], shared with the runtime's
//! safety cage) onto the ground plane and the solids of the world.
//!
//! The camera is fixed on the car, so every pixel's ray and its ground point in the ego
//! frame are computed once ([`Camera::new`]). A frame then moves the ground points by the
//! car pose and classifies them on the track, and tests the rays of the few solids in
//! view (culled by range and field of view, bounded by their projected corners).
//! The camera only produces a buffer ([`ClassFrame`]); drawing is the viewer's business.

use egodrive_shared::dims::{IMAGE_HEIGHT, IMAGE_LEN, IMAGE_WIDTH};
use egodrive_shared::{CameraModel, Class, SegmentationImage};

use crate::geometry::Solid;
use crate::track::{Pose, Track};

/// Pixels of one frame.
pub const PIXELS: usize = IMAGE_HEIGHT * IMAGE_WIDTH;

/// Solids farther than this from the lens are not rendered, m.
pub const MAX_SOLID_RANGE: f32 = 200.0;

/// One frame of classes, row-major.
#[derive(Clone, PartialEq, Eq)]
pub struct ClassFrame {
    /// Class per pixel, index `row * IMAGE_WIDTH + col`.
    pub classes: [Class; PIXELS],
}

impl core::fmt::Debug for ClassFrame {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "ClassFrame({IMAGE_HEIGHT}x{IMAGE_WIDTH})")
    }
}

impl Default for ClassFrame {
    fn default() -> Self {
        Self { classes: [Class::Sky; PIXELS] }
    }
}

impl ClassFrame {
    /// The class at (`row`, `col`) (Sky outside the frame).
    pub fn at(&self, row: usize, col: usize) -> Class {
        if row < IMAGE_HEIGHT && col < IMAGE_WIDTH { self.classes[row * IMAGE_WIDTH + col] } else { Class::Sky }
    }

    /// Writes the palette colours into `image`.
    pub fn paint(&self, image: &mut SegmentationImage) {
        for (px, class) in image.pixels.chunks_exact_mut(3).zip(self.classes.iter()) {
            px.copy_from_slice(&class.color());
        }
        debug_assert_eq!(image.pixels.len(), IMAGE_LEN);
    }

    /// Pixels of `class`.
    pub fn count(&self, class: Class) -> usize {
        self.classes.iter().filter(|c| **c == class).count()
    }
}

/// The camera's fixed per-pixel geometry.
#[derive(Debug, Clone)]
pub struct Camera {
    model: CameraModel,
    /// Ray direction per pixel, ego frame.
    rays: Vec<[f32; 3]>,
    /// Distance along the ray to the ground (infinite above the horizon).
    ground_depth: Vec<f32>,
    /// Ground point per pixel (ego frame), and its lateral footprint in m.
    ground: Vec<(f32, f32, f32)>,
    /// First row whose pixels all see the ground.
    first_ground_row: usize,
    /// Extra rays per pixel for solids (an n×n grid inside each pixel, pixel-major;
    /// empty when solids are tested by the centre ray alone).
    sub_rays: Vec<[f32; 3]>,
    /// Rays per pixel in `sub_rays`.
    sub_per_pixel: usize,
    /// Sub-samples per pixel side (1: centre ray only).
    sub_side: u32,
}

impl Camera {
    /// Precomputes rays and ground points of `model`.
    pub fn new(model: CameraModel) -> Self {
        let mut rays = Vec::with_capacity(PIXELS);
        let mut ground_depth = Vec::with_capacity(PIXELS);
        let mut ground = Vec::with_capacity(PIXELS);
        for row in 0..IMAGE_HEIGHT {
            for col in 0..IMAGE_WIDTH {
                let d = model.pixel_ray(row, col);
                rays.push(d);
                match model.ground_at_pixel(row, col) {
                    Some((gx, gy)) => {
                        ground_depth.push(model.height / -d[2]);
                        // Lateral size of the pixel on the ground: the gap to the next column.
                        let next = if col + 1 < IMAGE_WIDTH { col + 1 } else { col - 1 };
                        let fp =
                            model.ground_at_pixel(row, next).map(|(nx, ny)| (nx - gx).hypot(ny - gy)).unwrap_or(0.0);
                        ground.push((gx, gy, fp));
                    }
                    None => {
                        ground_depth.push(f32::INFINITY);
                        ground.push((0.0, 0.0, 0.0));
                    }
                }
            }
        }
        let first_ground_row = (0..IMAGE_HEIGHT)
            .find(|r| (0..IMAGE_WIDTH).all(|c| ground_depth[r * IMAGE_WIDTH + c].is_finite()))
            .unwrap_or(IMAGE_HEIGHT);
        Self {
            model,
            rays,
            ground_depth,
            ground,
            first_ground_row,
            sub_rays: Vec::new(),
            sub_per_pixel: 0,
            sub_side: 1,
        }
    }

    /// The same camera, labelling a pixel with a solid when the solid covers any of an
    /// `n`×`n` grid of points inside it (or its centre), not only when it covers the centre.
    ///
    /// Why: with the centre ray alone, a cone 20 m ahead in the lane centre (0.9 px wide)
    /// falls between the two middle columns' centres and is not in the image at all; a
    /// segmentation camera that drops a small object it can resolve hides exactly what the
    /// policy must steer round. `n` ≤ 1 keeps the centre ray only.
    pub fn with_supersampling(mut self, n: u32) -> Self {
        let n = n as usize;
        self.sub_rays.clear();
        self.sub_per_pixel = if n > 1 { n * n } else { 0 };
        self.sub_side = n.max(1) as u32;
        if n > 1 {
            self.sub_rays.reserve(PIXELS * n * n);
            for row in 0..IMAGE_HEIGHT {
                for col in 0..IMAGE_WIDTH {
                    for sy in 0..n {
                        for sx in 0..n {
                            let at = |k: usize| (k as f32 + 0.5) / n as f32;
                            self.sub_rays.push(self.model.ray_through(row as f32 + at(sy), col as f32 + at(sx)));
                        }
                    }
                }
            }
        }
        self
    }

    /// Sub-samples per pixel side (1: centre ray only).
    pub fn supersampling(&self) -> u32 {
        self.sub_side
    }

    /// The camera model.
    pub fn model(&self) -> &CameraModel {
        &self.model
    }

    /// Renders the view from a car at `pose` (rear axle) on `track`, with `solids` (world
    /// frame; the car's own body must not be among them), into `out`. `depth` is scratch.
    pub fn render(
        &self,
        pose: &Pose,
        track: &Track,
        solids: &[TaggedSolid],
        out: &mut ClassFrame,
        depth: &mut Vec<f32>,
    ) {
        depth.clear();
        depth.extend_from_slice(&self.ground_depth);
        let (sn, cs) = pose.yaw.sin_cos();
        for i in 0..PIXELS {
            if i < self.first_ground_row * IMAGE_WIDTH && !self.ground_depth[i].is_finite() {
                out.classes[i] = Class::Sky;
                continue;
            }
            let (gx, gy, fp) = self.ground[i];
            let wx = pose.x + cs * gx - sn * gy;
            let wy = pose.y + sn * gx + cs * gy;
            out.classes[i] = track.surface(track.project(wx, wy), fp);
        }
        let origin = self.model.origin();
        let tan_half = (0.5 * self.model.hfov).tan();
        for tagged in solids {
            let local = tagged.solid.in_frame(pose);
            let (cx, cy) = local.centre();
            let r = local.bounding_radius();
            let ahead = cx - origin[0];
            if ahead + r <= 0.05 || ahead - r > MAX_SOLID_RANGE {
                continue;
            }
            if cy.abs() - r > (ahead + r) * tan_half * 1.05 {
                continue;
            }
            let (r0, r1, c0, c1) = self.pixel_bounds(&local);
            for row in r0..r1 {
                for col in c0..c1 {
                    let i = row * IMAGE_WIDTH + col;
                    let centre = local.ray_hit(origin, self.rays[i]);
                    let sub = self.sub_rays.get(i * self.sub_per_pixel..(i + 1) * self.sub_per_pixel).unwrap_or(&[]);
                    // The nearest hit among the centre and the sub-sample rays.
                    let hit = sub.iter().filter_map(|d| local.ray_hit(origin, *d)).chain(centre).min_by(f32::total_cmp);
                    if let Some(t) = hit
                        && t < depth[i]
                    {
                        depth[i] = t;
                        out.classes[i] = tagged.class;
                    }
                }
            }
        }
    }

    /// Rows and columns (half-open) that can see `local` (ego frame).
    fn pixel_bounds(&self, local: &Solid) -> (usize, usize, usize, usize) {
        let h = local.height();
        let mut rows = (f32::INFINITY, f32::NEG_INFINITY);
        let mut cols = (f32::INFINITY, f32::NEG_INFINITY);
        for (x, y) in local.corners() {
            for z in [0.0, h] {
                match self.model.project(x, y, z) {
                    Some(p) => {
                        rows = (rows.0.min(p.row), rows.1.max(p.row));
                        cols = (cols.0.min(p.col), cols.1.max(p.col));
                    }
                    // A corner behind the lens: the solid may cover any part of the frame.
                    None => return (0, IMAGE_HEIGHT, 0, IMAGE_WIDTH),
                }
            }
        }
        let clamp = |v: f32, n: usize| v.clamp(0.0, n as f32) as usize;
        (
            clamp(rows.0.floor() - 1.0, IMAGE_HEIGHT),
            clamp(rows.1.ceil() + 1.0, IMAGE_HEIGHT),
            clamp(cols.0.floor() - 1.0, IMAGE_WIDTH),
            clamp(cols.1.ceil() + 1.0, IMAGE_WIDTH),
        )
    }
}

/// A solid with the class it renders as.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaggedSolid {
    /// Its shape in the world.
    pub solid: Solid,
    /// Its camera class.
    pub class: Class,
}
