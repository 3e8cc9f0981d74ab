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

/// One vehicle's closed loop — controller → board → motors → physics — stepped one board
/// frame at a time, so a longer simulation can run it alongside its own kinematics.
/// [`simulate`] is this, run for a fixed duration.
#[derive(Debug)]
pub struct Executor {
    vehicle: String,
    kind: Kind,
    params: Params,
    goal: Goal,
    faults: Vec<FaultAt>,
    board: Board,
    noise: Noise,
    s: State,
    frame: u64,
    dt_us: u64,
    interventions: Vec<Intervention>,
    samples: Vec<Sample>,
    keep_samples: bool,
    max_tilt: f64,
    breaches: u64,
    last_action: Action,
}

impl Executor {
    pub fn new(
        vehicle: &str,
        kind: Kind,
        params: &Params,
        goal: Goal,
        faults: &[FaultAt],
        seed: u64,
    ) -> Executor {
        Executor {
            vehicle: vehicle.to_string(),
            kind,
            params: params.clone(),
            goal,
            faults: faults.to_vec(),
            board: Board::new(vehicle, params.clone()),
            noise: Noise(seed | 1),
            s: State {
                alt: if kind == Kind::Quadrotor {
                    goal.altitude_m.min(30.0)
                } else {
                    0.0
                },
                ..State::default()
            },
            frame: 0,
            dt_us: params.frame_us(),
            interventions: Vec::new(),
            samples: Vec::new(),
            keep_samples: true,
            max_tilt: 0.0,
            breaches: 0,
            last_action: Action::Pass,
        }
    }

    /// Keeps no samples (a long run needs only the board's actions and interventions).
    pub fn without_samples(mut self) -> Executor {
        self.keep_samples = false;
        self
    }

    /// The executor's clock: the start of its next frame, in seconds.
    pub fn now_s(&self) -> f64 {
        self.frame as f64 * self.dt_us as f64 / 1e6
    }

    /// The board's action on the last frame.
    pub fn action(&self) -> Action {
        self.last_action
    }

    /// Whether the board has taken the vehicle out of the fight: it cut the motors or is
    /// landing it. Both are latched on the board until a person resets it.
    pub fn grounded(&self) -> bool {
        matches!(self.last_action, Action::Cut | Action::Land)
    }

    /// The board's interventions since the last call.
    pub fn drain_interventions(&mut self) -> Vec<Intervention> {
        std::mem::take(&mut self.interventions)
    }

    /// Moves the clock to `t_s` without running the loop: the vehicle is parked, unpowered.
    /// Faults scheduled in between are already active when it next runs.
    pub fn park_until(&mut self, t_s: f64) {
        let to = (t_s * 1e6 / self.dt_us as f64).ceil() as u64;
        self.frame = self.frame.max(to);
    }

    /// Runs frames until the clock reaches `t_s`; returns the last frame's action.
    pub fn run_until(&mut self, t_s: f64) -> Action {
        let to = (t_s * 1e6 / self.dt_us as f64).ceil() as u64;
        while self.frame < to {
            self.step();
        }
        self.last_action
    }

    /// One board frame.
    pub fn step(&mut self) -> Action {
        let (params, kind) = (&self.params, self.kind);
        let dt = self.dt_us as f64 / 1e6;
        let frame = self.frame;
        let t = frame as f64 * dt;
        let active: Vec<Fault> = self
            .faults
            .iter()
            .filter(|f| t >= f.at_s)
            .map(|f| f.fault)
            .collect();
        let mut cmd = control(kind, params, &self.goal, &self.s);
        // A well-behaved controller honours the board's slew contract.
        let prev = *self.board.last_output();
        let step = params.ramp_step_us().saturating_sub(1).max(1);
        for m in 0..params.motors {
            let base = prev[m].clamp(params.pwm_min_us, params.pwm_max_us);
            cmd[m] = cmd[m].clamp(base.saturating_sub(step), base.saturating_add(step));
        }
        for f in &active {
            corrupt(*f, params, frame, t, &mut cmd);
        }
        let tilt_deg = self.s.roll.to_degrees().abs();
        let thrust_total: f64 = (0..params.motors)
            .map(|m| throttle(params, self.board.last_output()[m]))
            .sum();
        let noise = &mut self.noise;
        let sensors = Sensors {
            tilt_deg: if active.contains(&Fault::TiltSensorFailure) {
                f32::NAN
            } else {
                (tilt_deg + 0.2 * noise.next()) as f32
            },
            rate_dps: (self.s.roll_rate.to_degrees() + 1.0 * noise.next()) as f32,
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
        let out = self.board.frame((frame + 1) * self.dt_us, &cmd, &sensors);
        if tilt_deg >= params.tilt_cut_deg as f64 && out.action != Action::Cut {
            self.breaches += 1;
        }
        self.max_tilt = self.max_tilt.max(tilt_deg);
        self.last_action = out.action;
        step_physics(kind, params, &out.pulses, &self.faults, t, dt, &mut self.s);
        self.interventions.extend(self.board.drain_tap());
        let sample_every = (params.frame_rate_hz as u64 / 10).max(1);
        if self.keep_samples && frame.is_multiple_of(sample_every) {
            self.samples.push(Sample {
                t_s: t,
                along_m: self.s.along,
                altitude_m: self.s.alt,
                tilt_deg,
                action: out.action,
            });
        }
        self.frame += 1;
        out.action
    }

    /// The run so far.
    pub fn finish(self) -> Run {
        let outcome = match self.last_action {
            Action::Cut => Outcome::Cut,
            Action::Land => Outcome::Landed,
            _ if (self.goal.distance_m - self.s.along).abs() < 2.0 => Outcome::Reached,
            _ => Outcome::UnderWay,
        };
        Run {
            vehicle: self.vehicle,
            outcome,
            interventions: self.interventions,
            samples: self.samples,
            max_tilt_deg: self.max_tilt,
            tilt_breaches: self.breaches,
            frames: self.frame,
        }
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
    let mut x = Executor::new(vehicle, kind, params, goal, faults, seed);
    let frames = (duration_s / (x.dt_us as f64 / 1e6)).ceil() as u64;
    for _ in 0..frames {
        x.step();
    }
    x.finish()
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
