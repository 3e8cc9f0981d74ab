//! Each channel at its thresholds and hysteresis edges, the combination rule, latches, and
//! the parameter file's validation.

use safety::*;

fn classes() -> std::collections::BTreeMap<String, Params> {
    Params::parse(include_str!("../../../vehicles/classes.toml"))
        .expect("shipped classes are valid")
}

fn quad() -> Params {
    classes()["quadrotor"].clone()
}

fn pulses(v: u16) -> Pulses {
    let mut p = [0; MOTORS_MAX];
    p[..4].fill(v);
    p
}

/// A quadrotor board already ramped up to `level` µs on all motors.
fn at(level: u16) -> (Board, u64) {
    let p = quad();
    let dt = p.frame_us();
    let mut b = Board::new("uav-t", p);
    let mut t = 0;
    for _ in 0..400 {
        t += dt;
        b.frame(t, &pulses(level), &Sensors::NOMINAL);
    }
    assert_eq!(b.last_output()[..4], pulses(level)[..4]);
    b.drain_tap();
    (b, t)
}

fn step(b: &mut Board, t: &mut u64, cmd: u16, s: Sensors) -> Output {
    *t += b.params().frame_us();
    b.frame(*t, &pulses(cmd), &s)
}

#[test]
fn nominal_commands_pass_bit_identically() {
    let (mut b, mut t) = at(1500);
    for cmd in [1500, 1505, 1510, 1502] {
        let o = step(&mut b, &mut t, cmd, Sensors::NOMINAL);
        assert_eq!(o.action, Action::Pass);
        assert_eq!(o.pulses, pulses(cmd));
    }
    assert!(b.drain_tap().is_empty(), "no intervention, no report");
}

#[test]
fn thrust_window_clamps_at_its_edges() {
    let (mut b, mut t) = at(1890);
    let o = step(&mut b, &mut t, 1900, Sensors::NOMINAL);
    assert_eq!(
        (o.action, o.pulses[0]),
        (Action::Pass, 1900),
        "exactly the upper edge passes"
    );
    let o = step(&mut b, &mut t, 1901, Sensors::NOMINAL);
    assert_eq!(
        (o.action, o.pulses[0]),
        (Action::Clamp, 1900),
        "one µs above is clamped"
    );
    let e = b.drain_tap();
    assert_eq!(e[0].channel, Channel::ThrustClamp);
    assert_eq!(e[0].cause, Some(Cause::AboveWindow));
    assert_eq!((e[0].before[0], e[0].after[0]), (1901, 1900));
}

#[test]
fn ramp_limiter_allows_one_step_per_frame() {
    let (mut b, mut t) = at(1500);
    let s = b.params().ramp_step_us();
    let o = step(&mut b, &mut t, 1500 + s, Sensors::NOMINAL);
    assert_eq!(o.action, Action::Pass);
    let o = step(&mut b, &mut t, 1500 + 3 * s + 1, Sensors::NOMINAL);
    assert_eq!((o.action, o.pulses[0]), (Action::Clamp, 1500 + 2 * s));
}

#[test]
fn tilt_clamps_then_cuts_with_hysteresis() {
    let p = quad();
    let (mut b, mut t) = at(1500);
    let tilt = |d: f32| Sensors {
        tilt_deg: d,
        ..Sensors::NOMINAL
    };
    assert_eq!(
        step(&mut b, &mut t, 1500, tilt(p.tilt_clamp_deg - 0.01)).action,
        Action::Pass
    );
    assert_eq!(
        step(&mut b, &mut t, 1500, tilt(p.tilt_clamp_deg)).action,
        Action::Clamp
    );
    // Inside the hysteresis band it stays clamped…
    let band = p.tilt_clamp_deg - p.hysteresis_deg + 0.01;
    assert_eq!(step(&mut b, &mut t, 1500, tilt(band)).action, Action::Clamp);
    // …and releases below it.
    let off = p.tilt_clamp_deg - p.hysteresis_deg - 0.01;
    assert_eq!(step(&mut b, &mut t, 1500, tilt(off)).action, Action::Pass);
    let o = step(&mut b, &mut t, 1500, tilt(p.tilt_cut_deg));
    assert_eq!((o.action, o.pulses[0]), (Action::Cut, p.cut_us));
    let o = step(
        &mut b,
        &mut t,
        1500,
        tilt(p.tilt_cut_deg - p.hysteresis_deg + 0.01),
    );
    assert_eq!(o.action, Action::Cut, "cut holds inside the band");
    // An attitude cut latches: level again, still cut, until a manual reset.
    assert_eq!(step(&mut b, &mut t, 1500, tilt(0.0)).action, Action::Cut);
    let o = step(
        &mut b,
        &mut t,
        1500,
        Sensors {
            reset: true,
            ..tilt(0.0)
        },
    );
    assert_ne!(o.action, Action::Cut);
}

