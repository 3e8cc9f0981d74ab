//! The readable timeline: one line per event, in engine time, then the final marking, what
//! is waiting and why, and the evidence tree of every mission formed.

use crate::RunOutput;
use std::fmt::Write;
use tbcspn::{ArcKind, Blocked, DropReason, Event, EventBody, Evidence, Firing, Origin, Token};

/// A token in one short phrase: id, label and its most telling payload fields.
pub fn tok(t: &Token) -> String {
    format!("{} {}", t.id(), shown(t.label()))
}

/// Text from outside as it may be printed: control and invisible characters
/// ([`tbcspn::is_unprintable`]) shown as `\u{…}` escapes, so no source, label or reason can
/// forge a line of a timeline or an explanation, or look like another.
/// (The engine refuses such tokens; what it records of a refusal still holds the text.)
pub fn shown(s: &str) -> std::borrow::Cow<'_, str> {
    tbcspn::escape_unprintable(s, false)
}

fn conf(t: &Token) -> String {
    format!(
        "conf {:.2}, ttl {:.0}s",
        t.confidence(),
        t.ttl().as_secs_f64()
    )
}

/// Why a transition did not fire, in words.
pub fn blocked(b: &Blocked) -> String {
    match b {
        Blocked::MissingToken { place } => format!("no token in {place}"),
        Blocked::WindowClosed { place, bound } => {
            format!("tokens in {place} are outside the {bound} window")
        }
        Blocked::Inhibited {
            place,
            token,
            label,
            ..
        } => {
            format!("inhibited by {token} {label} in {place}")
        }
        Blocked::OutputPlaceFull { place } => format!("output place {place} is full"),
        Blocked::GuardFalse { tokens } => {
            let ids: Vec<String> = tokens.iter().map(|t| t.to_string()).collect();
            format!("guard false for [{}]", ids.join(", "))
        }
        Blocked::EvalFailed { tokens, error } => {
            let ids: Vec<String> = tokens.iter().map(|t| t.to_string()).collect();
            format!(
                "expression failed for [{}]: {}",
                ids.join(", "),
                error.detail
            )
        }
        Blocked::SearchBudget { visits } => format!("search stopped after {visits} visits"),
    }
}

fn dropped(r: &DropReason) -> String {
    match r {
        DropReason::ExpiredOnArrival { expiry } => {
            format!("stale on arrival (expired at {expiry})")
        }
        DropReason::DatedAhead { t, now } => {
            format!("dated {t}, more than a minute after the clock ({now})")
        }
        DropReason::NoSubscriber => "no place subscribes to its topics".into(),
        DropReason::PlaceFull { place, capacity } => format!("{place} is full ({capacity})"),
        DropReason::SchemaMismatch {
            place,
            field,
            expected,
        } => {
            format!("{place} needs payload field `{field}` of type {expected}")
        }
        DropReason::TtlTooLong { place, ttl, max } => {
            format!("would live {ttl}, longer than {place} allows ({max})")
        }
        DropReason::Invalid { problem } => problem.to_string(),
        DropReason::Unauthorised {
            place,
            kind,
            detail,
        } => format!("refused by the authority of {place}: {detail} ({kind})"),
    }
}

/// The key to the timeline's first column and symbols, printed as its first line.
pub const LEGEND: &str = "time s (engine clock: when it happened; an input's arrival) · ▶ token entered · ⊘ refused · ✓ fired, → produced · · not fired, why · ✗ expired · ◆ agent · ⛨ safety board · ! bound reached";

pub fn render_timeline(out: &RunOutput) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "{LEGEND}");
    let mut agents = out.agents.iter().peekable();
    for e in out.record.events() {
        while let Some(a) = agents.next_if(|a| a.t <= e.t) {
            let _ = writeln!(s, "{:>9.3}  ◆ {}: {}", a.t.as_secs_f64(), a.actor, a.text);
        }
        let t = format!("{:>9.3}", e.t.as_secs_f64());
        let _ = writeln!(s, "{t}  {}", event_line(e));
    }
    for a in agents {
        let _ = writeln!(s, "{:>9.3}  ◆ {}: {}", a.t.as_secs_f64(), a.actor, a.text);
    }
    final_marking(out, &mut s);
    if !out.waiting.is_empty() {
        let _ = writeln!(s, "\nWaiting, and why:");
        for w in &out.waiting {
            let _ = writeln!(s, "  {}: {}", w.transition, blocked(&w.reason));
        }
    }
    executors(out, &mut s);
    for label in &out.missions {
        for m in out.record.tokens_labelled(label) {
            if let Some(ev) = out.record.explain(m.id()) {
                let _ = writeln!(s, "\nEvidence for {}:", tok(m));
                s.push_str(&render_evidence(&ev));
            }
        }
    }
    s
}

