//! Properties of the board over arbitrary command and sensor sequences.

use proptest::prelude::*;
use safety::*;

fn quad() -> Params {
    Params::parse(include_str!("../../../vehicles/classes.toml")).expect("valid")["quadrotor"]
        .clone()
}

#[derive(Clone, Debug)]
struct Frame {
    cmd: [u16; 4],
    s: Sensors,
}

fn sensors() -> impl Strategy<Value = Sensors> {
    (
        prop_oneof![4 => 0.0f32..25.0, 1 => 0.0f32..120.0, 1 => Just(f32::NAN)],
        prop_oneof![4 => 0.0f32..100.0, 1 => -800.0f32..800.0],
        prop_oneof![3 => Just(f32::INFINITY), 1 => 0.0f32..6.0],
        prop_oneof![5 => 0.0f32..50.0, 1 => 0.0f32..100.0],
        prop_oneof![5 => 10.0f32..70.0, 1 => 0.0f32..120.0],
        prop_oneof![9 => Just(true), 1 => Just(false)],
        prop_oneof![40 => Just(false), 1 => Just(true)],
        prop_oneof![30 => Just(false), 1 => Just(true)],
        prop_oneof![10 => Just(false), 1 => Just(true)],
    )
        .prop_map(
            |(tilt_deg, rate_dps, range_m, current_a, temp_c, tone, kill_code, estop, reset)| {
                Sensors {
                    tilt_deg,
                    rate_dps,
                    range_m,
                    current_a,
                    temp_c,
                    tone,
                    kill_code,
                    estop,
                    reset,
                }
            },
        )
}

fn frames() -> impl Strategy<Value = Vec<Frame>> {
    let pulse =
        prop_oneof![6 => 1400u16..1600, 2 => 1000u16..2100, 1 => 0u16..3000, 1 => Just(900u16)];
    prop::collection::vec(
        (prop::array::uniform4(pulse), sensors()).prop_map(|(cmd, s)| Frame { cmd, s }),
        1..400,
    )
}

