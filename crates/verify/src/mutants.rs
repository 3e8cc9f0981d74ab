//! Mutation testing of a net: the standard small faults of a coordination net, each verified
//! against the same input space and properties, so that a property set can be judged by the
//! faults it catches.
//!
//! This module owns the mutation operators (on the net file's TOML, so every mutant is
//! compiled and checked exactly as a hand-written net would be) and the verdict per mutant.
//! It must not weaken the exploration: each mutant is explored like any net.

use crate::explore::{Explorer, Outcome, Reduction, Violation};
use crate::space::Space;
use crate::VerifyError;
use serde::Serialize;
use toml::{Table, Value};

/// One mutant: what was changed, and the net file it makes.
#[derive(Clone, Debug)]
pub struct Mutant {
    pub name: String,
    pub text: String,
}

/// What became of a mutant.
#[derive(Clone, Debug, Serialize)]
#[serde(tag = "verdict", rename_all = "snake_case")]
pub enum Verdict {
    /// A property failed on it, with the counterexample.
    Killed {
        property: String,
        violation: Violation,
    },
    /// Every property held, and its reachable outcomes (labels produced on a path, largest
    /// place counts) are the original's: no test of these properties and this space could
    /// tell it from the original.
    Equivalent,
    /// Every property held, but it behaves differently: the properties miss this fault.
    Survived { outcomes: Vec<Vec<String>> },
    /// The exploration stopped at its bound before finding a violation: undecided.
    Unknown,
    /// It does not compile, or the timing abstraction does not cover it: not a net to verify.
    Stillborn { why: String },
}

#[derive(Clone, Debug, Serialize)]
pub struct MutantResult {
    pub name: String,
    #[serde(flatten)]
    pub verdict: Verdict,
}

/// The flips of a guard's operators, longest first so that `<=` is not read as `<`.
const FLIPS: &[(&str, &str)] = &[
    ("&&", "||"),
    ("||", "&&"),
    (">=", "<"),
    ("<=", ">"),
    ("==", "!="),
    ("!=", "=="),
    (">", "<="),
    ("<", ">="),
];

/// Every occurrence of a flippable operator in `guard` (outside string literals), with its
/// flip: (offset, length, replacement).
fn flips(guard: &str) -> Vec<(usize, usize, &'static str)> {
    let b = guard.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    let mut quote: Option<u8> = None;
    while i < b.len() {
        if let Some(q) = quote {
            if b[i] == b'\\' {
                i += 2;
                continue;
            }
            if b[i] == q {
                quote = None;
            }
            i += 1;
            continue;
        }
        if b[i] == b'"' || b[i] == b'\'' {
            quote = Some(b[i]);
            i += 1;
            continue;
        }
        match FLIPS.iter().find(|(op, _)| guard[i..].starts_with(op)) {
            Some((op, to)) => {
                out.push((i, op.len(), *to));
                i += op.len();
            }
            None => i += 1,
        }
    }
    out
}

fn transitions(t: &Table) -> Vec<Table> {
    match t.get("transition") {
        Some(Value::Array(a)) => a.iter().filter_map(|x| x.as_table().cloned()).collect(),
        _ => Vec::new(),
    }
}

fn name_of(t: &Table) -> String {
    t.get("name")
        .and_then(Value::as_str)
        .unwrap_or("?")
        .to_string()
}

fn first_input_place(t: &Table) -> Option<String> {
    t.get("inputs")?
        .as_array()?
        .first()?
        .get("place")?
        .as_str()
        .map(str::to_string)
}

