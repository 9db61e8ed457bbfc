//! Properties of the trajectory expansion (proptest): no cusps or loops, point 0 at the
//! ego pose, circles recovered, straight lines straight, speeds never overshoot.

use egodrive_runtime::spline::SplinePath;
use egodrive_runtime::trajectory::{Knots, Plan, expand};
use egodrive_shared::TrajectoryConfig;
use egodrive_shared::dims::KNOTS;
use proptest::prelude::*;

fn action_strategy(min_speed: f32) -> impl Strategy<Value = [f32; 12]> {
    let pair = (-1.0f32..=1.0, min_speed..=1.0f32);
    prop::array::uniform6(pair).prop_map(|k| {
        let mut a = [0.0; 12];
        for (i, (lat, spd)) in k.iter().enumerate() {
            a[2 * i] = *lat;
            a[2 * i + 1] = *spd;
        }
        a
    })
}

/// Segments (a, b) and (c, d) cross properly.
fn crosses(a: (f32, f32), b: (f32, f32), c: (f32, f32), d: (f32, f32)) -> bool {
    let orient = |p: (f32, f32), q: (f32, f32), r: (f32, f32)| (q.0 - p.0) * (r.1 - p.1) - (q.1 - p.1) * (r.0 - p.0);
    let (o1, o2, o3, o4) = (orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b));
    o1 * o2 < 0.0 && o3 * o4 < 0.0
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, max_global_rejects: 100_000, ..ProptestConfig::default() })]

    /// With every knot speed above zero and every knot ahead of the car (within ±45° of
    /// the heading: |lateral| ≤ distance along), the curve moves forward everywhere (no
    /// cusp), its dense polyline never crosses itself (no loop), and arc length grows with
    /// time. A knot beside or behind the car (e.g. 8.7 m to the side, 0.7 m ahead, found by
    /// this test) can make the spline loop; the cage's heading and curvature limits refuse
    /// such plans.
    #[test]
    fn no_cusp_and_no_loop(action in action_strategy(-0.8), v0 in 0.5f32..20.0) {
        let cfg = TrajectoryConfig::default();
        let knots = Knots::from_action(&action, &cfg);
        let mut v = [v0; KNOTS + 1];
        v[1..].copy_from_slice(&knots.speed);
        let speed = egodrive_runtime::speed::MonotoneSpeed::new(cfg.knot_dt, v);
        prop_assume!((0..KNOTS).all(|k| knots.lateral[k].abs() <= speed.distance_at_knot(k + 1)));
        let plan = Plan::from_knots(&knots, v0, &egodrive_runtime::KnotFrame::Ego, &cfg);
        let egodrive_runtime::spline::Path::Spline(path) = plan.path else { panic!("spline expected") };
        prop_assert_eq!(path.segment_count(), KNOTS);
        let mut poly = vec![];
        for i in 0..path.segment_count() {
            for q in 0..=32 {
                let u = q as f32 / 32.0;
                let speed = path.parameter_speed(i, u).unwrap();
                prop_assert!(speed > 1e-4, "cusp: |dP/du| = {speed} at segment {i}, u = {u}");
                let p = path.point_at_parameter(i, u).unwrap();
                if q < 32 { poly.push((p.x, p.y)); }
            }
        }
        for i in 0..poly.len() - 1 {
            for j in i + 2..poly.len() - 1 {
                prop_assert!(!crosses(poly[i], poly[i + 1], poly[j], poly[j + 1]), "loop between {i} and {j}");
            }
        }
        let traj = plan.sample();
        for w in traj.points.windows(2) {
            prop_assert!(w[1].arc_length > w[0].arc_length);
            prop_assert!(w[1].time > w[0].time);
        }
    }

    /// Point 0 is the ego pose: origin of the ego frame, at the ego speed, at time 0.
    #[test]
    fn point_zero_is_the_ego_pose(action in action_strategy(-1.0), v0 in 0.0f32..30.0) {
        let traj = expand(&action, v0, &TrajectoryConfig::default());
        let p = traj.points[0];
        prop_assert_eq!((p.x, p.y, p.arc_length, p.time), (0.0, 0.0, 0.0, 0.0));
        prop_assert!(p.heading.abs() < 1e-6, "heading {}", p.heading);
        prop_assert!((p.speed - v0).abs() < 1e-6);
        prop_assert!(traj.points.iter().all(|p| p.is_finite()));
    }

    /// Knots on a circle of radius R, at most 0.1 rad apart (a 100 m turn at 20 m/s puts
    /// them 10 m apart): the spline's curvature is within 1% of 1/R on every segment but
    /// the last, whose end tangent is free.
    #[test]
    fn circle_curvature_within_one_percent(radius in 15.0f32..1000.0, dtheta in 0.02f32..0.1, left in any::<bool>()) {
        // Below 0.02 rad between knots, or with knots centimetres apart, the curvature comes
        // from millimetre offsets and f32 rounding alone costs ~1 % (found: 0.005 rad at
        // R = 121 m, and 8 cm spacing at R = 15 m); relative error is then the wrong yardstick.
        prop_assume!(radius * dtheta >= 0.5);
        let sign = if left { 1.0 } else { -1.0 };
        let knots: [[f32; 2]; KNOTS] = core::array::from_fn(|k| {
            let th = (k + 1) as f32 * dtheta;
            [radius * th.sin(), sign * radius * (1.0 - th.cos())]
        });
        let path = SplinePath::through(&knots);
        for i in 0..path.segment_count() - 1 {
            for q in 0..=8 {
                let p = path.point_at_parameter(i, q as f32 / 8.0).unwrap();
                let err = (p.curvature * sign * radius - 1.0).abs();
                prop_assert!(err < 0.01, "κ·R = {} at segment {i}, u = {}", p.curvature * radius, q as f32 / 8.0);
            }
        }
    }

    /// Collinear knots (a straight line at any angle through the ego pose... which starts
    /// straight ahead) give zero curvature.
    #[test]
    fn collinear_knots_are_straight(action in action_strategy(-0.9), v0 in 0.0f32..20.0) {
        let mut a = action;
        for k in 0..KNOTS { a[2 * k] = 0.0; }
        let traj = expand(&a, v0, &TrajectoryConfig::default());
        for p in &traj.points {
            prop_assert!(p.curvature.abs() < 1e-6 && p.y.abs() < 1e-5 && p.heading.abs() < 1e-6, "{p:?}");
        }
    }

    /// The speed profile never leaves the range of the two knots around it.
    #[test]
    fn speed_never_overshoots_the_knots(action in action_strategy(-1.0), v0 in 0.0f32..25.0) {
        let cfg = TrajectoryConfig::default();
        let knots = Knots::from_action(&action, &cfg);
        let traj = Plan::from_knots(&knots, v0, &egodrive_runtime::KnotFrame::Ego, &cfg).sample();
        let v: Vec<f32> = std::iter::once(v0).chain(knots.speed).collect();
        for p in &traj.points {
            let k = ((p.time / cfg.knot_dt) as usize).min(KNOTS - 1);
            let (lo, hi) = (v[k].min(v[k + 1]), v[k].max(v[k + 1]));
            prop_assert!(p.speed >= lo - 1e-4 && p.speed <= hi + 1e-4, "v({}) = {} outside [{lo}, {hi}]", p.time, p.speed);
        }
    }
}

/// Coincident knots (a stop) neither produce NaN nor move backwards.
#[test]
fn standing_still_is_finite() {
    let mut a = [0.0f32; 12];
    for k in 0..KNOTS {
        a[2 * k] = 0.5;
        a[2 * k + 1] = -1.0;
    }
    let traj = expand(&a, 0.0, &TrajectoryConfig::default());
    assert!(traj.points.iter().all(|p| p.is_finite() && p.speed == 0.0 && p.arc_length == 0.0));
}
