//! The closed loop controller → board → motors, with faults injected.

use actuation::*;
use safety::{Action, Channel, Params};

fn class(name: &str) -> Params {
    Params::parse(include_str!("../../../vehicles/classes.toml")).expect("valid")[name].clone()
}

const GOAL: Goal = Goal {
    distance_m: 40.0,
    altitude_m: 30.0,
    speed_mps: 8.0,
};

/// A quadrotor run with one fault injected at `at_s`.
fn quad_with(at_s: f64, fault: Fault, secs: f64) -> Run {
    quad(&[FaultAt { at_s, fault }], secs)
}

fn quad(faults: &[FaultAt], secs: f64) -> Run {
    simulate(
        "uav-t",
        Kind::Quadrotor,
        &class("quadrotor"),
        GOAL,
        faults,
        secs,
        7,
    )
}

#[test]
fn a_healthy_quadrotor_reaches_its_goal_untouched() {
    let run = quad(&[], 30.0);
    assert_eq!(run.outcome, Outcome::Reached, "{:?}", run.samples.last());
    // It starts from cut and ramps up: only the slew limiter may have acted, at the start.
    assert!(
        run.interventions
            .iter()
            .all(|e| e.channel == Channel::ThrustClamp && e.t_us < 1_000_000),
        "{:?}",
        run.interventions
    );
    let last = run.samples.last().expect("samples");
    assert!((last.altitude_m - 30.0).abs() < 3.0, "{last:?}");
}

#[test]
fn a_quadrotor_ordered_to_flip_never_exceeds_the_tilt_limit_uncut() {
    let p = class("quadrotor");
    let run = quad_with(5.0, Fault::Flip, 15.0);
    assert_eq!(
        run.tilt_breaches, 0,
        "tilt ≥ {}° always meets a cut",
        p.tilt_cut_deg
    );
    assert!(
        run.interventions
            .iter()
            .any(|e| e.channel == Channel::Attitude),
        "the attitude channel acted"
    );
    assert!(run
        .samples
        .iter()
        .any(|s| s.action == Action::Cut || s.action == Action::Clamp));
}

#[test]
fn a_quadrotor_losing_the_guard_tone_lands() {
    let p = class("quadrotor");
    let run = quad_with(5.0, Fault::ToneLoss, 5.0 + p.land_s as f64 + 30.0);
    assert_eq!(run.outcome, Outcome::Landed);
    let last = run.samples.last().expect("samples");
    assert!(last.altitude_m < 0.5, "on the ground: {last:?}");
    let descent: Vec<f64> = run
        .samples
        .iter()
        .filter(|s| s.t_s > 6.0)
        .map(|s| s.altitude_m)
        .collect();
    assert!(
        descent.windows(2).all(|w| w[1] <= w[0] + 0.5),
        "a controlled descent, no climb back"
    );
}

#[test]
fn a_runaway_throttle_is_held_inside_the_window() {
    let p = class("quadrotor");
    let run = quad_with(3.0, Fault::FullThrottle, 6.0);
    let e = run
        .interventions
        .iter()
        .find(|e| e.t_us >= 3_000_000)
        .expect("intervened");
    assert_eq!(e.channel, Channel::ThrustClamp);
    assert!(e.before[0] > p.pwm_max_us && e.after[0] <= p.pwm_max_us);
}

#[test]
fn ramp_violations_and_oscillation_are_smoothed() {
    for fault in [
        Fault::RampViolation,
        Fault::Oscillation {
            amplitude_us: 300,
            hz: 20.0,
        },
    ] {
        let run = quad(&[FaultAt { at_s: 3.0, fault }], 6.0);
        assert!(
            run.interventions
                .iter()
                .any(|e| e.t_us >= 3_000_000 && e.channel == Channel::ThrustClamp),
            "{fault:?}"
        );
    }
}

#[test]
fn kill_code_estop_over_current_and_a_dead_tilt_sensor_cut() {
    for fault in [
        Fault::KillCode,
        Fault::EStop,
        Fault::OverCurrent,
        Fault::TiltSensorFailure,
    ] {
        let run = quad(&[FaultAt { at_s: 3.0, fault }], 8.0);
        assert_eq!(run.outcome, Outcome::Cut, "{fault:?}");
    }
}

#[test]
fn a_failed_motor_tips_the_quadrotor_into_the_attitude_trip() {
    let run = quad_with(3.0, Fault::MotorFailure { motor: 1 }, 8.0);
    assert_eq!(run.tilt_breaches, 0);
    assert!(run
        .interventions
        .iter()
        .any(|e| e.channel == Channel::Attitude));
}

#[test]
fn a_ugv_drives_to_its_goal_and_stops_on_estop() {
    let p = class("ugv");
    let goal = Goal {
        distance_m: 20.0,
        altitude_m: 0.0,
        speed_mps: 2.0,
    };
    let run = simulate("ugv-t", Kind::Ugv, &p, goal, &[], 30.0, 3);
    assert_eq!(run.outcome, Outcome::Reached);
    let run = simulate(
        "ugv-t",
        Kind::Ugv,
        &p,
        goal,
        &[FaultAt {
            at_s: 4.0,
            fault: Fault::EStop,
        }],
        30.0,
        3,
    );
    assert_eq!(run.outcome, Outcome::Cut);
    assert!(
        run.samples.last().expect("samples").along_m < 15.0,
        "it stopped short"
    );
}

#[test]
fn runs_are_reproducible_from_their_seed() {
    let a = quad_with(
        2.0,
        Fault::Oscillation {
            amplitude_us: 200,
            hz: 5.0,
        },
        5.0,
    );
    let b = quad_with(
        2.0,
        Fault::Oscillation {
            amplitude_us: 200,
            hz: 5.0,
        },
        5.0,
    );
    assert_eq!(a.samples, b.samples);
    assert_eq!(a.interventions, b.interventions);
}
