//! Board parameters per vehicle class, read from a TOML file and validated whole: every
//! problem of every class is reported, each naming its class and field.

use serde::Deserialize;
use std::collections::BTreeMap;
use std::fmt;

/// The most motors a board polices (an octocopter).
pub const MOTORS_MAX: usize = 8;

/// The thresholds of one vehicle class's Analogue Safety Board (see `vehicles/classes.toml`
/// for the meaning and units of each).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Params {
    pub motors: usize,
    pub frame_rate_hz: f32,
    pub pwm_min_us: u16,
    pub pwm_max_us: u16,
    pub cut_us: u16,
    pub ramp_us_per_s: f32,
    pub freeze_us: u16,
    pub land_start_us: u16,
    pub land_end_us: u16,
    pub land_s: f32,
    pub tilt_clamp_deg: f32,
    pub tilt_cut_deg: f32,
    pub rate_cut_dps: f32,
    pub hysteresis_deg: f32,
    pub bias_range_m: f32,
    pub freeze_range_m: f32,
    pub range_hysteresis_m: f32,
    pub current_max_a: f32,
    pub temp_max_c: f32,
    pub tone_timeout_ms: u32,
}

/// One problem with a parameter.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Problem {
    pub class: String,
    pub field: &'static str,
    pub message: String,
}

/// Why a parameter file was refused.
#[derive(Clone, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum ParamsError {
    /// The TOML is malformed or a field has the wrong type (the first such problem).
    Syntax { line: usize, message: String },
    /// The values are well-formed but unsafe or inconsistent: every problem found.
    Invalid(Vec<Problem>),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum ParamsErrorKind {
    Syntax,
    Invalid,
}

impl ParamsError {
    pub fn kind(&self) -> ParamsErrorKind {
        match self {
            ParamsError::Syntax { .. } => ParamsErrorKind::Syntax,
            ParamsError::Invalid(_) => ParamsErrorKind::Invalid,
        }
    }
}

impl fmt::Display for ParamsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParamsError::Syntax { line, message } => write!(f, "line {line}: {message}"),
            ParamsError::Invalid(ps) => {
                for (i, p) in ps.iter().enumerate() {
                    if i > 0 {
                        writeln!(f)?;
                    }
                    write!(f, "[{}] {}: {}", p.class, p.field, p.message)?;
                }
                Ok(())
            }
        }
    }
}

impl std::error::Error for ParamsError {}

impl Params {
    /// Parses a file of `[class]` tables and validates every class.
    pub fn parse(text: &str) -> Result<BTreeMap<String, Params>, ParamsError> {
        let classes: BTreeMap<String, Params> = toml::from_str(text).map_err(|e| {
            let at = e.span().map_or(0, |s| s.start).min(text.len());
            ParamsError::Syntax {
                line: text[..at].matches('\n').count() + 1,
                message: e.message().to_string(),
            }
        })?;
        let mut problems = Vec::new();
        for (class, p) in &classes {
            p.check(class, &mut problems);
        }
        if problems.is_empty() {
            Ok(classes)
        } else {
            Err(ParamsError::Invalid(problems))
        }
    }

