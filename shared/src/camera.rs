//! The camera model both the simulator (to render) and the safety cage (to map pixels to
//! the ground) use, so the two can never disagree.

use crate::dims::{IMAGE_HEIGHT, IMAGE_WIDTH};

/// A pinhole camera on the ego vehicle, looking forward and pitched down.
///
/// Pixel (row, col) covers [row, row+1) × [col, col+1); the optical axis passes through the
/// image centre (42, 42). Square pixels, so the vertical field of view follows the horizontal.
/// `#[repr(C)]`: the C interface (`runtime-c`) takes it as it is.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
#[repr(C)]
pub struct CameraModel {
    /// Horizontal field of view, rad. Default 90° (π/2).
    pub hfov: f32,
    /// Mounting height of the lens above ground, m. Default 1.5.
    pub height: f32,
    /// Downward pitch of the optical axis, rad. Default 0.14 (≈8°).
    pub pitch: f32,
    /// Forward offset of the lens from the ego reference point, m. Default 1.0.
    pub forward_offset: f32,
}

impl Default for CameraModel {
    fn default() -> Self {
        Self { hfov: core::f32::consts::FRAC_PI_2, height: 1.5, pitch: 0.14, forward_offset: 1.0 }
    }
}

/// A pixel position, continuous (the pixel index is the floor).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelPoint {
    /// Row, 0 at the top.
    pub row: f32,
    /// Column, 0 at the left.
    pub col: f32,
}

impl PixelPoint {
    /// The pixel containing this point, if inside the frame.
    pub fn index(self) -> Option<(usize, usize)> {
        if self.row >= 0.0 && self.col >= 0.0 && self.row < IMAGE_HEIGHT as f32 && self.col < IMAGE_WIDTH as f32 {
            Some((self.row as usize, self.col as usize))
        } else {
            None
        }
    }
}

impl CameraModel {
    /// Focal length in pixels.
    pub fn focal_px(&self) -> f32 {
        (IMAGE_WIDTH as f32 * 0.5) / libm::tanf(self.hfov * 0.5)
    }

    /// Where a point (`x` forward, `y` left, `z` up, ego frame, m) appears, if in front of
    /// the lens. The result may lie outside the frame.
    pub fn project(&self, x: f32, y: f32, z: f32) -> Option<PixelPoint> {
        let (sp, cp) = (libm::sinf(self.pitch), libm::cosf(self.pitch));
        let dx = x - self.forward_offset;
        let dz = z - self.height;
        // Camera axes in the ego frame: forward (cp, 0, -sp), up (sp, 0, cp), right (0, -1, 0).
        let depth = dx * cp - dz * sp;
        if !(depth > 1e-3) {
            return None;
        }
        let up = dx * sp + dz * cp;
        let right = -y;
        let f = self.focal_px();
        Some(PixelPoint {
            row: IMAGE_HEIGHT as f32 * 0.5 - f * up / depth,
            col: IMAGE_WIDTH as f32 * 0.5 + f * right / depth,
        })
    }

    /// Where a ground point (z = 0) appears.
    pub fn project_ground(&self, x: f32, y: f32) -> Option<PixelPoint> {
        self.project(x, y, 0.0)
    }

    /// Unit direction (ego frame) of the ray through the centre of pixel (`row`, `col`).
    pub fn pixel_ray(&self, row: usize, col: usize) -> [f32; 3] {
        self.ray_through(row as f32 + 0.5, col as f32 + 0.5)
    }

    /// Unit direction (ego frame) of the ray through image point (`row`, `col`), continuous
    /// (pixel (r, c) covers [r, r+1) × [c, c+1)).
    pub fn ray_through(&self, row: f32, col: f32) -> [f32; 3] {
        let f = self.focal_px();
        let u = (col - IMAGE_WIDTH as f32 * 0.5) / f; // right
        let v = (IMAGE_HEIGHT as f32 * 0.5 - row) / f; // up
        let (sp, cp) = (libm::sinf(self.pitch), libm::cosf(self.pitch));
        // forward + v·up + u·right, in the ego frame.
        let d = [cp + v * sp, -u, -sp + v * cp];
        let n = libm::sqrtf(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        [d[0] / n, d[1] / n, d[2] / n]
    }

    /// Lens position in the ego frame.
    pub fn origin(&self) -> [f32; 3] {
        [self.forward_offset, 0.0, self.height]
    }

    /// The ground point seen at the centre of pixel (`row`, `col`), if the ray hits the ground.
    pub fn ground_at_pixel(&self, row: usize, col: usize) -> Option<(f32, f32)> {
        let d = self.pixel_ray(row, col);
        if !(d[2] < -1e-6) {
            return None;
        }
        let t = self.height / -d[2];
        Some((self.forward_offset + t * d[0], t * d[1]))
    }

    /// Row of the horizon (continuous).
    pub fn horizon_row(&self) -> f32 {
        IMAGE_HEIGHT as f32 * 0.5 - self.focal_px() * libm::tanf(self.pitch)
    }
}
