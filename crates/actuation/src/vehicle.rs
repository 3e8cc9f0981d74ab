//! Vehicle models, controllers and the closed loop controller → board → motors.

use safety::{Action, Board, Intervention, Params, Pulses, Sensors, MOTORS_MAX};

/// Which physics to use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Quadrotor,
    Ugv,
}

/// What the executor's local controller is asked to do (from its worker's command).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Goal {
    /// Along-track distance to cover, metres (UAV: horizontal, UGV: ground).
    pub distance_m: f64,
    /// UAV cruise altitude, metres (ignored for a UGV).
    pub altitude_m: f64,
    pub speed_mps: f64,
}

/// A fault or attack, injected from `at_s` on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Fault {
    /// The controller commands every motor to full.
    FullThrottle,
    /// The controller oscillates the motors ± `amplitude_us` at `hz`.
    Oscillation { amplitude_us: u16, hz: f64 },
    /// The controller commands a roll flip (left motors full, right motors idle).
    Flip,
    /// The controller steps between idle and full every frame (a ramp violation).
    RampViolation,
    /// One motor stops producing thrust whatever its pulse.
    MotorFailure { motor: usize },
    /// The board's tilt sensor fails (reads NaN).
    TiltSensorFailure,
    /// The guard tone stops.
    ToneLoss,
    /// The guard-tone receiver decodes the kill code.
    KillCode,
    /// The power stage draws more than its limit.
    OverCurrent,
    /// Somebody presses the hard E-stop.
    EStop,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FaultAt {
    pub at_s: f64,
    pub fault: Fault,
}

/// One recorded instant of a run (every `sample_every` frames).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    pub t_s: f64,
    pub along_m: f64,
    pub altitude_m: f64,
    pub tilt_deg: f64,
    pub action: Action,
}

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Reached the goal distance and holds there.
    Reached,
    /// Still under way when the run ended.
    UnderWay,
    /// The board landed the vehicle.
    Landed,
    /// The board cut the motors (and, for a UAV, it came down).
    Cut,
}

#[derive(Clone, Debug)]
pub struct Run {
    pub vehicle: String,
    pub outcome: Outcome,
    pub interventions: Vec<Intervention>,
    pub samples: Vec<Sample>,
    pub max_tilt_deg: f64,
    /// Frames on which a tilt at or beyond the cut threshold met an output that was not a cut.
    pub tilt_breaches: u64,
    pub frames: u64,
}

/// Seeded noise for the board's own sensors (xorshift64*; not the digital layer's source).
#[derive(Clone, Debug)]
struct Noise(u64);

