//! Speed profiles over the horizon: the policy's monotone cubic, and jerk-limited braking.
//!
//! Time runs from 0 (the observation) to the horizon. A profile gives distance, speed,
//! acceleration and jerk at any time, analytically, so the trajectory's arc length is the
//! exact integral of its speed.

use egodrive_shared::dims::KNOTS;

/// Distance, speed, acceleration and jerk at one time.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Kinematics {
    /// Distance travelled since t = 0, m.
    pub s: f32,
    /// Speed, m/s.
    pub v: f32,
    /// Acceleration, m/s².
    pub a: f32,
    /// Jerk, m/s³.
    pub j: f32,
}

/// Knot count of the speed curve: the ego speed at t = 0 plus the policy's knots.
pub const SPEED_KNOTS: usize = KNOTS + 1;

/// A monotone piecewise cubic (Fritsch–Carlson PCHIP) through equally spaced speed knots:
/// on every interval it stays between the two knot speeds, so it never overshoots.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MonotoneSpeed {
    dt: f32,
    v: [f32; SPEED_KNOTS],
    d: [f32; SPEED_KNOTS],
    s: [f32; SPEED_KNOTS],
}

fn same_sign(a: f32, b: f32) -> bool {
    (a > 0.0 && b > 0.0) || (a < 0.0 && b < 0.0)
}

impl MonotoneSpeed {
    /// The profile through `v[k]` at time `k·dt` (`dt` > 0).
    pub fn new(dt: f32, v: [f32; SPEED_KNOTS]) -> Self {
        let mut delta = [0.0f32; KNOTS];
        for (k, dk) in delta.iter_mut().enumerate() {
            *dk = (v[k + 1] - v[k]) / dt;
        }
        let mut d = [0.0f32; SPEED_KNOTS];
        for k in 1..KNOTS {
            let (a, b) = (delta[k - 1], delta[k]);
            // Equal spacing: the weighted harmonic mean of Fritsch–Carlson reduces to this.
            d[k] = if same_sign(a, b) { 2.0 / (1.0 / a + 1.0 / b) } else { 0.0 };
        }
        d[0] = end_slope(delta[0], delta[1]);
        d[KNOTS] = end_slope(delta[KNOTS - 1], delta[KNOTS - 2]);
        let mut s = [0.0f32; SPEED_KNOTS];
        for k in 0..KNOTS {
            let seg = Segment::new(dt, v[k], v[k + 1], d[k], d[k + 1]);
            s[k + 1] = s[k] + seg.distance(dt);
        }
        Self { dt, v, d, s }
    }

    /// Distance travelled by knot `k`'s time.
    pub fn distance_at_knot(&self, k: usize) -> f32 {
        self.s.get(k).copied().unwrap_or(0.0)
    }

    /// The knot speeds.
    pub fn knots(&self) -> &[f32; SPEED_KNOTS] {
        &self.v
    }

    /// Kinematics at time `t`; before 0 and after the last knot it holds the end speed.
    pub fn eval(&self, t: f32) -> Kinematics {
        let end = KNOTS as f32 * self.dt;
        if !(t > 0.0) {
            return Kinematics { s: 0.0, v: self.v[0], a: self.d[0], j: 0.0 };
        }
        if t >= end {
            let v = self.v[KNOTS];
            return Kinematics { s: self.s[KNOTS] + v * (t - end), v, a: 0.0, j: 0.0 };
        }
        let k = ((t / self.dt) as usize).min(KNOTS - 1);
        let tau = t - k as f32 * self.dt;
        let (Some(v0), Some(v1), Some(d0), Some(d1), Some(s0)) =
            (self.v.get(k), self.v.get(k + 1), self.d.get(k), self.d.get(k + 1), self.s.get(k))
        else {
            return Kinematics::default();
        };
        let seg = Segment::new(self.dt, *v0, *v1, *d0, *d1);
        let (v, a, j) = seg.eval(tau);
        Kinematics { s: s0 + seg.distance(tau), v, a, j }
    }
}

