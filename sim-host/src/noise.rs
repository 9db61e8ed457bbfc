//! Perception noise: about `rate` of the pixels mislabelled, mostly at class boundaries and
//! chiefly at the road edge, reproducible per (seed, agent, frame).
//!
//! A *boundary pixel* has a 4-neighbour of another class. Boundary pixels between drivable
//! and non-drivable classes (the road edge) weigh [`ROAD_EDGE_WEIGHT`], other boundary pixels
//! weigh one. A share `boundary_share` of the expected flips is spread over boundary pixels in
//! proportion to their weight (each flipped to the class of a differing neighbour: the
//! boundary jitters); the rest goes uniformly to interior pixels, each flipped to another
//! class drawn uniformly. Flip probabilities are capped at [`MAX_FLIP`]; what a cap cuts
//! from the boundary share moves to the interior, so the expected rate is `rate` whatever
//! the frame shows.

use egodrive_shared::Class;
use egodrive_shared::dims::{IMAGE_HEIGHT, IMAGE_WIDTH};
use egodrive_shared::palette::CLASS_COUNT;

use crate::camera::{ClassFrame, PIXELS};
use crate::rng::SplitMix;

/// Weight of a road-edge boundary pixel relative to other boundary pixels.
pub const ROAD_EDGE_WEIGHT: f32 = 3.0;

/// Highest flip probability of one pixel.
pub const MAX_FLIP: f32 = 0.9;

/// What one application of the noise did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct NoiseStats {
    /// Pixels whose class changed.
    pub flipped: u32,
    /// Of those, pixels on a class boundary.
    pub boundary_flipped: u32,
}

/// The four neighbours' classes (the pixel's own class where a neighbour is off-frame).
fn neighbours(frame: &ClassFrame, i: usize) -> [Class; 4] {
    let (row, col) = (i / IMAGE_WIDTH, i % IMAGE_WIDTH);
    let own = frame.classes[i];
    [
        if row > 0 { frame.classes[i - IMAGE_WIDTH] } else { own },
        if row + 1 < IMAGE_HEIGHT { frame.classes[i + IMAGE_WIDTH] } else { own },
        if col > 0 { frame.classes[i - 1] } else { own },
        if col + 1 < IMAGE_WIDTH { frame.classes[i + 1] } else { own },
    ]
}

/// Mislabels pixels of `clean` into `out` (see the module doc) with draws from `rng`.
pub fn apply(
    clean: &ClassFrame,
    out: &mut ClassFrame,
    rate: f32,
    boundary_share: f32,
    rng: &mut SplitMix,
) -> NoiseStats {
    out.classes = clean.classes;
    // Boundary weights: 0 = interior.
    let mut weight = [0.0f32; PIXELS];
    let mut total_weight = 0.0f32;
    let mut interior = 0usize;
    for (i, w) in weight.iter_mut().enumerate() {
        let own = clean.classes[i];
        let ns = neighbours(clean, i);
        let mut edge = false;
        let mut any = false;
        for n in ns {
            if n != own {
                any = true;
                edge |= n.is_drivable() != own.is_drivable();
            }
        }
        *w = match (any, edge) {
            (false, _) => 0.0,
            (true, true) => ROAD_EDGE_WEIGHT,
            (true, false) => 1.0,
        };
        total_weight += *w;
        interior += usize::from(!any);
    }
    let expected = rate * PIXELS as f32;
    let scale = if total_weight > 0.0 { boundary_share * expected / total_weight } else { 0.0 };
    let boundary_expected: f32 = weight.iter().map(|w| (w * scale).min(MAX_FLIP)).sum();
    let interior_p =
        if interior > 0 { ((expected - boundary_expected) / interior as f32).clamp(0.0, MAX_FLIP) } else { 0.0 };

    let mut stats = NoiseStats::default();
    for (i, &w) in weight.iter().enumerate() {
        let p = if w > 0.0 { (w * scale).min(MAX_FLIP) } else { interior_p };
        let u = rng.unit();
        if !(u < p) {
            continue;
        }
        let own = clean.classes[i];
        let new = if w > 0.0 {
            let ns = neighbours(clean, i);
            let differing = ns.iter().filter(|n| **n != own).count() as u32;
            let pick = rng.below(differing.max(1));
            ns.into_iter().filter(|n| *n != own).nth(pick as usize).unwrap_or(own)
        } else {
            // Any other class, uniformly.
            let k = rng.below(CLASS_COUNT as u32 - 1) as u8;
            let k = if k >= own as u8 { k + 1 } else { k };
            Class::from_index(k).unwrap_or(own)
        };
        if new != own {
            out.classes[i] = new;
            stats.flipped += 1;
            stats.boundary_flipped += u32::from(w > 0.0);
        }
    }
    stats
}

/// Chebyshev distance (px, capped at `cap`) from each pixel to the nearest boundary pixel of
/// `frame`: for checking where noise lands.
pub fn boundary_distance(frame: &ClassFrame, cap: u8) -> Vec<u8> {
    let mut dist = vec![cap; PIXELS];
    for (i, d) in dist.iter_mut().enumerate() {
        let own = frame.classes[i];
        if neighbours(frame, i).iter().any(|n| *n != own) {
            *d = 0;
        }
    }
    // Repeated 8-neighbour relaxation; `cap` passes suffice.
    for _ in 0..cap {
        let prev = dist.clone();
        for i in 0..PIXELS {
            let (row, col) = ((i / IMAGE_WIDTH) as isize, (i % IMAGE_WIDTH) as isize);
            let mut best = prev[i];
            for dr in -1..=1isize {
                for dc in -1..=1isize {
                    let (r, c) = (row + dr, col + dc);
                    if r >= 0 && c >= 0 && (r as usize) < IMAGE_HEIGHT && (c as usize) < IMAGE_WIDTH {
                        best = best.min(prev[r as usize * IMAGE_WIDTH + c as usize].saturating_add(1));
                    }
                }
            }
            dist[i] = best;
        }
    }
    dist
}
