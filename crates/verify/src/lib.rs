//! Verifying nets before they fly.
//!
//! This crate owns the bounded input space format ([`space`]), the finite abstraction of
//! time and its soundness argument ([`timing`]), the exploration of every schedule of the
//! space on the real engine as a graph of reachable states with its reductions
//! ([`explore`]), the property language and the built-in coordination properties
//! ([`props`]), counterexamples that replay on the engine, and the net's structure:
//! incidence, invariants and PNML ([`structure`]).
//!
//! It must not reimplement the engine: every state is reached by the engine itself
//! (`tbcspn::Engine`, cloned to branch), so what is verified is what runs. Like the engine
//! it is pure: no I/O, no clock. It may explore on several threads, all joined before
//! `Explorer::run` returns; the verdicts do not depend on how many. It does not know the coastal net: labels and windows come
//! from the input space.

// A function longer than this is cut into named steps (issue 23; threshold in clippy.toml).
#![warn(clippy::too_many_lines)]

pub mod explore;
mod fxmap;
pub mod model_authority;
pub mod mutants;
pub mod props;
pub mod space;
pub mod structure;
pub mod timing;

pub use explore::{Explorer, Finding, Move, Outcome, Reduction, Stats, Track, Violation};
pub use props::{parse, property, Property};
pub use space::{parse_space, Space};

use netspec::NetSpec;
use std::fmt;
use tbcspn::Time;

#[derive(Debug)]
pub enum VerifyError {
    /// The input space file is broken.
    Space { file: String, problem: String },
    /// A property does not parse.
    Property { text: String, why: String },
    /// The timing abstraction does not cover this net.
    Timing { transition: String, why: String },
    /// The net does not build.
    Net(netspec::NetFileError),
    /// The engine refused a call (time going backwards: a bug of the explorer).
    Engine(tbcspn::Error),
}

impl fmt::Display for VerifyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            VerifyError::Space { file, problem } => write!(f, "{file}: {problem}"),
            VerifyError::Property { text, why } => write!(f, "property `{text}`: {why}"),
            VerifyError::Timing { transition, why } => write!(
                f,
                "the timing abstraction does not cover transition {transition}: {why}"
            ),
            VerifyError::Net(e) => write!(f, "{e}"),
            VerifyError::Engine(e) => write!(f, "engine: {e:?}"),
        }
    }
}

impl std::error::Error for VerifyError {}

/// Explores `space` on `spec` and checks `properties` (built-in names or the language), on
/// the calling thread.
pub fn verify(
    spec: &NetSpec,
    space: &Space,
    properties: &[String],
    reduction: Reduction,
    states_max: u64,
) -> Result<Outcome, VerifyError> {
    verify_on(spec, space, properties, reduction, states_max, 1)
}

/// [`verify`] on `threads` threads (see [`Explorer::threads`]).
pub fn verify_on(
    spec: &NetSpec,
    space: &Space,
    properties: &[String],
    reduction: Reduction,
    states_max: u64,
    threads: usize,
) -> Result<Outcome, VerifyError> {
    let props = properties
        .iter()
        .map(|p| property(p, space, spec))
        .collect::<Result<Vec<_>, _>>()?;
    let grid = timing::grid(spec, space, &props)?;
    Explorer::new(spec, space, grid, props, reduction, states_max)
        .threads(threads)
        .run()
}

/// A schedule as the input-event format (`netspec::inputs`): one line per delivery, and a
/// last line that advances the clock to the schedule's end. `gswarm run --net NET --events
/// FILE` replays it.
pub fn schedule_lines(space: &Space, schedule: &[Move]) -> String {
    let mut out = String::new();
    let mut end = Time::ZERO;
    for m in schedule {
        match m {
            Move::Deliver { at, input, subject } => {
                if let Some(i) = space.inputs.get(*input) {
                    let d = match subject {
                        Some(s) => model_authority::signed_for(i.at(*at), *s),
                        None => i.at(*at),
                    };
                    out.push_str(&netspec::draft_line(*at, &d));
                    out.push('\n');
                }
                end = end.max(*at);
            }
            Move::Tick { to } => end = end.max(*to),
        }
    }
    out.push_str(&netspec::advance_line(end));
    out.push('\n');
    out
}

