//! The physics stage: substeps of every live car and obstacle, with contact detection.

use crate::reward::MotionPeaks;
use crate::track::Frenet;

use super::World;

/// What the physics stage saw of one agent during a decision step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MotionReport {
    /// Peaks of the executed motion.
    pub peaks: MotionPeaks,
    /// It touched an obstacle or another car.
    pub collided: bool,
    /// Its body centre left the pavement.
    pub off_road: bool,
    /// Track coordinates of the body centre at the start of the step.
    pub start: Frenet,
}

/// Runs the physics substeps of one decision step. Cars that collide or leave the road stop
/// moving for the rest of the step. Obstacles hit are returned in `hit`.
pub fn advance(world: &mut World, reports: &mut [MotionReport], hit: &mut Vec<usize>) {
    let dt = world.config.physics_dt();
    for (agent, report) in world.agents.iter().zip(reports.iter_mut()) {
        *report = MotionReport { start: agent.frenet, ..MotionReport::default() };
    }
    for _ in 0..world.config.substeps() {
        let params = world.config.vehicle;
        let gains = world.config.tracking;
        for (agent, report) in world.agents.iter_mut().zip(reports.iter()) {
            if report.collided || report.off_road {
                continue;
            }
            let act = agent.controller.actuate(&agent.vehicle, &params, &gains, dt);
            agent.vehicle.step(&params, &act, dt);
            let (cx, cy) = agent.vehicle.body_centre(&params);
            agent.frenet = world.track.project(cx, cy);
        }
        move_obstacles(world, dt);
        detect_contacts(world, reports, hit);
        for (agent, report) in world.agents.iter().zip(reports.iter_mut()) {
            let v = &agent.vehicle;
            report.peaks.observe(v.accel, v.lateral_accel, v.jerk);
        }
    }
}

/// Moves the movable obstacles along their lanes; one yields (stops) while something is
/// close ahead in its lane.
fn move_obstacles(world: &mut World, dt: f32) {
    let track = world.track;
    let lane_half = 0.5 * track.layout().lane_width;
    for i in 0..world.obstacles.len() {
        let ob = world.obstacles[i];
        if !ob.active || !ob.kind.is_movable() || ob.speed <= 0.0 {
            continue;
        }
        let (half_len, _, _) = ob.kind.dimensions();
        // Centre-to-centre distance it keeps: its half length, a car's half body, 4 m, and
        // its braking distance at 3 m/s².
        let gap = half_len + 2.5 + 4.0 + ob.current_speed * ob.current_speed / 6.0;
        let blocked_by_obstacle = world.obstacles.iter().enumerate().any(|(j, other)| {
            let ahead = track.delta_s(ob.at.s, other.at.s);
            j != i && other.active && ahead > 0.0 && ahead < gap && (other.at.d - ob.at.d).abs() < lane_half + 0.5
        });
        let blocked_by_car = world.agents.iter().any(|a| {
            let ahead = track.delta_s(ob.at.s, a.frenet.s);
            ahead > -1.0 && ahead < gap && (a.frenet.d - ob.at.d).abs() < lane_half + 0.8
        });
        let target = if blocked_by_obstacle || blocked_by_car { 0.0 } else { ob.speed };
        // Movable obstacles brake at up to 3 m/s² and pull away at up to 1 m/s².
        let speed = ob.current_speed + (target - ob.current_speed).clamp(-3.0 * dt, 1.0 * dt);
        if let Some(o) = world.obstacles.get_mut(i) {
            o.current_speed = speed;
            o.at.s = track.wrap(o.at.s + speed * dt);
        }
    }
}

/// Marks collisions (with obstacles and between cars) and off-road cars.
fn detect_contacts(world: &World, reports: &mut [MotionReport], hit: &mut Vec<usize>) {
    let params = &world.config.vehicle;
    let road_half = world.track.road_half_width();
    let bodies: Vec<_> = world.agents.iter().map(|a| a.vehicle.body(params)).collect();
    for (i, agent) in world.agents.iter().enumerate() {
        let Some(body) = bodies.get(i) else { continue };
        if reports[i].collided || reports[i].off_road {
            continue;
        }
        for (k, ob) in world.obstacles.iter().enumerate() {
            if ob.active && body.overlaps(&ob.solid(&world.track)) {
                log::debug!(
                    "agent {i} hit a {:?} (moving at {:.1} m/s) {:.1} m ahead, {:.1} m to the side, at {:.1} m/s",
                    ob.kind,
                    ob.current_speed,
                    world.track.delta_s(agent.frenet.s, ob.at.s),
                    ob.at.d - agent.frenet.d,
                    agent.vehicle.speed
                );
                reports[i].collided = true;
                if !hit.contains(&k) {
                    hit.push(k);
                }
            }
        }
        for (j, other) in bodies.iter().enumerate() {
            if j != i && body.overlaps(other) {
                if let Some(o) = world.agents.get(j) {
                    log::debug!(
                        "agent {i} hit agent {j} {:.1} m ahead, {:.1} m to the side, at {:.1} vs {:.1} m/s",
                        world.track.delta_s(agent.frenet.s, o.frenet.s),
                        o.frenet.d - agent.frenet.d,
                        agent.vehicle.speed,
                        o.vehicle.speed
                    );
                }
                reports[i].collided = true;
            }
        }
        if agent.frenet.d.abs() > road_half {
            reports[i].off_road = true;
        }
    }
}