/// Shape-preserving one-sided slope at an end of the data (SciPy's PCHIP rule).
fn end_slope(d0: f32, d1: f32) -> f32 {
    let d = 0.5 * (3.0 * d0 - d1);
    if !same_sign(d, d0) {
        0.0
    } else if !same_sign(d0, d1) && libm::fabsf(d) > libm::fabsf(3.0 * d0) {
        3.0 * d0
    } else {
        d
    }
}

/// One cubic interval v(τ) = a + bτ + cτ² + eτ³.
struct Segment {
    a: f32,
    b: f32,
    c: f32,
    e: f32,
}

impl Segment {
    fn new(h: f32, v0: f32, v1: f32, d0: f32, d1: f32) -> Self {
        let delta = (v1 - v0) / h;
        Self { a: v0, b: d0, c: (3.0 * delta - 2.0 * d0 - d1) / h, e: (d0 + d1 - 2.0 * delta) / (h * h) }
    }

    fn eval(&self, t: f32) -> (f32, f32, f32) {
        let v = self.a + t * (self.b + t * (self.c + t * self.e));
        let acc = self.b + t * (2.0 * self.c + t * 3.0 * self.e);
        let jerk = 2.0 * self.c + 6.0 * self.e * t;
        (v, acc, jerk)
    }

    fn distance(&self, t: f32) -> f32 {
        t * (self.a + t * (self.b * 0.5 + t * (self.c / 3.0 + t * self.e * 0.25)))
    }
}

/// Braking from `v0` to a stop: from the current acceleration, deceleration ramps up at a
/// constant jerk, then holds until standstill.
///
/// Starting from the measured acceleration (not from 0) matters: a cage that re-plans every
/// decision would otherwise restart the ramp each time and never reach full braking.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BrakingProfile {
    v0: f32,
    a0: f32,
    decel: f32,
    jerk: f32,
}

impl BrakingProfile {
    /// Braking at `decel` (> 0, m/s²) reached from acceleration `a0` with ramp `jerk`
    /// (> 0, m/s³). `a0` is limited to [−decel, 0]: braking never speeds up.
    pub fn new(v0: f32, a0: f32, decel: f32, jerk: f32) -> Self {
        let decel = decel.max(1e-3);
        let a0 = if a0.is_finite() { a0.max(-decel).min(0.0) } else { 0.0 };
        Self { v0: v0.max(0.0), a0, decel, jerk: jerk.max(1e-3) }
    }