/// The standard mutants of the net in `text`: each input arc dropped (of a transition with
/// several), each window dropped and widened fourfold, each inhibitor dropped, each guard
/// dropped and each of its comparisons and connectives flipped, each output's TTL stretched
/// tenfold, the priorities of two transitions that share an input place swapped, and a
/// self-loop added (each transition's first output also put back into its first input place).
/// A net file that does not parse as TOML has none.
pub fn mutants(text: &str) -> Vec<Mutant> {
    let Ok(net) = text.parse::<Table>() else {
        return Vec::new();
    };
    let ts = transitions(&net);
    let with = |i: usize, t: Table| {
        let mut ts = ts.clone();
        ts[i] = t;
        let mut m = net.clone();
        m.insert(
            "transition".into(),
            Value::Array(ts.into_iter().map(Value::Table).collect()),
        );
        toml::to_string(&m).ok()
    };
    let mut out = Vec::new();
    for (i, t) in ts.iter().enumerate() {
        for (name, m) in transition_mutants(t) {
            if let Some(text) = with(i, m) {
                out.push(Mutant { name, text });
            }
        }
    }
    out.extend(priority_swaps(&net, &ts));
    out
}

/// The mutants of one transition, in a fixed order: its input arcs, window, inhibitors,
/// guard, outputs.
fn transition_mutants(t: &Table) -> Vec<(String, Table)> {
    let tn = name_of(t);
    let mut out = Vec::new();
    let mut emit = |name: String, m: Table| out.push((name, m));
    if let Some(Value::Array(inputs)) = t.get("inputs") {
        if inputs.len() > 1 {
            for k in 0..inputs.len() {
                let mut m = t.clone();
                let mut a = inputs.clone();
                let dropped = a.remove(k);
                m.insert("inputs".into(), Value::Array(a));
                let place = dropped.get("place").and_then(Value::as_str).unwrap_or("?");
                emit(format!("{tn}: input arc from {place} dropped"), m);
            }
        }
    }

    if let Some(Value::Table(w)) = t.get("window") {
        let mut m = t.clone();
        m.remove("window");
        emit(format!("{tn}: window dropped"), m);
        let mut wide = w.clone();
        for k in ["ths_s", "w_s"] {
            if let Some(x) = wide.get(k).and_then(Value::as_float) {
                wide.insert(k.into(), Value::Float(x * 4.0));
            }
        }
        let mut m = t.clone();
        m.insert("window".into(), Value::Table(wide));
        emit(format!("{tn}: window widened fourfold"), m);
    }

    if let Some(Value::Array(inh)) = t.get("inhibitors") {
        for k in 0..inh.len() {
            let mut a = inh.clone();
            let dropped = a.remove(k);
            let mut m = t.clone();
            m.insert("inhibitors".into(), Value::Array(a));
            let place = dropped.get("place").and_then(Value::as_str).unwrap_or("?");
            emit(format!("{tn}: inhibitor on {place} dropped"), m);
        }
    }

    if let Some(g) = t.get("guard").and_then(Value::as_str) {
        let mut m = t.clone();
        m.remove("guard");
        emit(format!("{tn}: guard dropped"), m);
        for (at, len, to) in flips(g) {
            let flipped = format!("{}{to}{}", &g[..at], &g[at + len..]);
            let mut m = t.clone();
            m.insert("guard".into(), Value::String(flipped));
            emit(
                format!(
                    "{tn}: guard's `{}` at {at} flipped to `{to}`",
                    &g[at..at + len]
                ),
                m,
            );
        }
    }

    if let Some(Value::Array(outs)) = t.get("output") {
        for (k, o) in outs.iter().enumerate() {
            let Some(ttl) = o
                .get("ttl_s")
                .and_then(|v| v.as_float().or(v.as_integer().map(|x| x as f64)))
            else {
                continue;
            };
            let mut a = outs.clone();
            if let Some(Value::Table(ot)) = a.get_mut(k) {
                ot.insert("ttl_s".into(), Value::Float(ttl * 10.0));
            }
            let mut m = t.clone();
            m.insert("output".into(), Value::Array(a));
            let place = o.get("place").and_then(Value::as_str).unwrap_or("?");
            emit(
                format!("{tn}: TTL of its {place} output stretched tenfold"),
                m,
            );
        }
        if let (Some(first), Some(back)) = (outs.first(), first_input_place(t)) {
            let mut loop_out = first.clone();
            if let Value::Table(lt) = &mut loop_out {
                lt.insert("place".into(), Value::String(back.clone()));
            }
            let mut a = outs.clone();
            a.push(loop_out);
            let mut m = t.clone();
            m.insert("output".into(), Value::Array(a));
            emit(format!("{tn}: self-loop into {back} added"), m);
        }
    }
    out
}

