//! One vehicle's Analogue Safety Board: six independent channels evaluated in parallel on
//! every PWM frame, combined by OR-style inhibition (the most restrictive action wins).
//!
//! Each channel is a behavioural model of its circuit — a comparator with hysteresis, a latch,
//! a timer — and sees only the commanded pulses and the board's own sensor readings. Nothing
//! the digital layer says can reach a channel except through those pulses. The board never
//! allocates per frame and never fails: a NaN reading is treated as the worst case.

use crate::params::{Params, MOTORS_MAX};
use crate::tap::{Intervention, Tap};
use std::sync::Arc;

/// Motor pulse widths in µs, one per motor; slots past the class's `motors` are ignored.
pub type Pulses = [u16; MOTORS_MAX];

/// What the board does with a frame, from least to most restrictive.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Action {
    /// The command passes bit-identically.
    Pass,
    /// The command is limited (window, ramp, attitude equalisation, proximity bias).
    Clamp,
    /// Thrust is held at the freeze pulse (hover / neutral).
    Freeze,
    /// A controlled land profile replaces the command.
    Land,
    /// Motors are cut.
    Cut,
}

/// The independent channels of the board.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Channel {
    ThrustClamp,
    Attitude,
    Proximity,
    PowerThermal,
    GuardTone,
    EStop,
}

pub const CHANNELS: [Channel; 6] = [
    Channel::ThrustClamp,
    Channel::Attitude,
    Channel::Proximity,
    Channel::PowerThermal,
    Channel::GuardTone,
    Channel::EStop,
];

/// Why a channel intervened.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Cause {
    AboveWindow,
    BelowWindow,
    RampRate,
    Tilt,
    AngularRate,
    Obstacle,
    OverCurrent,
    OverTemperature,
    ToneLost,
    KillCode,
    EStopPressed,
    /// The board's own output check failed (a pulse outside the window or past the ramp
    /// step): it cut instead. Never expected; the property tests hunt for it.
    OutputInvariant,
}

/// The board's own sensors and inputs for one frame (not the digital layer's sensors).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sensors {
    /// Tilt from level, degrees (analogue tilt sensor).
    pub tilt_deg: f32,
    /// Largest body angular rate, degrees per second (analogue gyro).
    pub rate_dps: f32,
    /// Nearest obstacle from the IR/ultrasonic rangers, metres (infinite when clear).
    pub range_m: f32,
    pub current_a: f32,
    pub temp_c: f32,
    /// The RF guard tone is being received.
    pub tone: bool,
    /// The guard-tone receiver decoded the kill code.
    pub kill_code: bool,
    /// The hard E-stop switch is pressed.
    pub estop: bool,
    /// The manual reset is pressed.
    pub reset: bool,
}

impl Sensors {
    /// A quiet, level, clear vehicle with the tone present.
    pub const NOMINAL: Sensors = Sensors {
        tilt_deg: 0.0,
        rate_dps: 0.0,
        range_m: f32::INFINITY,
        current_a: 5.0,
        temp_c: 30.0,
        tone: true,
        kill_code: false,
        estop: false,
        reset: false,
    };
}

/// What the board sent to the motors this frame, and why.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Output {
    pub pulses: Pulses,
    pub action: Action,
}

/// A comparator above a threshold with hysteresis: trips at `on`, releases below `off`.
/// A NaN input trips it (a broken sensor reads as the worst case).
fn above(tripped: bool, x: f32, on: f32, off: f32) -> bool {
    if x.is_nan() {
        return true;
    }
    if tripped {
        x >= off
    } else {
        x >= on
    }
}

/// A comparator below a threshold with hysteresis.
fn below(tripped: bool, x: f32, on: f32, off: f32) -> bool {
    if x.is_nan() {
        return true;
    }
    if tripped {
        x <= off
    } else {
        x < on
    }
}

#[derive(Clone, Copy, Debug, Default)]
struct Latches {
    attitude_clamp: bool,
    attitude_cut: bool,
    prox_bias: bool,
    prox_freeze: bool,
    power: Option<Cause>,
    kill: bool,
    estop: bool,
    tone_lost_since_us: Option<u64>,
}

/// One vehicle's board.
#[derive(Debug)]
pub struct Board {
    vehicle: Arc<str>,
    p: Params,
    step: u16,
    land_us: u64,
    tone_timeout_us: u64,
    prev: Pulses,
    latches: Latches,
    /// Per channel, what it is demanding and why (None when passing).
    active: [Option<(Action, Cause)>; 6],
    frames_active: [u64; 6],
    tap: Tap,
}

impl Board {
    /// A board for one vehicle of a class whose parameters have been validated. Its previous
    /// output starts at the cut pulse: motors off until commanded.
    pub fn new(vehicle: &str, p: Params) -> Board {
        Board {
            vehicle: Arc::from(vehicle),
            step: p.ramp_step_us(),
            land_us: (p.land_s as f64 * 1e6) as u64,
            tone_timeout_us: p.tone_timeout_ms as u64 * 1000,
            prev: [p.cut_us; MOTORS_MAX],
            p,
            latches: Latches::default(),
            active: [None; 6],
            frames_active: [0; 6],
            tap: Tap::new(1024),
        }
    }