/// An event that says the engine refused something from outside (an input line it could not
/// read, a token no place took), as the timeline's line: what a node without a timeline tells
/// its operator.
pub fn refusal_line(e: &Event) -> Option<String> {
    matches!(
        e.body,
        EventBody::InputRejected { .. } | EventBody::TokenDropped { .. }
    )
    .then(|| event_line(e))
}

/// One event of the record as the timeline's line (a firing takes several).
fn event_line(e: &Event) -> String {
    match &e.body {
        EventBody::TokenEntered { token, places } => {
            let p: Vec<&str> = places.iter().map(|p| &**p).collect();
            format!(
                "▶ {} from {} ({}) → {}",
                tok(token),
                shown(token.source()),
                conf(token),
                p.join(", ")
            )
        }
        EventBody::TokenDropped { token, reason } => {
            format!(
                "⊘ {} from {} refused: {}",
                tok(token),
                shown(token.source()),
                dropped(reason)
            )
        }
        EventBody::InputRejected { origin, reason } => {
            // A node's origins say "input 3" themselves, a run's "inputs:3".
            let input = if origin.starts_with("input") {
                ""
            } else {
                "input "
            };
            format!("⊘ {input}{} rejected: {}", shown(origin), shown(reason))
        }
        EventBody::Fired(f) => fired_line(f),
        EventBody::Expired {
            token,
            label,
            place,
        } => format!("✗ {token} {label} expired in {place}"),
        EventBody::NotFired {
            transition,
            prompted_by,
            reason,
        } => {
            let by = prompted_by
                .map(|p| format!(" (on {p})"))
                .unwrap_or_default();
            format!("· {transition} not fired{by}: {}", blocked(reason))
        }
        EventBody::BoundReached { bound, limit } => {
            format!("! bound {bound} = {limit} reached")
        }
        EventBody::NetChanged {
            net,
            version,
            carried,
            left,
        } => {
            let gone: Vec<String> = left.iter().map(|(t, p)| format!("{t} from {p}")).collect();
            format!(
                "⇄ net {net} changed to version {version}: {carried} tokens carried over{}",
                if gone.is_empty() {
                    String::new()
                } else {
                    format!(", left: {}", gone.join(", "))
                }
            )
        }
    }
}

fn fired_line(f: &Firing) -> String {
    let list = |kind: ArcKind| {
        let v: Vec<String> = f
            .bound()
            .filter(|b| b.arc == kind)
            .map(|b| tok(b.token))
            .collect();
        v.join(", ")
    };
    let mut l = format!(
        "✓ {} fired (#{}): consumed [{}]",
        f.transition(),
        f.firing,
        list(ArcKind::Input)
    );
    if f.bound().any(|b| b.arc == ArcKind::Read) {
        let _ = write!(l, ", read [{}]", list(ArcKind::Read));
    }
    if let Some(w) = f.window() {
        let _ = write!(l, ", window {} spread {} ≤ {}", w.rule, w.spread, w.bound);
    }
    for (place, token) in f.produced() {
        let _ = write!(
            l,
            "\n{:>9}   → {} ({}) in {}",
            "",
            tok(token),
            conf(token),
            place
        );
    }
    let a: Vec<&str> = f.alternatives().map(|a| &**a).collect();
    if !a.is_empty() {
        let _ = write!(l, "\n{:>9}   also enabled, not taken: {}", "", a.join(", "));
    }
    l
}

fn final_marking(out: &RunOutput, s: &mut String) {
    let _ = writeln!(s, "\nFinal marking at {:.3}s:", out.end.as_secs_f64());
    let mut any = false;
    for (place, tokens) in &out.marking {
        if tokens.is_empty() {
            continue;
        }
        any = true;
        let ts: Vec<String> = tokens
            .iter()
            .map(|t| format!("{} (expires {:.1}s)", tok(t), t.expiry().as_secs_f64()))
            .collect();
        let _ = writeln!(s, "  {place}: {}", ts.join(", "));
    }
    if !any {
        let _ = writeln!(s, "  (empty)");
    }
}

