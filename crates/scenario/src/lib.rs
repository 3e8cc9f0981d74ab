//! Runs a net over a stream of timestamped input tokens and renders what happened.
//!
//! This crate owns the built-in scenarios (the coastal net and its input files, embedded
//! at build time), the run loop that feeds an input stream to an engine and collects its
//! record, and the human-readable timeline. It must not parse command lines or open sockets;
//! it takes text and returns data, so tests drive it exactly as the binary does.

// A function longer than this is cut into named steps (issue 23; threshold in clippy.toml).
#![warn(clippy::too_many_lines)]

mod executors;

pub use executors::{
    dispatched, execute, execute_dispatched, Dispatched, FaultPlan, CLASSES, COMPROMISED_UAV1,
};

// The account of a run is its own crate; it is re-exported here, where runs are made.
pub use account::{
    mission_labels, refusal_line, render_evidence, render_evidence_with, render_timeline, shown,
    to_json_lines, tok, AgentEvent, RunOutput, SafetyEvent, SensorReport, VehicleReport, Waiting,
    CITES_FIELD, EXECUTION_S,
};

use netspec::{parse_inputs, parse_net, Call, InputLineError, NetFileError, NetSpec};
use std::sync::Arc;
use tbcspn::{Config, Engine, Record, Time, Token};

/// The shipped coastal case-study net.
pub const COASTAL_NET: &str = include_str!("../../../nets/coastal.toml");

/// A built-in scenario: a name, what it shows, and its input file.
#[derive(Clone, Copy, Debug)]
pub struct Builtin {
    pub name: &'static str,
    pub about: &'static str,
    pub inputs: &'static str,
    /// The same scenario on the wire (`gswarm run --wire`): the codecs quantise the reports,
    /// so the evidence a node has differs, and a decision is signed for the evidence as the
    /// wire delivers it.
    pub wire_inputs: &'static str,
    /// Faults injected into the executors that carry out the dispatched commands.
    pub faults: FaultPlan,
}

pub const BUILTINS: &[Builtin] = &[
    Builtin {
        name: "nominal",
        about: "radar + RF + EO in their windows, operator approves: InterceptMission and tasks",
        inputs: include_str!("../../../scenarios/coastal/nominal.jsonl"),
        wire_inputs: include_str!("../../../scenarios/coastal/nominal.wire.jsonl"),
        faults: &[],
    },
    Builtin {
        name: "stale-eo",
        about: "EO confirmation after the CandidateTarget expired: no ConfirmedThreat",
        inputs: include_str!("../../../scenarios/coastal/stale-eo.jsonl"),
        wire_inputs: include_str!("../../../scenarios/coastal/stale-eo.jsonl"),
        faults: &[],
    },
    Builtin {
        name: "authorisation-withheld",
        about: "ConfirmedThreat formed, operator denies: no mission, threat stays in the marking",
        inputs: include_str!("../../../scenarios/coastal/authorisation-withheld.jsonl"),
        wire_inputs: include_str!("../../../scenarios/coastal/authorisation-withheld.wire.jsonl"),
        faults: &[],
    },
    Builtin {
        name: "conflicting",
        about: "civilian Remote ID in the window inhibits the CandidateTarget: the conflict is held, nothing forms",
        inputs: include_str!("../../../scenarios/coastal/conflicting.jsonl"),
        wire_inputs: include_str!("../../../scenarios/coastal/conflicting.jsonl"),
        faults: &[],
    },
    Builtin {
        name: "conflict-resolved",
        about: "the conflict held, then resolved: the operator declares the Remote ID spoofed, the mission forms",
        inputs: include_str!("../../../scenarios/coastal/conflict-resolved.jsonl"),
        wire_inputs: include_str!("../../../scenarios/coastal/conflict-resolved.wire.jsonl"),
        faults: &[],
    },
    Builtin {
        name: "compromised-worker",
        about: "nominal mission; uav-1's controller is compromised: its board clamps, then cuts, the others fly on",
        inputs: include_str!("../../../scenarios/coastal/nominal.jsonl"),
        wire_inputs: include_str!("../../../scenarios/coastal/nominal.wire.jsonl"),
        faults: COMPROMISED_UAV1,
    },
];