/// Priorities swapped between transitions that compete for a place.
fn priority_swaps(net: &Table, ts: &[Table]) -> Vec<Mutant> {
    let mut out = Vec::new();
    let prio = |t: &Table| t.get("priority").and_then(Value::as_integer).unwrap_or(0);
    let places = |t: &Table| -> Vec<String> {
        t.get("inputs")
            .and_then(Value::as_array)
            .map(|a| {
                a.iter()
                    .filter_map(|x| x.get("place")?.as_str().map(str::to_string))
                    .collect()
            })
            .unwrap_or_default()
    };
    for i in 0..ts.len() {
        for j in i + 1..ts.len() {
            let shared = places(&ts[i]).iter().any(|p| places(&ts[j]).contains(p));
            if !shared || prio(&ts[i]) == prio(&ts[j]) {
                continue;
            }
            let mut m = net.clone();
            let mut all = ts.to_vec();
            let (pi, pj) = (prio(&ts[i]), prio(&ts[j]));
            all[i].insert("priority".into(), Value::Integer(pj));
            all[j].insert("priority".into(), Value::Integer(pi));
            m.insert(
                "transition".into(),
                Value::Array(all.into_iter().map(Value::Table).collect()),
            );
            if let Ok(text) = toml::to_string(&m) {
                out.push(Mutant {
                    name: format!(
                        "priorities of {} and {} swapped",
                        name_of(&ts[i]),
                        name_of(&ts[j])
                    ),
                    text,
                });
            }
        }
    }
    out
}

/// Verifies `mutant` as the original was, on `threads` threads: the first property it fails
/// (in the order given) kills it.
pub fn judge(
    mutant: &Mutant,
    space: &Space,
    properties: &[String],
    original: &Outcome,
    states_max: u64,
    threads: usize,
) -> Verdict {
    let spec = match netspec::parse_net(&mutant.name, &mutant.text) {
        Ok(s) => s,
        Err(e) => return Verdict::Stillborn { why: e.to_string() },
    };
    let run = || -> Result<Outcome, VerifyError> {
        let props = properties
            .iter()
            .map(|p| crate::property(p, space, &spec))
            .collect::<Result<Vec<_>, _>>()?;
        let grid = crate::timing::grid(&spec, space, &props)?;
        Explorer::new(&spec, space, grid, props, Reduction::ALL, states_max)
            .threads(threads)
            .run()
    };
    match run() {
        Err(e) => Verdict::Stillborn { why: e.to_string() },
        Ok(out) => match out.violations.into_iter().next() {
            Some(v) => Verdict::Killed {
                property: v.property.clone(),
                violation: v,
            },
            None if out.stats.truncated => Verdict::Unknown,
            None if out.finals == original.finals && out.place_max == original.place_max => {
                Verdict::Equivalent
            }
            None => Verdict::Survived {
                outcomes: out.finals,
            },
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flips_skip_strings_and_read_two_character_operators_whole() {
        let f = flips("a.x >= 1.0 && b.s == \"<=\" || !c");
        let ops: Vec<&str> = f.iter().map(|x| x.2).collect();
        assert_eq!(ops, vec!["<", "||", "!=", "&&"]);
    }

    #[test]
    fn the_coastal_net_has_every_kind_of_mutant() {
        let text = include_str!("../../../nets/coastal.toml");
        let ms = mutants(text);
        for kind in [
            "input arc from",
            "window dropped",
            "window widened",
            "inhibitor on",
            "guard dropped",
            "flipped",
            "stretched",
            "self-loop",
        ] {
            assert!(ms.iter().any(|m| m.name.contains(kind)), "{kind}");
        }
        // Every mutant differs from the original in its text.
        let original: Table = text.parse().expect("toml");
        assert!(ms
            .iter()
            .all(|m| m.text.parse::<Table>().expect("toml") != original));
    }
}
