//! Path geometry: a centripetal Catmull-Rom spline (α = 0.5) through the ego pose and the
//! knots, or a circular arc for the minimum-risk manoeuvre.
//!
//! The spline is a chain of cubic Hermite segments whose tangents follow the non-uniform
//! (Barry–Goldman) Catmull-Rom rule with centripetal knot spacing Δτ = |ΔP|^½, which rules
//! out cusps and self-intersections within a segment. The first tangent is clamped to the
//! ego heading so the path leaves the car the way it points. Heading, curvature and dκ/ds
//! come analytically from the segment polynomials; arc length from Gauss–Legendre
//! quadrature, tabulated so a point at a given arc length is found in bounded time.

use egodrive_shared::dims::KNOTS;
use nalgebra::Vector2;

type V2 = Vector2<f32>;

/// Most points a spline passes through: the ego pose plus every knot.
pub const MAX_PATH_POINTS: usize = KNOTS + 1;
/// Arc-length table intervals per segment.
const SUBDIV: usize = 8;
const TABLE_LEN: usize = KNOTS * SUBDIV + 1;
/// Knots closer than this to their predecessor are merged (m).
pub const MIN_KNOT_SPACING: f32 = 1e-3;

/// Geometry at one point of a path.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PathPoint {
    /// Forward position, m.
    pub x: f32,
    /// Left position, m.
    pub y: f32,
    /// Heading, rad.
    pub heading: f32,
    /// Signed curvature, 1/m.
    pub curvature: f32,
    /// dκ/ds, 1/m².
    pub dkappa_ds: f32,
}

/// P(u) = c0 + c1·u + c2·u² + c3·u³ for u ∈ [0, 1].
#[derive(Debug, Clone, Copy, PartialEq)]
struct Cubic {
    c: [V2; 4],
}

impl Cubic {
    fn hermite(p0: V2, p1: V2, t0: V2, t1: V2) -> Self {
        Self { c: [p0, t0, p1 * 3.0 - p0 * 3.0 - t0 * 2.0 - t1, p0 * 2.0 - p1 * 2.0 + t0 + t1] }
    }
    fn pos(&self, u: f32) -> V2 {
        self.c[0] + (self.c[1] + (self.c[2] + self.c[3] * u) * u) * u
    }
    fn d1(&self, u: f32) -> V2 {
        self.c[1] + (self.c[2] * 2.0 + self.c[3] * (3.0 * u)) * u
    }
    fn d2(&self, u: f32) -> V2 {
        self.c[2] * 2.0 + self.c[3] * (6.0 * u)
    }
    fn d3(&self) -> V2 {
        self.c[3] * 6.0
    }
    /// Arc length over [a, b] by 3-point Gauss–Legendre.
    fn length(&self, a: f32, b: f32) -> f32 {
        const X: f32 = 0.774_596_7; // √(3/5)
        let (m, r) = (0.5 * (a + b), 0.5 * (b - a));
        let f = |u: f32| self.d1(u).norm();
        r * (5.0 / 9.0 * f(m - r * X) + 8.0 / 9.0 * f(m) + 5.0 / 9.0 * f(m + r * X))
    }
    fn point(&self, u: f32) -> PathPoint {
        let (p, d1, d2, d3) = (self.pos(u), self.d1(u), self.d2(u), self.d3());
        let dd = d1.norm_squared();
        if !(dd > 1e-12) {
            return PathPoint { x: p.x, y: p.y, heading: 0.0, curvature: 0.0, dkappa_ds: 0.0 };
        }
        let n = d1.x * d2.y - d1.y * d2.x;
        let dn = d1.x * d3.y - d1.y * d3.x;
        let ddd = 2.0 * d1.dot(&d2);
        let speed = libm::sqrtf(dd);
        PathPoint {
            x: p.x,
            y: p.y,
            heading: libm::atan2f(d1.y, d1.x),
            curvature: n / (dd * speed),
            dkappa_ds: (dn * dd - 1.5 * n * ddd) / (dd * dd * dd),
        }
    }
}

/// A centripetal Catmull-Rom path starting at the ego pose, heading along +x.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SplinePath {
    segments: [Cubic; KNOTS],
    count: usize,
    table: [f32; TABLE_LEN],
    end: PathPoint,
}

