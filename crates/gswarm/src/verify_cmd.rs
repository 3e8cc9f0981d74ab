//! `gswarm verify`: the verifier on a net file and an input space.

use anyhow::{anyhow, Context, Result};
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct VerifyArgs {
    /// The net file.
    pub net: PathBuf,
    /// The input space (e.g. verify/coastal.toml): the inputs, their timing classes, and the
    /// properties to check.
    #[arg(long)]
    pub inputs: PathBuf,
    /// A property to check instead of the space's: a built-in name (authorised, windows,
    /// coherent, bounded, happy-path) or the property language (docs/verify.md). Repeatable.
    #[arg(long = "property")]
    pub properties: Vec<String>,
    /// Explore without merging states, symmetry or partial-order reduction.
    #[arg(long)]
    pub no_reduction: bool,
    /// Stop after this many states, 1 or more (the result then says it is partial).
    #[arg(long, default_value_t = 20_000_000, value_parser = clap::value_parser!(u64).range(1..=1_000_000_000_000))]
    pub states_max: u64,
    /// Threads exploring at once (default: every core). The verdicts and outcomes do not
    /// depend on it; the state counts can, by states numbered differently (docs/verify.md); a
    /// counterexample is the shortest found, and with `--threads 1` always the same.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=256))]
    pub threads: Option<u64>,
    /// Stop after this many seconds of exploring (the result then says it is partial).
    #[arg(long, value_parser = limit_secs)]
    pub time_limit: Option<f64>,
    /// Write each counterexample as an input-event file here (`gswarm run --net NET --events
    /// FILE` replays it).
    #[arg(long)]
    pub counterexamples: Option<PathBuf>,
    /// Print the incidence matrix and the P- and T-invariants.
    #[arg(long)]
    pub structure: bool,
    /// Write the net as PNML (ISO/IEC 15909-2) to this file.
    #[arg(long)]
    pub pnml: Option<PathBuf>,
    /// One JSON object: statistics, outcomes, violations with their schedules.
    #[arg(long)]
    pub json: bool,
    /// Mutation testing: verify the net's standard mutants (each arc, window, inhibitor and
    /// guard operator, TTLs, priorities, self-loops) with the same properties, and report
    /// which property killed each, with its counterexample, and the kill rate.
    #[arg(long)]
    pub mutants: bool,
}

pub fn verify(a: VerifyArgs) -> Result<()> {
    let l = load(&a).map_err(|(stage, e)| refused(&a, stage, e))?;
    let (spec, space, properties) = (&l.spec, &l.space, &l.properties);
    let structure = verify::structure::structure(spec);
    let reduction = if a.no_reduction {
        verify::Reduction::NONE
    } else {
        verify::Reduction::ALL
    };
    let (out, threads, started) = explore(&a, spec, space, l.grid, l.props, reduction)
        .map_err(|e| refused(&a, "explore", e))?;
    // Mutants are judged against a net whose properties all hold; one that does not gets
    // its own report (and its JSON) first, then the refusal.
    if a.mutants && out.proves_all() {
        return mutation_report(&a, threads, &l.net_text, space, properties, &out);
    }
    let secs = started.elapsed().as_secs_f64();
    // Counterexamples that cannot be written do not take the report with them: it is
    // printed (under --json, saying why they are missing), then the run fails.
    let files = write_counterexamples(&a, spec, space, &out);
    let run = Run {
        spec,
        space,
        properties,
        out: &out,
        secs,
        threads,
    };
    if a.json {
        let unwritten = files.as_ref().err().map(|e| format!("{e:#}"));
        print_json(&run, &structure, unwritten)?;
    } else {
        print_text(&run, &a, files.as_deref().unwrap_or_default())?;
        if a.structure {
            print_structure(&structure)?;
        }
    }
    files?;
    if a.mutants {
        return Err(anyhow!(
            "the net itself does not verify completely: mutation testing needs a net whose properties hold"
        ));
    }
    if !out.violations.is_empty() {
        return Err(anyhow!(
            "{} of {} properties violated",
            out.violations.len(),
            properties.len()
        ));
    }
    if out.stats.truncated {
        return Err(anyhow!(
            "the exploration stopped before it was complete: nothing is proven"
        ));
    }
    Ok(())
}