    /// Checks one class; pushes every problem found.
    pub fn check(&self, class: &str, out: &mut Vec<Problem>) {
        let mut bad = |field: &'static str, message: String| {
            out.push(Problem {
                class: class.to_string(),
                field,
                message,
            })
        };
        if !(1..=MOTORS_MAX).contains(&self.motors) {
            bad(
                "motors",
                format!("must be 1 to {MOTORS_MAX}, not {}", self.motors),
            );
        }
        if !(self.frame_rate_hz > 0.0 && self.frame_rate_hz <= 100_000.0) {
            bad("frame_rate_hz", "must be in (0, 100000]".into());
        }
        if self.pwm_min_us >= self.pwm_max_us {
            bad(
                "pwm_min_us",
                format!(
                    "the limit window {}..{} µs is empty",
                    self.pwm_min_us, self.pwm_max_us
                ),
            );
        }
        if !(500..=2500).contains(&self.cut_us) {
            bad("cut_us", "must be a pulse between 500 and 2500 µs".into());
        }
        if !(self.ramp_us_per_s > 0.0 && self.ramp_us_per_s.is_finite()) {
            bad(
                "ramp_us_per_s",
                "the ramp rate must be a positive number".into(),
            );
        }
        let inside = |v: u16| (self.pwm_min_us..=self.pwm_max_us).contains(&v);
        for (field, v) in [
            ("freeze_us", self.freeze_us),
            ("land_start_us", self.land_start_us),
            ("land_end_us", self.land_end_us),
        ] {
            if !inside(v) {
                bad(field, format!("{v} µs is outside the limit window"));
            }
        }
        if !(self.land_s > 0.0 && self.land_s.is_finite()) {
            bad(
                "land_s",
                "the land profile must last a positive time".into(),
            );
        }
        if !(self.tilt_clamp_deg > 0.0
            && self.tilt_clamp_deg < self.tilt_cut_deg
            && self.tilt_cut_deg <= 180.0)
        {
            bad(
                "tilt_clamp_deg",
                "needs 0 < tilt_clamp_deg < tilt_cut_deg <= 180".into(),
            );
        }
        if !(self.hysteresis_deg >= 0.0 && self.hysteresis_deg < self.tilt_clamp_deg) {
            bad(
                "hysteresis_deg",
                "must be at least 0 and below tilt_clamp_deg".into(),
            );
        }
        if !(self.rate_cut_dps > 0.0 && self.rate_cut_dps.is_finite()) {
            bad("rate_cut_dps", "must be a positive number".into());
        }
        if !(self.freeze_range_m >= 0.0 && self.freeze_range_m < self.bias_range_m) {
            bad(
                "freeze_range_m",
                "needs 0 <= freeze_range_m < bias_range_m".into(),
            );
        }
        if !(self.range_hysteresis_m >= 0.0 && self.range_hysteresis_m.is_finite()) {
            bad("range_hysteresis_m", "must be at least 0".into());
        }
        if !(self.current_max_a > 0.0 && self.current_max_a.is_finite()) {
            bad("current_max_a", "must be a positive number".into());
        }
        if !self.temp_max_c.is_finite() {
            bad("temp_max_c", "must be a number".into());
        }
        if self.tone_timeout_ms == 0 {
            bad("tone_timeout_ms", "must be at least 1 ms".into());
        }
    }

    /// Frame period in microseconds.
    pub fn frame_us(&self) -> u64 {
        (1_000_000.0 / self.frame_rate_hz).round().max(1.0) as u64
    }

    /// The largest change of one motor's pulse between two frames the ramp limiter lets pass.
    pub fn ramp_step_us(&self) -> u16 {
        (self.ramp_us_per_s / self.frame_rate_hz)
            .floor()
            .clamp(1.0, 65_535.0) as u16
    }

    /// Whether `out` is inside the envelope after `prev` (both board outputs): every policed
    /// motor is cut, or inside the window and within one ramp step of the previous output
    /// (clamped into the window).
    pub fn admits(&self, prev: &[u16; MOTORS_MAX], out: &[u16; MOTORS_MAX]) -> bool {
        self.admits_with_step(prev, out, self.ramp_step_us())
    }

    /// [`Params::admits`] with the ramp step already computed (a board keeps it, and checks
    /// every frame).
    pub fn admits_with_step(
        &self,
        prev: &[u16; MOTORS_MAX],
        out: &[u16; MOTORS_MAX],
        step: u16,
    ) -> bool {
        // Lanes past the class's motors count as admitted.
        let (lo, hi, cut) = (self.pwm_min_us, self.pwm_max_us, self.cut_us);
        let mut ok = true;
        for m in 0..MOTORS_MAX {
            let (o, p) = (out[m], prev[m].clamp(lo, hi));
            let inside = (o >= lo) & (o <= hi) & (o.abs_diff(p) <= step);
            ok &= (o == cut) | inside | (m >= self.motors);
        }
        ok
    }
}