impl SplinePath {
    /// The path from the origin through `knots` (ego frame, m). Knots within
    /// [`MIN_KNOT_SPACING`] of the previous point are merged; with none left the path is the
    /// straight line ahead.
    pub fn through(knots: &[[f32; 2]; KNOTS]) -> Self {
        let mut pts = [V2::zeros(); MAX_PATH_POINTS];
        let mut n = 1;
        for k in knots {
            let p = V2::new(k[0], k[1]);
            let (Some(prev), true) = (pts.get(n - 1), p.x.is_finite() && p.y.is_finite()) else { continue };
            if (p - prev).norm() > MIN_KNOT_SPACING
                && let Some(slot) = pts.get_mut(n)
            {
                *slot = p;
                n += 1;
            }
        }
        let zero = Cubic { c: [V2::zeros(); 4] };
        let mut path = Self { segments: [zero; KNOTS], count: 0, table: [0.0; TABLE_LEN], end: PathPoint::default() };
        if n < 2 {
            return path;
        }
        // Centripetal parameters and Catmull-Rom tangents dP/dτ.
        let mut tau = [0.0f32; MAX_PATH_POINTS];
        for i in 1..n.min(MAX_PATH_POINTS) {
            tau[i] = tau[i - 1] + libm::sqrtf((pts[i] - pts[i - 1]).norm());
        }
        let mut m = [V2::zeros(); MAX_PATH_POINTS];
        for i in 1..(n - 1).min(MAX_PATH_POINTS - 1) {
            let (a, b, c) = (pts[i - 1], pts[i], pts[i + 1]);
            let (ta, tb, tc) = (tau[i - 1], tau[i], tau[i + 1]);
            m[i] = (b - a) / (tb - ta) - (c - a) / (tc - ta) + (c - b) / (tc - tb);
        }
        // Clamped start: along the ego heading with the first chord's parameter speed.
        m[0] = V2::new((pts[1] - pts[0]).norm() / (tau[1] - tau[0]), 0.0);
        let last = (n - 1).min(MAX_PATH_POINTS - 1);
        m[last] = (pts[last] - pts[last - 1]) / (tau[last] - tau[last - 1]);
        for i in 0..last.min(KNOTS) {
            let h = tau[i + 1] - tau[i];
            path.segments[i] = Cubic::hermite(pts[i], pts[i + 1], m[i] * h, m[i + 1] * h);
        }
        path.count = last.min(KNOTS);
        let mut acc = 0.0f32;
        let mut j = 0usize;
        for seg in path.segments.iter().take(path.count) {
            for q in 0..SUBDIV {
                let (a, b) = (q as f32 / SUBDIV as f32, (q + 1) as f32 / SUBDIV as f32);
                acc += seg.length(a, b);
                j += 1;
                if let Some(e) = path.table.get_mut(j) {
                    *e = acc;
                }
            }
        }
        if let Some(seg) = path.segments.get(path.count.wrapping_sub(1)) {
            path.end = seg.point(1.0);
        }
        path
    }

    /// Total arc length, m.
    pub fn length(&self) -> f32 {
        self.table.get(self.count * SUBDIV).copied().unwrap_or(0.0)
    }

    /// Number of cubic segments (0 for the straight fallback).
    pub fn segment_count(&self) -> usize {
        self.count
    }

    /// The point at parameter `u` ∈ [0, 1] of segment `i`.
    pub fn point_at_parameter(&self, i: usize, u: f32) -> Option<PathPoint> {
        self.segments.get(i).filter(|_| i < self.count).map(|s| s.point(u))
    }

    /// |dP/du| at parameter `u` of segment `i` (the curve's forward speed).
    pub fn parameter_speed(&self, i: usize, u: f32) -> Option<f32> {
        self.segments.get(i).filter(|_| i < self.count).map(|s| s.d1(u).norm())
    }

    /// The point at arc length `s` from the ego pose; beyond the end the path continues
    /// straight along the final heading.
    pub fn at(&self, s: f32) -> PathPoint {
        let total = self.length();
        if self.count == 0 || !(s < total) {
            let over = if s.is_finite() { (s - total).max(0.0) } else { 0.0 };
            let e = self.end;
            return PathPoint {
                x: e.x + over * libm::cosf(e.heading),
                y: e.y + over * libm::sinf(e.heading),
                heading: e.heading,
                curvature: 0.0,
                dkappa_ds: 0.0,
            };
        }
        let s = s.max(0.0);
        let mut j = 0usize;
        while j + 1 < self.count * SUBDIV && self.table.get(j + 1).is_some_and(|&next| next <= s) {
            j += 1;
        }
        let (seg_index, q) = (j / SUBDIV, j % SUBDIV);
        let Some(seg) = self.segments.get(seg_index) else { return self.end };
        let lo = q as f32 / SUBDIV as f32;
        let hi = (q + 1) as f32 / SUBDIV as f32;
        let (s_lo, s_hi) = (self.table.get(j).copied().unwrap_or(0.0), self.table.get(j + 1).copied().unwrap_or(total));
        let span = s_hi - s_lo;
        let mut u = if span > 0.0 { lo + (hi - lo) * (s - s_lo) / span } else { lo };
        // Newton on S(u) = s within the interval, a fixed number of steps.
        for _ in 0..3 {
            let err = s_lo + seg.length(lo, u) - s;
            let speed = seg.d1(u).norm();
            if !(speed > 1e-9) {
                break;
            }
            u = (u - err / speed).max(lo).min(hi);
        }
        seg.point(u)
    }
}

/// The geometry a trajectory follows.
// Unboxed on purpose: the runtime has no heap, and a plan lives on the stack for one step.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Path {
    /// The policy's spline.
    Spline(SplinePath),
    /// A circular arc of constant curvature from the ego pose (straight when 0).
    Arc {
        /// Signed curvature, 1/m.
        curvature: f32,
    },
}

impl Path {
    /// The point at arc length `s`.
    pub fn at(&self, s: f32) -> PathPoint {
        match self {
            Path::Spline(p) => p.at(s),
            Path::Arc { curvature } => arc_point(*curvature, s),
        }
    }
}

fn arc_point(k: f32, s: f32) -> PathPoint {
    let phi = k * s;
    let (x, y) =
        if libm::fabsf(phi) < 1e-4 { (s, 0.5 * k * s * s) } else { (libm::sinf(phi) / k, (1.0 - libm::cosf(phi)) / k) };
    PathPoint { x, y, heading: phi, curvature: k, dkappa_ds: 0.0 }
}