    /// The gentlest deceleration in (0, `max_decel`] that stops within `distance`, and
    /// whether it does; if even `max_decel` is not enough, `max_decel` and `false`.
    pub fn to_stop_within(v0: f32, a0: f32, distance: f32, max_decel: f32, jerk: f32) -> (Self, bool) {
        let hardest = Self::new(v0, a0, max_decel, jerk);
        if hardest.stopping_distance() > distance {
            return (hardest, false);
        }
        let (mut lo, mut hi) = (1e-3f32, max_decel);
        // Stopping distance falls monotonically with deceleration: bisect, bounded.
        for _ in 0..24 {
            let mid = 0.5 * (lo + hi);
            if Self::new(v0, a0, mid, jerk).stopping_distance() > distance {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        (Self::new(v0, a0, hi, jerk), true)
    }

    /// Distance until standstill, m.
    pub fn stopping_distance(&self) -> f32 {
        self.eval(f32::INFINITY).s
    }

    /// Kinematics at time `t`.
    pub fn eval(&self, t: f32) -> Kinematics {
        let (v0, a0, a, j) = (self.v0, self.a0, self.decel, self.jerk);
        let t = t.max(0.0);
        let ramp = (a0 + a) / j;
        let ramp_at = |t: f32| Kinematics {
            s: v0 * t + 0.5 * a0 * t * t - j * t * t * t / 6.0,
            v: v0 + a0 * t - 0.5 * j * t * t,
            a: a0 - j * t,
            j: -j,
        };
        // Standstill during the ramp: the positive root of v0 + a0·t − j·t²/2 = 0.
        let ramp_stop = (a0 + libm::sqrtf(a0 * a0 + 2.0 * j * v0)) / j;
        if ramp_stop <= ramp {
            if t < ramp_stop {
                return ramp_at(t);
            }
            let end = ramp_at(ramp_stop);
            return Kinematics { s: end.s, v: 0.0, a: 0.0, j: 0.0 };
        }
        if t < ramp {
            return ramp_at(t);
        }
        let k1 = ramp_at(ramp);
        let (v1, s1) = (k1.v, k1.s);
        let stop = ramp + v1 / a;
        if t < stop {
            let u = t - ramp;
            return Kinematics { s: s1 + v1 * u - 0.5 * a * u * u, v: v1 - a * u, a: -a, j: 0.0 };
        }
        Kinematics { s: s1 + v1 * v1 / (2.0 * a), v: 0.0, a: 0.0, j: 0.0 }
    }
}

/// A speed profile the trajectory is sampled with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SpeedProfile {
    /// The policy's knot speeds.
    Monotone(MonotoneSpeed),
    /// A stop imposed by the safety cage.
    Braking(BrakingProfile),
}

impl SpeedProfile {
    /// Kinematics at time `t`.
    pub fn eval(&self, t: f32) -> Kinematics {
        match self {
            SpeedProfile::Monotone(m) => m.eval(t),
            SpeedProfile::Braking(b) => b.eval(t),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Numerically integrated speed matches the analytic distance.
    fn check_consistent(eval: impl Fn(f32) -> Kinematics, horizon: f32) {
        let n = 3000;
        let h = horizon / n as f32;
        let mut s = 0.0f32;
        for i in 0..n {
            let (a, b) = (eval(i as f32 * h), eval((i + 1) as f32 * h));
            s += 0.5 * (a.v + b.v) * h;
            // v' = a, except across the one jump of a (the end of the profile, or standstill).
            if (a.a - b.a).abs() < 0.1 {
                assert!((b.v - a.v - 0.5 * (a.a + b.a) * h).abs() < 1e-4, "v' ≠ a at t = {}", i as f32 * h);
            }
        }
        let end = eval(horizon).s;
        assert!((s - end).abs() < 1e-2 * end.max(1.0), "∫v = {s}, s = {end}");
    }

    #[test]
    fn monotone_profile_passes_through_its_knots_and_integrates() {
        let v = [10.0, 12.0, 15.0, 15.0, 8.0, 0.0, 3.0];
        let m = MonotoneSpeed::new(0.5, v);
        for (k, vk) in v.iter().enumerate() {
            assert!((m.eval(k as f32 * 0.5).v - vk).abs() < 1e-5);
        }
        check_consistent(|t| m.eval(t), 3.0);
    }

    #[test]
    fn braking_profile_stops_where_it_says_and_integrates() {
        for (v0, a0) in [(20.0, 0.0), (20.0, 1.5), (10.0, -2.0), (0.5, 0.0), (0.0, 0.0)] {
            let b = BrakingProfile::new(v0, a0, 4.0, 10.0);
            check_consistent(|t| b.eval(t), 8.0);
            assert_eq!(b.eval(100.0).v, 0.0);
            // A jerk-limited stop needs more room than an instant one, less than coasting.
            let d = b.stopping_distance();
            assert!(d >= v0 * v0 / 8.0 - 1e-3 && d <= v0 * 8.0 + 1e-3, "v0 {v0}: d {d}");
        }
    }

    #[test]
    fn stop_within_finds_the_gentlest_sufficient_deceleration() {
        let (b, ok) = BrakingProfile::to_stop_within(15.0, 0.0, 40.0, 6.0, 10.0);
        assert!(ok && b.stopping_distance() <= 40.0 && b.stopping_distance() > 39.0);
        let (b, ok) = BrakingProfile::to_stop_within(15.0, 0.0, 5.0, 6.0, 10.0);
        assert!(!ok && b.stopping_distance() > 5.0);
    }
}