pub fn builtin(name: &str) -> Option<&'static Builtin> {
    BUILTINS.iter().find(|b| b.name == name)
}

/// The coastal net, parsed and compiled.
pub fn coastal_net() -> Result<NetSpec, NetFileError> {
    parse_net("nets/coastal.toml", COASTAL_NET)
}

/// Runs `spec` over the input-event text. Bad lines and refused tokens are recorded as
/// events and reported; the run goes on.
pub fn run(spec: &NetSpec, inputs: &str, config: Config) -> Result<RunOutput, NetFileError> {
    run_with_faults(spec, inputs, config, &[])
}

/// The key registry of the coastal case study (`keys/registry.toml`).
pub const REGISTRY: &str = include_str!("../../../keys/registry.toml");

/// The built-in registry, parsed.
pub fn coastal_registry() -> Result<authority::Registry, Vec<String>> {
    authority::Registry::parse("keys/registry.toml", REGISTRY)
}

/// The deployment the built-in case study runs as: the authorisations in `scenarios/coastal/`
/// are signed for it, and are refused anywhere else (a recording node's store names its own).
pub const DEPLOYMENT: &str = "guarded-swarms/case-study";

/// The UTC instant the case study's engine time 0 stands for: 2027-03-14T09:00:00Z (its
/// authorisations are signed, and its keys valid, in calendar time).
pub const EPOCH: authority::Utc = authority::Utc(1_805_014_800_000_000);
/// [`EPOCH`] as text (what command lines default to).
pub const EPOCH_TEXT: &str = "2027-03-14T09:00:00Z";

/// The case study's deployment: [`DEPLOYMENT`] with its [`EPOCH`].
pub fn deployment() -> authority::Deployment {
    authority::Deployment::new(DEPLOYMENT, EPOCH)
}

/// Runs the net, then the executors of every dispatched command, with `faults` injected.
/// Authorisations are checked against the built-in registry, for [`DEPLOYMENT`].
pub fn run_with_faults(
    spec: &NetSpec,
    inputs: &str,
    config: Config,
    faults: FaultPlan,
) -> Result<RunOutput, NetFileError> {
    let gate = authority::Gate::new(coastal_registry().unwrap_or_default(), deployment());
    run_gated(spec, inputs, config, faults, gate)
}

/// Runs the net with `gate` as the engine's authority: an authorisation it refuses is a
/// `token_dropped` event with its reason, and changes nothing else.
pub fn run_gated(
    spec: &NetSpec,
    inputs: &str,
    config: Config,
    faults: FaultPlan,
    gate: authority::Gate,
) -> Result<RunOutput, NetFileError> {
    let seed = config.seed;
    let net = spec.build()?;
    let mut engine = Engine::new(net, config).with_authority(Box::new(gate));
    let Driven {
        record,
        input_errors,
        calls,
    } = drive(&mut engine, inputs, None);
    let marking = engine.marking();
    let waiting = waiting(&engine, spec, &marking);
    let commands = commands_in(spec, &marking);
    let (vehicles, safety) = execute(spec, &commands, faults, seed);
    Ok(RunOutput {
        record,
        end: engine.now(),
        marking,
        waiting,
        input_errors,
        vehicles,
        safety,
        agents: Vec::new(),
        calls,
        missions: mission_labels(spec),
        reports: Vec::new(),
    })
}

/// What driving an engine over an input stream made.
struct Driven {
    record: Record,
    input_errors: Vec<InputLineError>,
    calls: Vec<Call>,
}