/// What the executors did with the commands, and what the safety boards changed.
fn executors(out: &RunOutput, s: &mut String) {
    if !out.vehicles.is_empty() {
        let _ = writeln!(
            s,
            "\nExecutors ({}s each, boards in the loop):",
            crate::EXECUTION_S
        );
        for v in &out.vehicles {
            let _ = writeln!(
                s,
                "  {} {} from {:.3}s: {} ({:.0} of {:.0} m, max tilt {:.1}°, {} board reports)",
                v.vehicle,
                v.command,
                v.dispatched.as_secs_f64(),
                v.outcome,
                v.covered_m,
                v.distance_m,
                v.max_tilt_deg,
                v.interventions
            );
        }
        if !out.safety.is_empty() {
            let _ = writeln!(s, "\nSafety board interventions (telemetry tap):");
            for e in &out.safety {
                let what = if e.released {
                    format!("released after {} frames", e.frames)
                } else {
                    format!("{} for {}", e.action, e.cause.as_deref().unwrap_or("?"))
                };
                let _ = writeln!(
                    s,
                    "{:>9.3}  ⛨ {} {}: {} — commanded {:?} µs, motors got {:?} µs",
                    e.t.as_secs_f64(),
                    e.vehicle,
                    e.channel,
                    what,
                    e.before_us,
                    e.after_us
                );
            }
        }
    }
}

/// An evidence tree as indented lines.
pub fn render_evidence(ev: &Evidence) -> String {
    render_evidence_with(ev, &|_| Vec::new())
}

/// An evidence tree as indented lines, with `more(token)`'s lines under each token (what a
/// store knows of it beyond the net: the sensor reports a consultant's token cites, say).
pub fn render_evidence_with(ev: &Evidence, more: &dyn Fn(&Token) -> Vec<String>) -> String {
    let mut s = String::new();
    walk(ev, 1, more, &mut s);
    s
}

fn walk(ev: &Evidence, depth: usize, more: &dyn Fn(&Token) -> Vec<String>, s: &mut String) {
    // A token refreshed again and again (a CandidateTarget re-formed from its previous self
    // and each new report) would nest once per refresh: the chain is one line, with its
    // count and span, and the other evidence of every link hangs below it.
    let mut chain = vec![ev];
    while let Some(prev) = chain.last().and_then(|cur| {
        cur.from.iter().find(|c| {
            c.token.label() == cur.token.label() && matches!(c.origin, Origin::Fired { .. })
        })
    }) {
        chain.push(prev);
    }
    // An input's t is its source's own stamp (a sensor's measurement time), earlier than its
    // arrival, which is what the timeline's first column shows; a produced token's t is the
    // firing's.
    let (when, how) = match &ev.origin {
        Origin::Input { .. } => (
            "stamped at source",
            format!("input from {}", shown(ev.token.source())),
        ),
        Origin::Fired { transition, firing } => ("formed", format!("by {transition} (#{firing})")),
    };
    let refreshed = match chain.last() {
        Some(first) if chain.len() > 1 => format!(
            "; refreshed {} times since {} at {:.3}s",
            chain.len() - 1,
            first.token.id(),
            first.token.t().as_secs_f64()
        ),
        _ => String::new(),
    };
    let _ = writeln!(
        s,
        "{:indent$}{} {when} {:.3}s, {} — {}{refreshed}",
        "",
        tok(&ev.token),
        ev.token.t().as_secs_f64(),
        conf(&ev.token),
        how,
        indent = depth * 2
    );
    if let Origin::Input { .. } = ev.origin {
        // The leaves are what a reviewer checks: what the sensor said, what the operator
        // decided and why.
        let fields: Vec<String> = ev
            .token
            .payload()
            .iter()
            .map(|(k, v)| format!("{k}={v}"))
            .collect();
        let _ = writeln!(
            s,
            "{:indent$}  {}",
            "",
            fields.join(", "),
            indent = depth * 2
        );
    }
    for link in &chain {
        for line in more(&link.token) {
            let _ = writeln!(s, "{:indent$}  {line}", "", indent = depth * 2);
        }
    }
    for (i, link) in chain.iter().enumerate() {
        let next = chain.get(i + 1).map(|n| n.token.id());
        for c in link.from.iter().filter(|c| Some(c.token.id()) != next) {
            walk(c, depth + 1, more, s);
        }
    }
}