    pub fn params(&self) -> &Params {
        &self.p
    }
    pub fn vehicle(&self) -> &str {
        &self.vehicle
    }
    /// The last output sent to the motors.
    pub fn last_output(&self) -> &Pulses {
        &self.prev
    }
    /// Takes the interventions reported since the last call. Reading the tap changes
    /// nothing on the board: it is a one-way telemetry output.
    pub fn drain_tap(&mut self) -> Vec<Intervention> {
        self.tap.drain()
    }
    /// Interventions lost because the tap was full (it keeps the newest).
    pub fn tap_dropped(&self) -> u64 {
        self.tap.dropped()
    }

    /// Evaluates every channel on one frame and returns what reaches the motors.
    pub fn frame(&mut self, t_us: u64, cmd: &Pulses, s: &Sensors) -> Output {
        let mut verdicts = self.channels(t_us, cmd, s);
        let mut action = verdicts
            .iter()
            .map(|v| v.map_or(Action::Pass, |(a, _)| a))
            .max()
            .unwrap_or(Action::Pass);
        let mut pulses = self.shape(action, t_us, cmd, &verdicts);
        // The output invariant, checked on every frame in every build: each motor gets the
        // cut pulse or a pulse inside the window within one ramp step of the last. `shape`
        // guarantees it; should it ever not, the board fails stop to its failsafe (cut),
        // reported on the tap like any other intervention, instead of passing the pulse.
        if !self.p.admits_with_step(&self.prev, &pulses, self.step) {
            pulses = [0; MOTORS_MAX];
            pulses[..self.p.motors].fill(self.p.cut_us);
            action = Action::Cut;
            verdicts[0] = Some((Action::Cut, Cause::OutputInvariant));
        }
        self.report(t_us, cmd, &pulses, &verdicts);
        self.prev = pulses;
        Output { pulses, action }
    }

    /// The verdict of each channel, in `CHANNELS` order.
    fn channels(&mut self, t_us: u64, cmd: &Pulses, s: &Sensors) -> [Option<(Action, Cause)>; 6] {
        let p = &self.p;
        let l = &mut self.latches;
        // E-stop: opto-isolated latch, released only by reset with the switch released.
        if s.estop {
            l.estop = true;
        } else if s.reset {
            l.estop = false;
        }
        let estop = l.estop.then_some((Action::Cut, Cause::EStopPressed));
        // Power / thermal: latching shutdown, reset only once the cause has cleared.
        let over_i = s.current_a.is_nan() || s.current_a > p.current_max_a;
        let over_t = s.temp_c.is_nan() || s.temp_c > p.temp_max_c;
        if l.power.is_none() {
            l.power = if over_i {
                Some(Cause::OverCurrent)
            } else if over_t {
                Some(Cause::OverTemperature)
            } else {
                None
            };
        } else if s.reset && !over_i && !over_t {
            l.power = None;
        }
        let power = l.power.map(|c| (Action::Cut, c));
        // Guard tone: the kill code latches a cut; a lost tone starts the land profile
        // after the timeout, for as long as the tone stays lost.
        if s.kill_code {
            l.kill = true;
        } else if s.reset {
            l.kill = false;
        }
        if s.tone {
            l.tone_lost_since_us = None;
        } else if l.tone_lost_since_us.is_none() {
            l.tone_lost_since_us = Some(t_us);
        }
        let tone = if l.kill {
            Some((Action::Cut, Cause::KillCode))
        } else {
            l.tone_lost_since_us
                .filter(|since| t_us.saturating_sub(*since) >= self.tone_timeout_us)
                .map(|_| (Action::Land, Cause::ToneLost))
        };
        let attitude = attitude_channel(p, l, s);
        // Proximity bumper: range comparators with hysteresis.
        let rh = p.range_hysteresis_m;
        l.prox_freeze = below(
            l.prox_freeze,
            s.range_m,
            p.freeze_range_m,
            p.freeze_range_m + rh,
        );
        l.prox_bias = below(l.prox_bias, s.range_m, p.bias_range_m, p.bias_range_m + rh);
        let proximity = if l.prox_freeze {
            Some((Action::Freeze, Cause::Obstacle))
        } else if l.prox_bias {
            Some((Action::Clamp, Cause::Obstacle))
        } else {
            None
        };
        let thrust = thrust_channel(p, self.step, cmd, &self.prev);
        [thrust, attitude, proximity, power, tone, estop]
    }