/// Feeds every input line (up to `until`, if given) to `engine` through the one function from
/// line to call ([`Call::for_input`]); bad lines and refused tokens are recorded and reported,
/// and the run goes on.
fn drive(engine: &mut Engine, inputs: &str, until: Option<Time>) -> Driven {
    let mut d = Driven {
        record: Record::new(),
        input_errors: Vec::new(),
        calls: Vec::new(),
    };
    for item in parse_inputs(inputs) {
        let line = match &item {
            Ok(ev) if until.is_some_and(|u| ev.at > u) => break,
            Ok(ev) => ev.line,
            Err(e) => e.line,
        };
        if let Err(e) = &item {
            d.input_errors.push(e.clone());
        }
        let origin = format!("inputs:{line}");
        let (made, result) = Call::for_input(&item, engine.now(), &origin).feed(engine, &origin);
        d.calls.extend(made);
        if let (Ok(_), Err(e)) = (&item, result) {
            d.input_errors.push(InputLineError {
                line,
                message: e.to_string(),
            });
        }
        d.record.extend(engine.drain_events());
    }
    d
}

/// The live token `subject` once `inputs` have run on `spec` up to `at` with `gate` as the
/// engine's authority, with the digest of its evidence tree: what an authorisation issued at
/// `at` would be about (`gswarm auth sign` signs for it).
pub fn subject_at(
    spec: &NetSpec,
    inputs: &str,
    gate: authority::Gate,
    at: Time,
    subject: tbcspn::TokenId,
) -> Result<Option<(Arc<Token>, String)>, NetFileError> {
    let (marking, record) = state_at(spec, inputs, gate, at)?;
    Ok(marking.into_iter().find(|t| t.id() == subject).map(|t| {
        let digest = authority::evidence_digest_in(&record, &t);
        (t, digest)
    }))
}

/// Every live token once `inputs` have run on `spec` up to `at` with `gate` as the engine's
/// authority (with the engine's default configuration, as a recording node runs), and the
/// record of the run so far (where a subject's evidence is found).
pub fn state_at(
    spec: &NetSpec,
    inputs: &str,
    gate: authority::Gate,
    at: Time,
) -> Result<(Vec<Arc<Token>>, Record), NetFileError> {
    let mut engine = Engine::new(spec.build()?, Config::default()).with_authority(Box::new(gate));
    let mut record = drive(&mut engine, inputs, Some(at)).record;
    // Expiries due by `at` happen first, as they would before the authorisation arrives.
    if engine.advance(at).is_err() {
        return Ok((Vec::new(), record));
    }
    record.extend(engine.drain_events());
    let marking = engine
        .marking()
        .into_iter()
        .flat_map(|(_, ts)| ts)
        .collect();
    Ok((marking, record))
}

/// The live tokens of `marking` whose labels the net declares vehicle commands.
pub fn commands_in<'a>(
    spec: &NetSpec,
    marking: &'a [(Arc<str>, Vec<Arc<Token>>)],
) -> Vec<&'a Arc<Token>> {
    marking
        .iter()
        .flat_map(|(_, ts)| ts.iter())
        .filter(|t| spec.roles.command(t.label()).is_some())
        .collect()
}

/// The transitions with tokens in an input place that cannot fire, and why.
pub fn waiting(
    engine: &Engine,
    spec: &NetSpec,
    marking: &[(Arc<str>, Vec<Arc<Token>>)],
) -> Vec<Waiting> {
    let occupied = |p: &str| marking.iter().any(|(n, ts)| &**n == p && !ts.is_empty());
    spec.transitions
        .iter()
        .filter(|t| t.inputs.iter().chain(&t.reads).any(|a| occupied(&a.place)))
        .filter_map(|t| match engine.why_not(&t.name)? {
            Ok(_) => None,
            Err(reason) => Some(Waiting {
                transition: t.name.clone(),
                reason,
            }),
        })
        .collect()
}

#[cfg(test)]
mod epoch {
    #[test]
    fn the_case_study_epoch_is_the_day_it_says() {
        assert_eq!(super::EPOCH.to_string(), "2027-03-14T09:00:00Z");
        assert_eq!(super::EPOCH.to_string(), super::EPOCH_TEXT);
    }
}
