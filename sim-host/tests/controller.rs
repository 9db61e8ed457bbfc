//! The car controller accepts what the baseline plans and names each kind of violation.

use egodrive_runtime::SafetyCage;
use egodrive_runtime::trajectory::expand;
use egodrive_shared::{CameraModel, Command, EgoState, SafetyLimits, Trajectory, TrajectoryConfig};
use egodrive_sim::controller::{Controller, check};
use egodrive_sim::drivers::{Driver, answer};
use egodrive_sim::vehicle::VehicleState;
use egodrive_sim::{
    BaselineDriver, ControllerLimits, Pose, RejectReason, SimConfig, TrackingGains, VecEnv, VehicleParams,
};

/// A plain trajectory the controller accepts: straight on at a steady 10 m/s.
fn cruise() -> Trajectory {
    let speed = 10.0 / TrajectoryConfig::default().speed_range * 2.0 - 1.0;
    let mut action = [0.0f32; 12];
    for k in 0..6 {
        action[2 * k + 1] = speed;
    }
    expand(&action, 10.0, &TrajectoryConfig::default())
}

#[test]
fn the_controller_accepts_the_baselines_trajectories() {
    let mut env = VecEnv::new(SimConfig::default()).unwrap();
    env.reset(3);
    let mut driver = BaselineDriver::default();
    let (mut offered, mut accepted) = (0u32, 0u32);
    for _ in 0..400 {
        let commands = driver.commands(&env);
        for step in env.step(&commands).unwrap() {
            offered += 1;
            accepted += u32::from(step.controller.is_accepted());
        }
    }
    let share = accepted as f32 / offered as f32;
    println!("baseline acceptance {accepted}/{offered}");
    assert!(share >= 0.99, "accepted {accepted} of {offered}");
}

#[test]
fn each_violation_is_rejected_with_its_own_reason() {
    let limits = ControllerLimits::default();
    let good = cruise();
    assert_eq!(check(&good, 10.0, &limits), Ok(()));
    type Mutation = Box<dyn Fn(&mut Trajectory)>;
    let cases: Vec<(RejectReason, Mutation)> = vec![
        (RejectReason::NonFinite, Box::new(|t| t.points[7].y = f32::NAN)),
        (RejectReason::StartOffPose, Box::new(|t| t.points[0].y = 0.8)),
        (RejectReason::StartOffPose, Box::new(|t| t.points[0].heading = 0.3)),
        (RejectReason::StartSpeedMismatch, Box::new(|t| t.points[0].speed = 12.0)),
        (RejectReason::TimeNotIncreasing, Box::new(|t| t.points[5].time = t.points[4].time)),
        (RejectReason::ArcLengthDecreasing, Box::new(|t| t.points[6].arc_length = t.points[5].arc_length - 0.5)),
        (RejectReason::SpeedOutOfRange, Box::new(|t| t.points[10].speed = 41.0)),
        (RejectReason::SpeedOutOfRange, Box::new(|t| t.points[10].speed = -0.5)),
        (RejectReason::AccelOutOfRange, Box::new(|t| t.points[10].accel = 4.5)),
        (RejectReason::AccelOutOfRange, Box::new(|t| t.points[10].accel = -5.0)),
        (RejectReason::LateralAccelOutOfRange, Box::new(|t| t.points[10].curvature = 0.05)),
        (RejectReason::JerkOutOfRange, Box::new(|t| t.points[10].jerk = -4.5)),
        (
            RejectReason::CurvatureOutOfRange,
            Box::new(|t| {
                t.points[10].speed = 1.0;
                t.points[10].curvature = 0.25;
            }),
        ),
        (RejectReason::CurvatureRateOutOfRange, Box::new(|t| t.points[10].dkappa_ds = 0.03)),
    ];
    for (reason, mutate) in cases {
        let mut t = good;
        mutate(&mut t);
        assert_eq!(check(&t, 10.0, &limits), Err(reason));
    }
}

#[test]
fn a_rejection_is_counted_and_keeps_the_last_accepted_plan_running() {
    let limits = ControllerLimits::default();
    let params = VehicleParams::default();
    let gains = TrackingGains::default();
    let mut sut = Controller::new();
    let mut car = VehicleState::at(Pose::default(), 10.0);
    // With no plan the car brakes.
    let act = sut.actuate(&car, &params, &gains, 0.05);
    assert!(act.brake > 0.0 && act.throttle == 0.0);
    assert!(sut.offer(&cruise(), &car, &limits, 0).is_accepted());
    let plan = *sut.plan().unwrap();
    let mut bad = cruise();
    bad.points[3].jerk = 9.0;
    let verdict = sut.offer(&bad, &car, &limits, 0);
    assert_eq!(verdict, egodrive_sim::ControllerVerdict::Rejected(RejectReason::JerkOutOfRange));
    assert_eq!(sut.plan(), Some(&plan));
    assert_eq!(sut.rejections().get(RejectReason::JerkOutOfRange), 1);
    assert_eq!(sut.rejections().total(), 1);
    // The kept plan is still followed: the car holds its speed instead of braking.
    for _ in 0..20 {
        let act = sut.actuate(&car, &params, &gains, 0.05);
        car.step(&params, &act, 0.05);
    }
    assert!((car.speed - 10.0).abs() < 0.5 && car.pose.x > 9.0, "speed {} x {}", car.speed, car.pose.x);
}