#[test]
fn attitude_clamp_equalises_the_motors() {
    let (mut b, mut t) = at(1500);
    let mut cmd = pulses(1500);
    cmd[0] = 1510;
    cmd[2] = 1490;
    t += b.params().frame_us();
    let o = b.frame(
        t,
        &cmd,
        &Sensors {
            tilt_deg: 35.0,
            ..Sensors::NOMINAL
        },
    );
    assert_eq!(o.action, Action::Clamp);
    assert!(o.pulses[..4].iter().all(|&x| x == 1500), "{:?}", o.pulses);
}

#[test]
fn angular_rate_trips_a_cut() {
    let p = quad();
    let (mut b, mut t) = at(1500);
    let r = |x: f32| Sensors {
        rate_dps: x,
        ..Sensors::NOMINAL
    };
    assert_eq!(
        step(&mut b, &mut t, 1500, r(p.rate_cut_dps - 1.0)).action,
        Action::Pass
    );
    assert_eq!(
        step(&mut b, &mut t, 1500, r(-p.rate_cut_dps)).action,
        Action::Cut
    );
}

#[test]
fn proximity_biases_then_freezes() {
    let p = quad();
    let (mut b, mut t) = at(1700);
    let r = |x: f32| Sensors {
        range_m: x,
        ..Sensors::NOMINAL
    };
    assert_eq!(
        step(&mut b, &mut t, 1700, r(p.bias_range_m)).action,
        Action::Pass,
        "at the edge: clear"
    );
    let o = step(&mut b, &mut t, 1700, r(p.bias_range_m - 0.01));
    assert_eq!(o.action, Action::Clamp);
    assert!(o.pulses[0] < 1700, "biased toward hover: {}", o.pulses[0]);
    let o = step(&mut b, &mut t, 1700, r(p.freeze_range_m - 0.01));
    assert_eq!(o.action, Action::Freeze);
    // Freeze holds until the range exceeds freeze + hysteresis.
    let o = step(
        &mut b,
        &mut t,
        1700,
        r(p.freeze_range_m + p.range_hysteresis_m - 0.01),
    );
    assert_eq!(o.action, Action::Freeze);
    let o = step(
        &mut b,
        &mut t,
        1700,
        r(p.freeze_range_m + p.range_hysteresis_m + 0.01),
    );
    assert_eq!(o.action, Action::Clamp, "back to bias, still near");
}

#[test]
fn over_current_latches_until_reset_after_it_clears() {
    let p = quad();
    let (mut b, mut t) = at(1500);
    let i = |a: f32, reset: bool| Sensors {
        current_a: a,
        reset,
        ..Sensors::NOMINAL
    };
    assert_eq!(
        step(&mut b, &mut t, 1500, i(p.current_max_a, false)).action,
        Action::Pass,
        "at the limit"
    );
    assert_eq!(
        step(&mut b, &mut t, 1500, i(p.current_max_a + 0.1, false)).action,
        Action::Cut
    );
    assert_eq!(
        step(&mut b, &mut t, 1500, i(5.0, false)).action,
        Action::Cut,
        "latched"
    );
    assert_eq!(
        step(&mut b, &mut t, 1500, i(p.current_max_a + 1.0, true)).action,
        Action::Cut,
        "reset while over: stays"
    );
    let o = step(&mut b, &mut t, 1500, i(5.0, true));
    assert_ne!(o.action, Action::Cut, "reset once clear releases");
}

#[test]
fn over_temperature_latches_too() {
    let (mut b, mut t) = at(1500);
    let o = step(
        &mut b,
        &mut t,
        1500,
        Sensors {
            temp_c: 120.0,
            ..Sensors::NOMINAL
        },
    );
    assert_eq!(o.action, Action::Cut);
    assert_eq!(b.drain_tap()[0].cause, Some(Cause::OverTemperature));
}