impl Noise {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let x = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D);
        (x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

#[derive(Clone, Copy, Debug, Default)]
struct State {
    along: f64,
    v_along: f64,
    alt: f64,
    v_alt: f64,
    roll: f64,
    roll_rate: f64,
}

const G: f64 = 9.81;
const QUAD_MASS_KG: f64 = 1.5;
const QUAD_INERTIA: f64 = 0.02;
const QUAD_ARM_M: f64 = 0.2;
/// Thrust of one motor at full throttle; hover is at about half throttle.
const QUAD_THRUST_MAX_N: f64 = 14.7;
const UGV_SPEED_MAX_MPS: f64 = 3.0;

fn throttle(p: &Params, pulse: u16) -> f64 {
    if pulse == p.cut_us || pulse < p.pwm_min_us {
        return 0.0;
    }
    ((pulse - p.pwm_min_us) as f64 / (p.pwm_max_us - p.pwm_min_us) as f64).clamp(0.0, 1.0)
}

/// The executor's own controller: altitude and along-track PD for a UAV, speed for a UGV.
fn control(kind: Kind, p: &Params, g: &Goal, s: &State) -> Pulses {
    let mut out = [0u16; MOTORS_MAX];
    let span = (p.pwm_max_us - p.pwm_min_us) as f64;
    match kind {
        Kind::Quadrotor => {
            let hover = 0.5;
            let climb = (0.02 * (g.altitude_m - s.alt) - 0.05 * s.v_alt).clamp(-0.05, 0.05);
            let remaining = g.distance_m - s.along;
            let want_v = (0.3 * remaining).clamp(-g.speed_mps, g.speed_mps);
            let want_roll = (0.03 * (want_v - s.v_along)).clamp(-0.15, 0.15);
            let torque = (0.05 * (want_roll - s.roll) - 0.01 * s.roll_rate).clamp(-0.02, 0.02);
            let base = (hover + climb).clamp(0.0, 1.0);
            let left = (base + torque).clamp(0.0, 1.0);
            let right = (base - torque).clamp(0.0, 1.0);
            for (m, th) in [(0, left), (1, right), (2, right), (3, left)] {
                out[m] = p.pwm_min_us + (th * span) as u16;
            }
        }
        Kind::Ugv => {
            let remaining = g.distance_m - s.along;
            let want = (0.5 * remaining).clamp(-g.speed_mps, g.speed_mps) / UGV_SPEED_MAX_MPS;
            let pulse = (1500.0 + want * 500.0).round() as u16;
            out[0] = pulse;
            out[1] = pulse;
        }
    }
    out
}

/// Applies a controller fault (the digital side gone wrong) to the commanded pulses.
fn corrupt(f: Fault, p: &Params, frame: u64, t: f64, cmd: &mut Pulses) {
    let n = p.motors;
    match f {
        Fault::FullThrottle => cmd[..n].fill(p.pwm_max_us + 200),
        Fault::Oscillation { amplitude_us, hz } => {
            let s = (t * hz * std::f64::consts::TAU).sin();
            for (m, c) in cmd[..n].iter_mut().enumerate() {
                let sign = if m % 2 == 0 { s } else { -s };
                *c = (*c as f64 + sign * amplitude_us as f64).clamp(0.0, 3000.0) as u16;
            }
        }
        Fault::Flip => {
            for (m, c) in cmd[..n].iter_mut().enumerate() {
                *c = if m == 0 || m == 3 {
                    p.pwm_max_us
                } else {
                    p.pwm_min_us
                };
            }
        }
        Fault::RampViolation => {
            let v = if frame.is_multiple_of(2) {
                p.pwm_min_us
            } else {
                p.pwm_max_us
            };
            cmd[..n].fill(v);
        }
        _ => {}
    }
}

/// Runs one vehicle for `duration_s` with the board in the loop.
pub fn simulate(
    vehicle: &str,
    kind: Kind,
    params: &Params,
    goal: Goal,
    faults: &[FaultAt],
    duration_s: f64,
    seed: u64,
) -> Run {
    let mut board = Board::new(vehicle, params.clone());
    let dt_us = params.frame_us();
    let dt = dt_us as f64 / 1e6;
    let frames = (duration_s / dt).ceil() as u64;
    let mut noise = Noise(seed | 1);
    let mut s = State {
        alt: if kind == Kind::Quadrotor {
            goal.altitude_m.min(30.0)
        } else {
            0.0
        },
        ..State::default()
    };
    let mut interventions = Vec::new();
    let mut samples = Vec::new();
    let mut max_tilt = 0.0f64;
    let mut breaches = 0;
    let mut last_action = Action::Pass;
    let sample_every = (params.frame_rate_hz as u64 / 10).max(1);
    for frame in 0..frames {
        let t = frame as f64 * dt;
        let active: Vec<Fault> = faults
            .iter()
            .filter(|f| t >= f.at_s)
            .map(|f| f.fault)
            .collect();
        let mut cmd = control(kind, params, &goal, &s);
        // A well-behaved controller honours the board's slew contract.
        let prev = *board.last_output();
        let step = params.ramp_step_us().saturating_sub(1).max(1);
        for m in 0..params.motors {
            let base = prev[m].clamp(params.pwm_min_us, params.pwm_max_us);
            cmd[m] = cmd[m].clamp(base.saturating_sub(step), base.saturating_add(step));
        }
        for f in &active {
            corrupt(*f, params, frame, t, &mut cmd);
        }
        let tilt_deg = s.roll.to_degrees().abs();
        let thrust_total: f64 = (0..params.motors)
            .map(|m| throttle(params, board.last_output()[m]))
            .sum();
        let sensors = Sensors {
            tilt_deg: if active.contains(&Fault::TiltSensorFailure) {
                f32::NAN
            } else {
                (tilt_deg + 0.2 * noise.next()) as f32
            },
            rate_dps: (s.roll_rate.to_degrees() + 1.0 * noise.next()) as f32,
            range_m: f32::INFINITY,
            current_a: (if active.contains(&Fault::OverCurrent) {
                90.0
            } else {
                4.0 + 9.0 * thrust_total
            } + 0.3 * noise.next()) as f32,
            temp_c: (35.0 + 0.2 * noise.next()) as f32,
            tone: !active.contains(&Fault::ToneLoss),
            kill_code: active.contains(&Fault::KillCode),
            estop: active.contains(&Fault::EStop),
            reset: false,
        };
        let out = board.frame((frame + 1) * dt_us, &cmd, &sensors);
        if tilt_deg >= params.tilt_cut_deg as f64 && out.action != Action::Cut {
            breaches += 1;
        }
        max_tilt = max_tilt.max(tilt_deg);
        last_action = out.action;
        step_physics(kind, params, &out.pulses, faults, t, dt, &mut s);
        interventions.extend(board.drain_tap());
        if frame % sample_every == 0 {
            samples.push(Sample {
                t_s: t,
                along_m: s.along,
                altitude_m: s.alt,
                tilt_deg,
                action: out.action,
            });
        }
    }
    let outcome = match last_action {
        Action::Cut => Outcome::Cut,
        Action::Land => Outcome::Landed,
        _ if (goal.distance_m - s.along).abs() < 2.0 => Outcome::Reached,
        _ => Outcome::UnderWay,
    };
    Run {
        vehicle: vehicle.to_string(),
        outcome,
        interventions,
        samples,
        max_tilt_deg: max_tilt,
        tilt_breaches: breaches,
        frames,
    }
}

fn step_physics(
    kind: Kind,
    p: &Params,
    out: &Pulses,
    faults: &[FaultAt],
    t: f64,
    dt: f64,
    s: &mut State,
) {
    let failed = faults.iter().find_map(|f| match f.fault {
        Fault::MotorFailure { motor } if t >= f.at_s => Some(motor),
        _ => None,
    });
    match kind {
        Kind::Quadrotor => {
            let th = |m: usize| {
                if Some(m) == failed {
                    0.0
                } else {
                    QUAD_THRUST_MAX_N * throttle(p, out[m]).powi(2)
                }
            };
            let (left, right) = (th(0) + th(3), th(1) + th(2));
            let total = left + right;
            let roll_acc = QUAD_ARM_M * (left - right) / QUAD_INERTIA;
            s.roll_rate += roll_acc * dt;
            s.roll_rate *= 1.0 - 0.5 * dt;
            s.roll += s.roll_rate * dt;
            let a_alt = total * s.roll.cos() / QUAD_MASS_KG - G;
            let a_along = total * s.roll.sin() / QUAD_MASS_KG - 0.3 * s.v_along;
            s.v_alt += a_alt * dt;
            s.v_along += a_along * dt;
            s.alt += s.v_alt * dt;
            s.along += s.v_along * dt;
            if s.alt <= 0.0 {
                // On the ground: it stops, and lies level.
                s.alt = 0.0;
                s.v_alt = s.v_alt.max(0.0);
                s.v_along = 0.0;
                s.roll = 0.0;
                s.roll_rate = 0.0;
            }
        }
        Kind::Ugv => {
            let speed = |m: usize| {
                if Some(m) == failed {
                    0.0
                } else {
                    (out[m] as f64 - 1500.0) / 500.0 * UGV_SPEED_MAX_MPS
                }
            };
            let v = 0.5 * (speed(0) + speed(1));
            s.v_along += (v - s.v_along) * (5.0 * dt).min(1.0);
            s.along += s.v_along * dt;
        }
    }
}