/// The schedule's deliveries as the explorer made them: each input as it arrived, an input
/// bound for an authority place bound to the subject the model signed it for
/// ([`model_authority::bind`]). Whoever writes the schedule for a real gate signs each of
/// those for real (`gswarm verify --counterexamples` does, with a key made for it).
pub fn deliveries(
    spec: &NetSpec,
    space: &Space,
    schedule: &[Move],
) -> Result<Vec<(Time, tbcspn::TokenDraft)>, VerifyError> {
    let mut engine = explore::model_engine(spec)?;
    let mut out = Vec::new();
    for m in schedule {
        match m {
            Move::Deliver { at, input, subject } => {
                let Some(i) = space.inputs.get(*input) else {
                    continue;
                };
                engine.advance(*at).map_err(VerifyError::Engine)?;
                let d = match subject {
                    Some(s) => model_authority::signed_for(i.at(*at), *s),
                    None => i.at(*at),
                };
                out.push((*at, d.clone()));
                let _ = engine.inject(*at, d);
            }
            Move::Tick { to } => engine.advance(*to).map_err(VerifyError::Engine)?,
        }
        engine.take_events();
    }
    Ok(out)
}

/// A schedule as a timeline a person reads.
pub fn timeline(space: &Space, v: &Violation) -> String {
    let mut out = format!(
        "{} violated at {:.3} s: {}\n",
        v.property,
        v.at.as_secs_f64(),
        v.what
    );
    for m in &v.schedule {
        if let Move::Deliver { at, input, .. } = m {
            if let Some(i) = space.inputs.get(*input) {
                out.push_str(&format!(
                    "  {:>9.3} s  {:<14} {} ({})\n",
                    at.as_secs_f64(),
                    i.name,
                    i.draft.head.label(),
                    i.draft.head.source()
                ));
            }
        }
    }
    let absent: Vec<&str> = space
        .inputs
        .iter()
        .enumerate()
        .filter(|(k, _)| {
            !v.schedule
                .iter()
                .any(|m| matches!(m, Move::Deliver { input, .. } if input == k))
        })
        .map(|(_, i)| i.name.as_str())
        .collect();
    if !absent.is_empty() {
        out.push_str(&format!("  never: {}\n", absent.join(", ")));
    }
    out
}

/// Runs input-event lines on a fresh engine of `spec` and checks `properties` on the events
/// exactly as the explorer does: the failures (property name, instant, what), and for
/// `nominal eventually` properties, those never met.
pub fn replay(
    spec: &NetSpec,
    space: &Space,
    properties: &[String],
    lines: &str,
) -> Result<Vec<(String, Time, String)>, VerifyError> {
    let props = properties
        .iter()
        .map(|p| property(p, space, spec))
        .collect::<Result<Vec<_>, _>>()?;
    let mut engine = explore::model_engine(spec)?;
    let mut track = Track::new(props.len());
    let mut max = Default::default();
    let mut out = Vec::new();
    for item in netspec::parse_inputs(lines) {
        let ev = item.map_err(|e| VerifyError::Space {
            file: "counterexample".into(),
            problem: e.to_string(),
        })?;
        match ev.token {
            Some(d) => {
                let d = model_authority::bind(spec, &engine, d);
                // A refused token is an event like any other.
                let _ = engine.inject(ev.at, d);
            }
            None => engine.advance(ev.at).map_err(VerifyError::Engine)?,
        }
        let events = engine.take_events();
        for (k, at, what) in track.feed(&props, &events, &mut max) {
            out.push((props[k].name.clone(), at, what));
        }
    }
    for (k, p) in props.iter().enumerate() {
        if p.mode == props::Mode::NominalEventually && !track.reached[k] {
            out.push((p.name.clone(), engine.now(), "never met".into()));
        }
    }
    Ok(out)
}