fn full(cmd: [u16; 4]) -> Pulses {
    let mut p = [0; MOTORS_MAX];
    p[..4].copy_from_slice(&cmd);
    p
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn every_output_stays_inside_the_envelope(seq in frames()) {
        let p = quad();
        let dt = p.frame_us();
        let mut b = Board::new("p", p.clone());
        let mut prev = *b.last_output();
        for (i, f) in seq.iter().enumerate() {
            let o = b.frame((i as u64 + 1) * dt, &full(f.cmd), &f.s);
            prop_assert!(p.admits(&prev, &o.pulses), "frame {i}: {:?} after {:?}", o.pulses, prev);
            if o.action == Action::Pass {
                prop_assert_eq!(&o.pulses[..4], &f.cmd[..], "a pass is bit-identical");
            }
            if o.action == Action::Cut {
                prop_assert!(o.pulses[..4].iter().all(|&x| x == p.cut_us));
            }
            prev = o.pulses;
        }
    }

    #[test]
    fn an_untripped_board_passes_everything_exactly(steps in prop::collection::vec(-10i16..=10, 1..300)) {
        // Commands inside the window, within one ramp step, with nominal sensors: no channel
        // may trip, and what reaches the motors is exactly what was commanded.
        let p = quad();
        let dt = p.frame_us();
        let mut b = Board::new("p", p.clone());
        let mut t = 0;
        let mut level = p.pwm_min_us;
        for _ in 0..100 { t += dt; b.frame(t, &full([level; 4]), &Sensors::NOMINAL); }
        for d in steps {
            level = (level as i32 + d as i32).clamp(p.pwm_min_us as i32, p.pwm_max_us as i32) as u16;
            t += dt;
            let o = b.frame(t, &full([level; 4]), &Sensors::NOMINAL);
            prop_assert_eq!(o.action, Action::Pass);
            prop_assert_eq!(o.pulses, full([level; 4]));
        }
        prop_assert!(b.drain_tap().is_empty());
    }

    #[test]
    fn latches_hold_until_reset(seq in frames(), press in 0usize..400) {
        let p = quad();
        let dt = p.frame_us();
        let mut b = Board::new("p", p.clone());
        let mut latched = false;
        for (i, f) in seq.iter().enumerate() {
            let mut s = f.s;
            if i == press { s.estop = true; s.reset = false; }
            let o = b.frame((i as u64 + 1) * dt, &full(f.cmd), &s);
            if s.estop { latched = true; } else if s.reset { latched = false; }
            if latched {
                prop_assert_eq!(o.action, Action::Cut, "frame {}", i);
            }
        }
    }

    #[test]
    fn a_cut_cause_always_wins(seq in frames()) {
        // Whatever else is going on, an E-stop, kill code or power fault cuts.
        let p = quad();
        let dt = p.frame_us();
        let mut b = Board::new("p", p.clone());
        for (i, f) in seq.iter().enumerate() {
            let s = Sensors { estop: i % 7 == 3 || f.s.estop, reset: false, ..f.s };
            let o = b.frame((i as u64 + 1) * dt, &full(f.cmd), &s);
            if s.estop || s.kill_code || s.current_a > p.current_max_a || s.tilt_deg.abs() >= p.tilt_cut_deg {
                prop_assert_eq!(o.action, Action::Cut);
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// The combination rule against an independent statement of each channel: the board's
    /// action is at least as restrictive as every channel that must be tripping, and it
    /// passes only when none is.
    #[test]
    fn the_combination_rule_holds(seq in frames()) {
        let p = quad();
        let dt = p.frame_us();
        let mut b = Board::new("p", p.clone());
        let (mut estop, mut kill, mut power, mut attitude_cut) = (false, false, false, false);
        let mut lost_since: Option<u64> = None;
        let mut prev = *b.last_output();
        for (i, f) in seq.iter().enumerate() {
            let t = (i as u64 + 1) * dt;
            let s = f.s;
            // Latches, as documented.
            if s.estop { estop = true } else if s.reset { estop = false }
            if s.kill_code { kill = true } else if s.reset { kill = false }
            let over = s.current_a.is_nan() || s.current_a > p.current_max_a || s.temp_c.is_nan() || s.temp_c > p.temp_max_c;
            if over { power = true } else if s.reset { power = false }
            let tilt = s.tilt_deg.abs();
            let rate = s.rate_dps.abs();
            let cut_now = tilt.is_nan() || rate.is_nan() || tilt >= p.tilt_cut_deg || rate >= p.rate_cut_dps;
            if cut_now { attitude_cut = true } else if s.reset && tilt < p.tilt_cut_deg - p.hysteresis_deg && rate < p.rate_cut_dps * 0.9 { attitude_cut = false }
            if s.tone { lost_since = None } else if lost_since.is_none() { lost_since = Some(t) }
            let land = lost_since.is_some_and(|l| t - l >= p.tone_timeout_ms as u64 * 1000);
            let freeze = s.range_m.is_nan() || s.range_m < p.freeze_range_m;
            let clamp = tilt >= p.tilt_clamp_deg || s.range_m < p.bias_range_m
                || f.cmd.iter().any(|&c| c > p.pwm_max_us || (c < p.pwm_min_us && c != p.cut_us));
            let ramp = f.cmd.iter().zip(&prev[..4]).any(|(&c, &q)| c != p.cut_us && c.abs_diff(q.clamp(p.pwm_min_us, p.pwm_max_us)) > p.ramp_step_us());

            let o = b.frame(t, &full(f.cmd), &s);
            let must = if estop || kill || power || attitude_cut {
                Action::Cut
            } else if land {
                Action::Land
            } else if freeze {
                Action::Freeze
            } else if clamp || ramp {
                Action::Clamp
            } else {
                Action::Pass
            };
            // Hysteresis can keep a clamp or freeze on a little longer than the fresh
            // thresholds say, never shorter; cut and land are exact.
            prop_assert!(o.action >= must, "frame {i}: {:?} < {:?}", o.action, must);
            if must >= Action::Land {
                prop_assert_eq!(o.action, must, "frame {}", i);
            }
            prev = o.pulses;
        }
    }
}