#[test]
fn a_command_for_another_observation_is_rejected_as_such() {
    let mut env = VecEnv::new(SimConfig { agents: 2, ..SimConfig::default() }).unwrap();
    env.reset(1);
    let mut driver = BaselineDriver::default();
    let mut commands: Vec<Command> = (0..2).map(|i| driver.drive(&env, i)).collect();
    commands[1].header.sequence -= 1;
    let steps = env.step(&commands).unwrap();
    assert!(steps[0].controller.is_accepted());
    assert_eq!(steps[1].controller, egodrive_sim::ControllerVerdict::Rejected(RejectReason::WrongObservation));
    assert_eq!(steps[1].reward_terms.rejected, -SimConfig::default().reward.rejected);
    assert_eq!(env.agents()[1].controller.rejections().get(RejectReason::WrongObservation), 1);
    // `answer` fills the header from the observation.
    let cmd = answer(&env.observations()[0], cruise());
    assert_eq!(cmd.header.sequence, env.observations()[0].header.sequence);
}

/// The safety cage with its default limits tightened to fit inside the controller's `limits`.
fn cage_within(limits: &ControllerLimits) -> SafetyCage {
    SafetyCage {
        limits: limits.safety_limits_within(SafetyLimits::default()),
        camera: CameraModel::default(),
        trajectory: TrajectoryConfig::default(),
    }
}

/// A braking ramp replanned every decision from the delivered state — what the safety cage
/// sends when it must stop — is delivered by the car despite its actuator lag: the
/// controller feeds the plan's acceleration forward one lag ahead. (Fed forward at the
/// current time, every replanned ramp restarted from the lagging delivered deceleration and
/// the car lost under half the speed the ramp plans.)
#[test]
fn a_replanned_braking_ramp_is_delivered_through_the_actuator_lag() {
    let limits = ControllerLimits::default();
    let cage = cage_within(&limits);
    let (params, gains) = (VehicleParams::default(), TrackingGains::default());
    let mut sut = Controller::new();
    let v0 = 10.0;
    let mut car = VehicleState::at(Pose::default(), v0);
    // What one plan, followed without replanning, loses in 1.5 s.
    let first = cage.minimum_risk(&EgoState { speed: v0, ..EgoState::default() });
    let planned_loss = v0 - WorldPlanSpeed::at(&first, 1.5);
    for _ in 0..15 {
        let plan = cage.minimum_risk(&EgoState { speed: car.speed, accel: car.accel, ..EgoState::default() });
        assert!(sut.offer(&plan, &car, &limits, 0).is_accepted());
        for _ in 0..10 {
            let act = sut.actuate(&car, &params, &gains, 0.01);
            car.step(&params, &act, 0.01);
        }
    }
    let loss = v0 - car.speed;
    println!("lost {loss:.2} m/s of the {planned_loss:.2} m/s the ramp plans");
    assert!(loss >= 0.8 * planned_loss, "lost {loss:.2} m/s of the {planned_loss:.2} m/s the ramp plans");
}

/// Planned speed at a time, read off a trajectory's points (linear between them).
struct WorldPlanSpeed;

impl WorldPlanSpeed {
    fn at(t: &Trajectory, time: f32) -> f32 {
        let p = &t.points;
        let i = p.iter().rposition(|q| q.time <= time).unwrap_or(0).min(p.len() - 2);
        let u = ((time - p[i].time) / (p[i + 1].time - p[i].time)).clamp(0.0, 1.0);
        p[i].speed + u * (p[i + 1].speed - p[i].speed)
    }
}

/// A stop the cage plans afresh every decision — the plan a car gets while an obstacle stands
/// within its stop margin — holds the car, even when the speed loop's integral was wound up
/// before. (The feed-forward one lag ahead read the plan past its stop, acceleration 0, and
/// the wound-up integral drove the car through every replanned stop at walking pace: creeping
/// into the obstacle was every collision of the best clone in issue #4.)
#[test]
fn a_replanned_stop_holds_the_car_despite_a_wound_up_integral() {
    let limits = ControllerLimits::default();
    let cage = cage_within(&limits);
    let (params, gains) = (VehicleParams::default(), TrackingGains::default());
    // Up a 5 % grade the controller does not know of: the car trails the plan and the
    // integral winds up to make up the difference.
    let uphill = VehicleParams { rolling_resistance: params.rolling_resistance + 0.5, ..params };
    let mut sut = Controller::new();
    let mut car = VehicleState::at(Pose::default(), 10.0);
    for _ in 0..100 {
        assert!(sut.offer(&cruise(), &car, &limits, 0).is_accepted());
        for _ in 0..10 {
            let act = sut.actuate(&car, &params, &gains, 0.01);
            car.step(&uphill, &act, 0.01);
        }
        car.pose = Pose::default();
    }
    // On the flat, stops planned afresh from the measured state every decision. Where the
    // car slows to walking pace, it must come to rest within a few centimetres.
    let mut slow_at = None;
    for _ in 0..60 {
        let plan = cage.minimum_risk(&EgoState { speed: car.speed, accel: car.accel, ..EgoState::default() });
        assert!(sut.offer(&plan, &car, &limits, 0).is_accepted());
        for _ in 0..10 {
            let act = sut.actuate(&car, &params, &gains, 0.01);
            car.step(&params, &act, 0.01);
            if car.speed < 0.5 && slow_at.is_none() {
                slow_at = Some(car.pose.x);
            }
        }
    }
    let rolled = slow_at.map(|x| car.pose.x - x);
    println!("after 6 s of stops: {:.3} m/s, rolled {rolled:?} m from 0.5 m/s", car.speed);
    assert_eq!(car.speed, 0.0, "still rolling at {:.3} m/s after 6 s of stops", car.speed);
    assert!(rolled.is_some_and(|r| r < 0.2), "rolled {rolled:?} m on from 0.5 m/s");
}