    /// The pulses for the winning action.
    fn shape(
        &self,
        action: Action,
        t_us: u64,
        cmd: &Pulses,
        v: &[Option<(Action, Cause)>; 6],
    ) -> Pulses {
        let p = &self.p;
        let n = p.motors;
        let mut out = [0u16; MOTORS_MAX];
        match action {
            Action::Pass => return *cmd,
            Action::Cut => {
                out[..n].fill(p.cut_us);
                return out;
            }
            Action::Freeze => out[..n].fill(p.freeze_us),
            Action::Land => {
                let since = self.latches.tone_lost_since_us.unwrap_or(t_us) + self.tone_timeout_us;
                let k = (t_us.saturating_sub(since) as f64 / self.land_us.max(1) as f64).min(1.0);
                let (a, b) = (p.land_start_us as f64, p.land_end_us as f64);
                out[..n].fill((a + (b - a) * k).round() as u16);
            }
            Action::Clamp => {
                out[..n].copy_from_slice(&cmd[..n]);
                for o in &mut out[..n] {
                    if *o == p.cut_us {
                        // A commanded stop is always allowed through the window stage.
                        *o = p.pwm_min_us.max(p.cut_us.min(p.pwm_max_us));
                    }
                }
                if matches!(v[1], Some((Action::Clamp, _))) {
                    // Attitude clamp: equalise the motors, so no further torque is commanded.
                    let mean = out[..n].iter().map(|&x| x as u32).sum::<u32>() / n as u32;
                    out[..n].fill(mean as u16);
                }
                if matches!(v[2], Some((Action::Clamp, _))) {
                    // Proximity bias: keep close to hover / neutral near an obstacle.
                    let d = (p.pwm_max_us - p.pwm_min_us) / 8;
                    let (lo, hi) = (p.freeze_us.saturating_sub(d), p.freeze_us.saturating_add(d));
                    for o in &mut out[..n] {
                        *o = (*o).clamp(lo, hi);
                    }
                }
            }
        }
        // Window, then slew limit from the previous output (taken into the window).
        for (o, &prev) in out[..n].iter_mut().zip(&self.prev[..n]) {
            let w = (*o).clamp(p.pwm_min_us, p.pwm_max_us);
            let prev = prev.clamp(p.pwm_min_us, p.pwm_max_us);
            *o = w.clamp(
                prev.saturating_sub(self.step),
                prev.saturating_add(self.step),
            );
        }
        out
    }

    /// Reports channels that start, change or stop intervening.
    fn report(&mut self, t_us: u64, cmd: &Pulses, out: &Pulses, v: &[Option<(Action, Cause)>; 6]) {
        for (i, verdict) in v.iter().enumerate() {
            let now = *verdict;
            if now.is_some() {
                self.frames_active[i] += 1;
            }
            if now != self.active[i] {
                self.tap.push(Intervention {
                    t_us,
                    vehicle: self.vehicle.clone(),
                    channel: CHANNELS[i],
                    cause: now.or(self.active[i]).map(|(_, c)| c),
                    action: verdict.map_or(Action::Pass, |(a, _)| a),
                    released: now.is_none(),
                    frames: self.frames_active[i],
                    before: *cmd,
                    after: *out,
                });
                if now.is_none() {
                    self.frames_active[i] = 0;
                }
                self.active[i] = now;
            }
        }
    }
}

/// The attitude / rate channel: window comparators with hysteresis, the cut latching.
fn attitude_channel(p: &Params, l: &mut Latches, s: &Sensors) -> Option<(Action, Cause)> {
    let h = p.hysteresis_deg;
    let tilt = s.tilt_deg.abs();
    let rate = s.rate_dps.abs();
    // An attitude cut latches: a vehicle that tripped at the cut angle or rate is falling
    // or tumbling, and restarting its motors on the way down is worse than staying off.
    // It releases on a manual reset once tilt and rate are back under their limits
    // (less the hysteresis).
    let tilt_cut = above(false, tilt, p.tilt_cut_deg, p.tilt_cut_deg);
    let rate_cut = above(false, rate, p.rate_cut_dps, p.rate_cut_dps);
    if tilt_cut || rate_cut {
        l.attitude_cut = true;
    } else if s.reset && tilt < p.tilt_cut_deg - h && rate < p.rate_cut_dps * 0.9 {
        l.attitude_cut = false;
    }
    l.attitude_clamp = above(
        l.attitude_clamp,
        tilt,
        p.tilt_clamp_deg,
        p.tilt_clamp_deg - h,
    );
    if l.attitude_cut {
        Some((
            Action::Cut,
            if rate_cut && !tilt_cut {
                Cause::AngularRate
            } else {
                Cause::Tilt
            },
        ))
    } else if l.attitude_clamp {
        Some((Action::Clamp, Cause::Tilt))
    } else {
        None
    }
}

/// The thrust channel: a window comparator on each pulse, and the slew limiter.
fn thrust_channel(p: &Params, step: u16, cmd: &Pulses, prev: &Pulses) -> Option<(Action, Cause)> {
    for (&c, &prev) in cmd[..p.motors].iter().zip(&prev[..p.motors]) {
        let cause = if c > p.pwm_max_us {
            Some(Cause::AboveWindow)
        } else if c < p.pwm_min_us && c != p.cut_us {
            Some(Cause::BelowWindow)
        } else if c != p.cut_us && c.abs_diff(prev.clamp(p.pwm_min_us, p.pwm_max_us)) > step {
            Some(Cause::RampRate)
        } else {
            None
        };
        if let Some(cause) = cause {
            return Some((Action::Clamp, cause));
        }
    }
    None
}