/// A verification refused before any verdict, returned as the error it is. A program
/// reading `--json` gets an answer it can parse for it too: no verdict, the stage that
/// refused, and the error as stderr prints it, whole and as one problem per line.
fn refused(a: &VerifyArgs, stage: &str, e: anyhow::Error) -> anyhow::Error {
    if a.json {
        let error = format!("{e:#}");
        let printed = outln!(
            "{}",
            serde_json::json!({
                "holds": false, "verdicts": {},
                "refused": {"stage": stage, "problems": error.lines().collect::<Vec<_>>(),
                            "error": error},
            })
        );
        if let Err(p) = printed {
            return p.into();
        }
    }
    e
}

/// What a verification starts from, once every file has been read and checked.
struct Loaded {
    net_text: String,
    spec: netspec::NetSpec,
    space: verify::Space,
    properties: Vec<String>,
    props: Vec<verify::Property>,
    grid: verify::timing::Grid,
}

/// Reads and checks the net, the input space and the properties, and lays the time grid;
/// a refusal names its stage (`net`, `inputs`, `pnml`, `properties`, `grid`; `explore` is the
/// exploration's own).
fn load(a: &VerifyArgs) -> Result<Loaded, (&'static str, anyhow::Error)> {
    let at = |stage| move |e: anyhow::Error| (stage, e);
    let net_text = crate::files::read(&a.net, crate::files::FileKind::Net).map_err(at("net"))?;
    let spec = netspec::parse_net(&a.net.display().to_string(), &net_text)
        .map_err(|e| ("net", anyhow!("{e}")))?;
    let space_text =
        crate::files::read(&a.inputs, crate::files::FileKind::Space).map_err(at("inputs"))?;
    let space = verify::parse_space(&a.inputs.display().to_string(), &space_text)
        .map_err(|e| ("inputs", anyhow!("{e}")))?;
    if let Some(p) = &a.pnml {
        std::fs::write(p, verify::structure::to_pnml(&spec))
            .with_context(|| p.display().to_string())
            .map_err(at("pnml"))?;
        eprintln!("PNML written to {}", p.display());
    }
    let properties = if a.properties.is_empty() {
        space.properties.clone()
    } else {
        a.properties.clone()
    };
    let props = properties
        .iter()
        .map(|p| verify::property(p, &space, &spec))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| ("properties", anyhow!("{e}")))?;
    let grid = verify::timing::grid(&spec, &space, &props).map_err(|e| ("grid", anyhow!("{e}")))?;
    Ok(Loaded {
        net_text,
        spec,
        space,
        properties,
        props,
        grid,
    })
}