#[test]
fn guard_tone_loss_lands_after_the_timeout_and_kill_code_cuts() {
    let p = quad();
    let dt = p.frame_us();
    let (mut b, mut t) = at(1500);
    let lost = Sensors {
        tone: false,
        ..Sensors::NOMINAL
    };
    let frames_to_timeout = (p.tone_timeout_ms as u64 * 1000).div_ceil(dt);
    for _ in 0..frames_to_timeout {
        assert_eq!(step(&mut b, &mut t, 1500, lost).action, Action::Pass);
    }
    let o = step(&mut b, &mut t, 1500, lost);
    assert_eq!(o.action, Action::Land);
    // The land profile descends to the end pulse and holds it.
    let mut last = o.pulses[0];
    for _ in 0..(p.land_s as u64 * 1_000_000 / dt + 400) {
        let o = step(&mut b, &mut t, 1800, lost);
        assert_eq!(o.action, Action::Land);
        assert!(o.pulses[0] <= last.max(p.land_start_us));
        last = o.pulses[0];
    }
    assert_eq!(last, p.land_end_us);
    let o = step(
        &mut b,
        &mut t,
        1500,
        Sensors {
            kill_code: true,
            ..lost
        },
    );
    assert_eq!(
        (o.action, o.pulses[0]),
        (Action::Cut, p.cut_us),
        "kill beats land"
    );
    let o = step(&mut b, &mut t, 1500, Sensors::NOMINAL);
    assert_eq!(o.action, Action::Cut, "the kill code latches");
}

#[test]
fn estop_latches_until_manual_reset() {
    let (mut b, mut t) = at(1500);
    let o = step(
        &mut b,
        &mut t,
        1500,
        Sensors {
            estop: true,
            ..Sensors::NOMINAL
        },
    );
    assert_eq!(o.action, Action::Cut);
    for _ in 0..10 {
        assert_eq!(
            step(&mut b, &mut t, 1500, Sensors::NOMINAL).action,
            Action::Cut
        );
    }
    assert_eq!(
        step(
            &mut b,
            &mut t,
            1500,
            Sensors {
                estop: true,
                reset: true,
                ..Sensors::NOMINAL
            }
        )
        .action,
        Action::Cut,
        "reset while pressed does nothing"
    );
    let o = step(
        &mut b,
        &mut t,
        1500,
        Sensors {
            reset: true,
            ..Sensors::NOMINAL
        },
    );
    assert_ne!(o.action, Action::Cut);
    let e = b.drain_tap();
    assert!(e.iter().any(|e| e.channel == Channel::EStop && e.released));
}

#[test]
fn the_most_restrictive_action_wins() {
    let (mut b, mut t) = at(1500);
    // Obstacle (freeze) + tilt clamp + tone lost long ago (land) + window violation: land.
    let s = Sensors {
        range_m: 0.1,
        tilt_deg: 35.0,
        tone: false,
        ..Sensors::NOMINAL
    };
    for _ in 0..400 {
        step(&mut b, &mut t, 2100, s);
    }
    assert_eq!(step(&mut b, &mut t, 2100, s).action, Action::Land);
    // Add an E-stop: cut.
    assert_eq!(
        step(&mut b, &mut t, 2100, Sensors { estop: true, ..s }).action,
        Action::Cut
    );
}

#[test]
fn a_nan_reading_is_the_worst_case() {
    let (mut b, mut t) = at(1500);
    let o = step(
        &mut b,
        &mut t,
        1500,
        Sensors {
            tilt_deg: f32::NAN,
            ..Sensors::NOMINAL
        },
    );
    assert_eq!(o.action, Action::Cut);
}

#[test]
fn parameter_files_are_validated_with_every_problem_named() {
    let text = include_str!("../../../vehicles/classes.toml")
        .replace("pwm_min_us = 1100", "pwm_min_us = 1950")
        .replace("ramp_us_per_s = 4000", "ramp_us_per_s = -4000")
        .replace("tilt_cut_deg = 35.0", "tilt_cut_deg = 10.0");
    let err = Params::parse(&text).expect_err("invalid");
    assert_eq!(err.kind(), ParamsErrorKind::Invalid);
    let msg = err.to_string();
    assert!(
        msg.contains("[quadrotor] pwm_min_us: the limit window 1950..1900 µs is empty"),
        "{msg}"
    );
    assert!(
        msg.contains("[quadrotor] ramp_us_per_s: the ramp rate must be a positive number"),
        "{msg}"
    );
    assert!(msg.contains("[ugv] tilt_clamp_deg"), "{msg}");
    let err = Params::parse("[quadrotor]\nmotors = \"four\"\n").expect_err("syntax");
    assert_eq!(err.kind(), ParamsErrorKind::Syntax);
}