/// The exploration, with a spinner on stderr (hidden for `--json`): the outcome, the
/// threads it ran on, and when it started.
fn explore(
    a: &VerifyArgs,
    spec: &netspec::NetSpec,
    space: &verify::Space,
    grid: verify::timing::Grid,
    props: Vec<verify::Property>,
    reduction: verify::Reduction,
) -> Result<(verify::Outcome, usize, std::time::Instant)> {
    let bar = indicatif::ProgressBar::new_spinner();
    bar.set_style(
        indicatif::ProgressStyle::with_template("{spinner} {elapsed} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
    );
    if a.json {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let started = std::time::Instant::now();
    let threads = a.threads.map_or_else(
        || std::thread::available_parallelism().map_or(1, usize::from),
        |n| n as usize,
    );
    let mut explorer =
        verify::Explorer::new(spec, space, grid, props, reduction, a.states_max).threads(threads);
    let mut shown = 0u64;
    let b = bar.clone();
    let limit = a
        .time_limit
        .and_then(|s| std::time::Duration::try_from_secs_f64(s).ok());
    explorer.on_progress(move |s| {
        // Other threads count too: the figure crosses a multiple, it may not land on one.
        if s.states >= shown + 10_000 {
            shown = s.states - s.states % 10_000;
            b.set_message(format!(
                "{} states, {} merged, {} transitions",
                s.states, s.merged, s.transitions
            ));
            b.tick();
        }
        limit.is_none_or(|l| started.elapsed() < l)
    });
    let out = explorer.run().map_err(|e| anyhow!("{e}"))?;
    bar.finish_and_clear();
    Ok((out, threads, started))
}

/// Each violation's counterexample written to `--counterexamples DIR`: its input lines, and
/// the registry that trusts its key when it signs.
fn write_counterexamples(
    a: &VerifyArgs,
    spec: &netspec::NetSpec,
    space: &verify::Space,
    out: &verify::Outcome,
) -> Result<Vec<(PathBuf, Option<PathBuf>)>> {
    let mut files = Vec::new();
    if let Some(dir) = &a.counterexamples {
        std::fs::create_dir_all(dir).with_context(|| dir.display().to_string())?;
        let mut taken = std::collections::BTreeSet::new();
        for v in &out.violations {
            // Named after its property; two properties that differ only where a name cannot
            // (`&&` and `||` both read `__`) are told apart by a number, or the second
            // overwrote the first (an outsider's).
            let stem = v
                .property
                .replace(|c: char| !c.is_ascii_alphanumeric() && c != '-', "_");
            let stem = (1..)
                .map(|n| {
                    if n == 1 {
                        stem.clone()
                    } else {
                        format!("{stem}-{n}")
                    }
                })
                .find(|s| taken.insert(s.clone()))
                .unwrap_or(stem);
            let f = dir.join(format!("{stem}.jsonl"));
            let (lines, registry) = counterexample(spec, space, v)?;
            std::fs::write(&f, lines).with_context(|| f.display().to_string())?;
            let r = registry
                .map(|text| -> Result<PathBuf> {
                    let r = f.with_extension("registry.toml");
                    std::fs::write(&r, text).with_context(|| r.display().to_string())?;
                    Ok(r)
                })
                .transpose()?;
            files.push((f, r));
        }
    }
    Ok(files)
}

/// What one exploration found, for the reports.
struct Run<'a> {
    spec: &'a netspec::NetSpec,
    space: &'a verify::Space,
    properties: &'a [String],
    out: &'a verify::Outcome,
    secs: f64,
    threads: usize,
}

/// `unwritten`: why `--counterexamples` could not be written, if it could not.
fn print_json(
    r: &Run,
    structure: &verify::structure::Structure,
    unwritten: Option<String>,
) -> Result<()> {
    let (spec, space, properties, out) = (r.spec, r.space, r.properties, r.out);
    let (secs, threads) = (r.secs, r.threads);
    let violations: Vec<serde_json::Value> = out
        .violations
        .iter()
        .map(|v| {
            serde_json::json!({
                "property": v.property, "at_s": v.at.as_secs_f64(), "what": v.what,
                "schedule": v.schedule,
                "events": verify::schedule_lines(space, &v.schedule),
            })
        })
        .collect();
    outln!(
        "{}",
        serde_json::json!({
            "net": spec.name, "space": space.name, "properties": properties,
            "quantum_s": out.quantum_s, "grid_instants": out.grid_instants,
            "stats": out.stats, "seconds": secs, "threads": threads,
            "states_per_s": out.stats.states as f64 / secs.max(1e-9),
            "collision_bound": out.stats.collision_bound(),
            "holds": out.proves_all(),
            "verdicts": properties.iter().map(|p| {
                let verdict = match out.finding(p) {
                    verify::Finding::Violated(_) => "violated",
                    verify::Finding::Unknown => "unknown",
                    verify::Finding::Holds => "holds",
                };
                (p.clone(), serde_json::Value::from(verdict))
            }).collect::<serde_json::Map<_, _>>(),
            "violations": violations, "outcomes": out.finals, "place_max": out.place_max,
            "structure": structure,
            "counterexamples_unwritten": unwritten,
        })
    )?;
    Ok(())
}

fn print_text(r: &Run, a: &VerifyArgs, files: &[(PathBuf, Option<PathBuf>)]) -> Result<()> {
    let (spec, space, properties, out) = (r.spec, r.space, r.properties, r.out);
    let (secs, threads) = (r.secs, r.threads);
    outln!(
        "{} on {} ({} inputs): quantum {} s, {} grid instants",
        spec.name,
        space.name,
        space.inputs.len(),
        out.quantum_s,
        out.grid_instants
    )?;
    outln!(
        "explored {} states ({} merged), {} transitions, {} terminal, in {:.2} s on {} thread{} ({:.0} states/s){}",
        out.stats.states,
        out.stats.merged,
        out.stats.transitions,
        out.stats.terminal,
        secs,
        threads,
        if threads == 1 { "" } else { "s" },
        out.stats.states as f64 / secs.max(1e-9),
        match out.stats.stopped_by.as_deref() {
            Some("states-max") => " — PARTIAL: --states-max reached",
            Some(_) => " — PARTIAL: --time-limit reached",
            None => "",
        }
    )?;
    if out.reduction.merge {
        outln!(
            "visited states are kept as 128-bit hashes: the chance that two were merged wrongly is at most {:.1e}",
            out.stats.collision_bound()
        )?;
    }
    for p in properties.iter() {
        match out.finding(p) {
            verify::Finding::Unknown => outln!(
                "  UNKNOWN   {p} (not violated in the {} states explored; the rest were not)",
                out.stats.states
            )?,
            verify::Finding::Holds => outln!("  holds     {p}")?,
            verify::Finding::Violated(v) => {
                outln!("  VIOLATED  {p}")?;
                for l in verify::timeline(space, v).lines() {
                    outln!("      {l}")?;
                }
            }
        }
    }
    outln!("outcomes (labels produced on a path):")?;
    for f in &out.finals {
        outln!(
            "  {}",
            if f.is_empty() {
                "(nothing)".to_string()
            } else {
                f.join(", ")
            }
        )?;
    }
    for (f, r) in files {
        outln!(
            "counterexample: {} (replay: gswarm run --net {} --events {}{})",
            f.display(),
            a.net.display(),
            f.display(),
            r.as_ref()
                .map(|r| format!(" --registry {}", r.display()))
                .unwrap_or_default()
        )?;
    }
    Ok(())
}

/// The net's incidence matrix and its P- and T-invariants (`--structure`).
fn print_structure(structure: &verify::structure::Structure) -> Result<()> {
    outln!("incidence (places × transitions):")?;
    outln!(
        "  {:<20} {}",
        "",
        structure
            .transitions
            .iter()
            .enumerate()
            .map(|(i, _)| format!("{i:>3}"))
            .collect::<String>()
    )?;
    for (p, row) in structure.places.iter().zip(&structure.incidence) {
        outln!(
            "  {p:<20} {}",
            row.iter().map(|x| format!("{x:>3}")).collect::<String>()
        )?;
    }
    for (i, t) in structure.transitions.iter().enumerate() {
        outln!("  {i:>3} = {t}")?;
    }
    let named = |v: &Vec<i64>, names: &[String]| {
        v.iter()
            .zip(names)
            .filter(|(x, _)| **x != 0)
            .map(|(x, n)| {
                if *x == 1 {
                    n.clone()
                } else {
                    format!("{x}·{n}")
                }
            })
            .collect::<Vec<_>>()
            .join(" + ")
    };
    let invariants = |what: &str, list: &[Vec<i64>], names: &[String], none: &str| {
        let text = if list.is_empty() {
            none.to_string()
        } else {
            list.iter()
                .map(|v| named(v, names))
                .collect::<Vec<_>>()
                .join("; ")
        };
        outln!("{what}-invariants: {text}")
    };
    invariants(
        "P",
        &structure.p_invariants,
        &structure.places,
        "none (topic-fed places are sources: nothing is conserved)",
    )?;
    invariants(
        "T",
        &structure.t_invariants,
        &structure.transitions,
        "none (no firing sequence reproduces a marking)",
    )?;
    Ok(())
}

/// A counterexample as input lines that `gswarm run` replays through its real gate: each
/// authorisation the explorer's model signed for a subject is signed for real, for that
/// subject as the run will see it (its id and evidence digest), by a key made for this
/// counterexample alone; with the registry (TOML) that trusts the key, when there was one.
/// The key's secret is not kept: the counterexample needs no more signatures.
fn counterexample(
    spec: &netspec::NetSpec,
    space: &verify::Space,
    v: &verify::Violation,
) -> Result<(String, Option<String>)> {
    let deliveries = verify::deliveries(spec, space, &v.schedule).map_err(|e| anyhow!("{e}"))?;
    let deployment = scenario::deployment();
    let text = |d: &tbcspn::TokenDraft, k: &str| match d.payload.get(k) {
        Some(tbcspn::Value::Str(s)) => s.to_string(),
        _ => String::new(),
    };
    let authorities: Vec<&tbcspn::TokenDraft> = deliveries
        .iter()
        .map(|(_, d)| d)
        .filter(|d| spec.authority_for(d.head.topics()).is_some())
        .collect();
    let end = v
        .schedule
        .iter()
        .map(|m| match m {
            verify::Move::Deliver { at, .. } => *at,
            verify::Move::Tick { to } => *to,
        })
        .max()
        .unwrap_or(tbcspn::Time::ZERO);
    let signer = if authorities.is_empty() {
        None
    } else {
        let key = authority::Key::generate("counterexample", "verify/counterexample")
            .map_err(|e| anyhow!("a key for the counterexample: {e}"))?;
        let mut types: Vec<String> = authorities
            .iter()
            .map(|d| text(d, "mission_type"))
            .collect();
        types.sort();
        types.dedup();
        let types: Vec<&str> = types.iter().map(String::as_str).collect();
        let until = tbcspn::Time(end.0.saturating_add(86_400_000_000));
        let registry = authority::Registry {
            keys: vec![key.registration(
                &types,
                None,
                deployment.utc(tbcspn::Time::ZERO),
                deployment.utc(until),
            )],
            ..authority::Registry::default()
        };
        Some((key, registry))
    };
    let mut lines = String::new();
    for (n, (at, d)) in deliveries.into_iter().enumerate() {
        let subject = match d.payload.get(tbcspn::SUBJECT_FIELD) {
            Some(tbcspn::Value::Int(i)) => u64::try_from(*i).ok(),
            _ => None,
        };
        let signed = match (&signer, subject, spec.authority_for(d.head.topics())) {
            (Some((key, registry)), Some(subject), Some(_)) => {
                let gate = authority::Gate::new(registry.clone(), deployment.clone());
                let found = scenario::subject_at(spec, &lines, gate, at, tbcspn::TokenId(subject))
                    .map_err(|e| anyhow!("{e}"))?;
                match found {
                    Some((token, evidence)) => {
                        let expires = tbcspn::Time(at.0.saturating_add(d.ttl.0));
                        let grant = authority::grant_for(
                            &token,
                            evidence,
                            &deployment,
                            &text(&d, "decision"),
                            &text(&d, "mission_type"),
                            &text(&d, "reason"),
                            deployment.utc(at),
                            deployment.utc(expires),
                            &format!("counterexample/{n}"),
                        );
                        let topic = d.head.topics().first().map(|t| t.name.to_string());
                        authority::sign_as(
                            key,
                            &grant,
                            d.head.label(),
                            topic.as_deref().unwrap_or_default(),
                            Vec::new(),
                        )
                    }
                    // The run does not see the subject the model signed for: left unsigned,
                    // the gate refuses it, as the model's engine refused it.
                    None => d,
                }
            }
            _ => d,
        };
        lines.push_str(&netspec::draft_line(at, &signed));
        lines.push('\n');
    }
    lines.push_str(&netspec::advance_line(end));
    lines.push('\n');
    Ok((lines, signer.map(|(_, r)| r.to_toml())))
}

/// `gswarm verify --mutants`: every standard mutant of the net, verified as the net was;
/// `original` is the net's own outcome, in which every property holds.
fn mutation_report(
    a: &VerifyArgs,
    threads: usize,
    net_text: &str,
    space: &verify::Space,
    properties: &[String],
    original: &verify::Outcome,
) -> Result<()> {
    use verify::mutants::{judge, mutants, MutantResult, Verdict};
    let all = mutants(net_text);
    let bar = indicatif::ProgressBar::new(all.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} mutants {elapsed} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    if a.json {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let started = std::time::Instant::now();
    let mut results = Vec::new();
    for m in &all {
        bar.set_message(m.name.clone());
        let verdict = judge(m, space, properties, original, a.states_max, threads);
        results.push(MutantResult {
            name: m.name.clone(),
            verdict,
        });
        bar.inc(1);
    }
    bar.finish_and_clear();
    let count = |f: fn(&Verdict) -> bool| results.iter().filter(|r| f(&r.verdict)).count();
    let killed = count(|v| matches!(v, Verdict::Killed { .. }));
    let survived = count(|v| matches!(v, Verdict::Survived { .. }));
    let unknown = count(|v| matches!(v, Verdict::Unknown));
    let equivalent = count(|v| matches!(v, Verdict::Equivalent));
    let stillborn = count(|v| matches!(v, Verdict::Stillborn { .. }));
    let judged = killed + survived + unknown;
    let rate = if judged == 0 {
        0.0
    } else {
        killed as f64 / judged as f64
    };
    // The files are written after the report is printed, so that one that cannot be
    // written does not take the report with it (an outsider's: stdout was empty).
    let unwritten = write_mutant_counterexamples(a, space, &results, &all)
        .err()
        .map(|e| format!("{e:#}"));
    let secs = started.elapsed().as_secs_f64();
    if a.json {
        outln!(
            "{}",
            serde_json::json!({
                "mutants": results, "killed": killed, "survived": survived, "unknown": unknown,
                "equivalent": equivalent, "stillborn": stillborn, "kill_rate": rate,
                "seconds": secs, "counterexamples_unwritten": unwritten,
            })
        )?;
    } else {
        for (k, r) in results.iter().enumerate() {
            let what = match &r.verdict {
                Verdict::Killed {
                    property,
                    violation,
                } => format!(
                    "killed by {property} at {:.3} s",
                    violation.at.as_secs_f64()
                ),
                Verdict::Equivalent => "equivalent (same reachable outcomes)".into(),
                Verdict::Survived { .. } => "SURVIVED".into(),
                Verdict::Unknown => "unknown (states-max reached)".into(),
                Verdict::Stillborn { why } => {
                    format!("stillborn: {}", why.lines().next().unwrap_or_default())
                }
            };
            outln!("  {:>3}  {:<62} {what}", k + 1, r.name)?;
        }
        outln!(
            "{} mutants in {secs:.1} s: {killed} killed, {survived} survived, {unknown} unknown, {equivalent} equivalent, {stillborn} stillborn; kill rate {:.1}% of the {judged} non-equivalent",
            results.len(),
            100.0 * rate
        )?;
    }
    if let Some(e) = unwritten {
        return Err(anyhow!("{e}"));
    }
    if survived + unknown > 0 {
        return Err(anyhow!(
            "{} of {judged} non-equivalent mutants not killed",
            survived + unknown
        ));
    }
    Ok(())
}

/// Each killed mutant's net beside its counterexample in `--counterexamples DIR`, signed as
/// `--counterexamples` signs (outside testing: unsigned lines were refused by `gswarm run`'s
/// gate, so the file did not show the violation): `gswarm run --net mutant-NNN.toml --events
/// mutant-NNN.jsonl [--registry mutant-NNN.registry.toml]` replays it.
fn write_mutant_counterexamples(
    a: &VerifyArgs,
    space: &verify::Space,
    results: &[verify::mutants::MutantResult],
    all: &[verify::mutants::Mutant],
) -> Result<()> {
    use verify::mutants::Verdict;
    let Some(dir) = &a.counterexamples else {
        return Ok(());
    };
    std::fs::create_dir_all(dir).with_context(|| dir.display().to_string())?;
    for (k, (r, m)) in results.iter().zip(all).enumerate() {
        if let Verdict::Killed { violation, .. } = &r.verdict {
            let stem = dir.join(format!("mutant-{:03}", k + 1));
            let net = stem.with_extension("toml");
            std::fs::write(&net, &m.text).with_context(|| net.display().to_string())?;
            let spec = netspec::parse_net(&m.name, &m.text).map_err(|e| anyhow!("{e}"))?;
            let (lines, registry) = counterexample(&spec, space, violation)?;
            let f = stem.with_extension("jsonl");
            std::fs::write(&f, lines).with_context(|| f.display().to_string())?;
            if let Some(text) = registry {
                let r = stem.with_extension("registry.toml");
                std::fs::write(&r, text).with_context(|| r.display().to_string())?;
            }
        }
    }
    Ok(())
}

/// A time limit in seconds: a finite number from 0 to a billion (an outsider's `1e308` was
/// past what a duration holds and stopped the command with a panic; `inf` and `NaN` were
/// taken silently as no limit at all).
fn limit_secs(s: &str) -> std::result::Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && (0.0..=1e9).contains(&x) => Ok(x),
        _ => Err("seconds: a finite number from 0 to 1000000000".into()),
    }
}
