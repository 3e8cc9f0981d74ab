//! The finite abstraction of time, and why it misses nothing the engine can do.
//!
//! **What the engine does with time** (`crates/tbcspn`): a token counts from its arrival
//! until its expiry `t + ttl`, and expires at exactly that instant; the expiry window rule
//! compares `(t' + ttl') − (t + ttl)` with `ths`, the creation rule `t' − t` with `w`; a
//! windowed inhibitor compares the same quantities between the inhibiting and the bound
//! tokens; a firing happens at the instant its last token arrives (the engine runs to
//! quiescence after every arrival and every expiry) and stamps its products with that
//! instant. An input's `t` is its arrival minus a constant age. So every comparison the
//! engine makes is between two event instants `x_i, x_j` (arrivals) of the form
//! `x_j − x_i ⋈ c` with `⋈ ∈ {<, ≤}` and `c` a sum of TTLs, ages and window bounds.
//!
//! **The quantum.** Let `q` be the greatest common divisor of every such constant, of
//! every class bound of the input space, and of every time constant of the properties checked
//! (a property comparing a spread with `c` is one more comparison `x_j − x_i ⋈ c`). Measured in `q`, all constants are integers.
//!
//! **Regions.** For integer `c`, whether `x_j − x_i ≤ c` (or `< c`) holds is decided by
//! `⌊x_j⌋ − ⌊x_i⌋` and by the order of the fractional parts `{x_i}`, `{x_j}`: with
//! `D = ⌊x_j⌋ − ⌊x_i⌋`, `x_j − x_i ≤ c` iff `D < c`, or `D = c` and `{x_j} ≤ {x_i}`. So the
//! whole run (which events happen, in which order, which guards see which tokens) is the
//! same for all arrival vectors with the same integer parts and the same order (with ties)
//! of fractional parts: the classic region equivalence of timed automata, here over one
//! clock per arrival.
//!
//! **The grid.** With `n` timed inputs, each quantum `[m q, (m+1) q)` gets the `n + 1`
//! points `m q + k q/(n+1)`, `k = 0..n`. Every region is realised on this grid: keep the
//! integer parts, send the fractional parts, ranked among themselves, to `k q/(n+1)` with
//! `k` = rank (0 kept for a zero fraction). Class bounds are multiples of `q`, so the grid
//! point stays inside the class. Hence every behaviour of the engine over real-valued
//! arrival instants in the declared classes is the behaviour of some grid schedule; and the
//! explorer tries every grid schedule, and every order of inputs that arrive at the same
//! instant.
//!
//! **What it does not cover**, and refuses with [`crate::VerifyError::Timing`]: an
//! expression that reads a token's time in any form, its `t`, `ttl` or `expiry` (a guard
//! comparing a time with a literal breaks the difference form: `g.expiry > 41.4 &&
//! g.expiry < 41.45` holds on a sliver of one quantum, which no grid point need fall in), found
//! in the parsed expression by `netspec::reads_time` (a field of those names read from a
//! payload is data, not time; an expression that does not parse counts as reading time), and
//! an output whose TTL is an expression.

use crate::props::Property;
use crate::space::Space;
use crate::VerifyError;
use netspec::NetSpec;
use tbcspn::{Time, WindowRule};

/// The discretisation of one net over one input space.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Grid {
    /// The quantum, in microseconds.
    pub quantum: i64,
    /// Points per quantum (`n + 1`).
    pub per_quantum: i64,
    /// Every grid instant some input may arrive at, ascending.
    pub instants: Vec<Time>,
}

fn gcd(a: i64, b: i64) -> i64 {
    if b == 0 {
        a.abs()
    } else {
        gcd(b, a % b)
    }
}

/// The most grid instants an input space may make (each a candidate arrival time the explorer
/// tries): a bound checked before any is made.
pub const GRID_INSTANTS_MAX: usize = 1_000_000;

/// The grid for `spec` over `space` and the properties to be checked on it (their time
/// constants join the quantum), or why the abstraction does not cover this net.
pub fn grid(spec: &NetSpec, space: &Space, properties: &[Property]) -> Result<Grid, VerifyError> {
    crate::space::taken(space, spec, &spec.build().map_err(VerifyError::Net)?)?;
    let refuse = |transition: &str, why: String| VerifyError::Timing {
        transition: transition.to_string(),
        why,
    };
    // Outside testing (issue 18): a net whose choice policy is `random` "held" on the one
    // choice the explorer follows, while other seeds of `gswarm run` violated the property.
    if spec.policy == tbcspn::ChoicePolicy::Random {
        return Err(refuse(
            "-",
            "the net's choice policy is `random`: the explorer follows the priority policy's one choice in each state, not every random one".into(),
        ));
    }
    let mut constants: Vec<i64> = Vec::new();
    for t in &spec.transitions {
        let mut exprs: Vec<&str> = Vec::new();
        exprs.extend(t.guard.as_deref());
        for i in &t.inhibitors {
            if let Some((_, w)) = &i.when {
                exprs.push(w);
            }
        }
        for o in &t.outputs {
            exprs.extend(o.when.as_deref());
        }
        // What decides whether a transition fires or an output is made: an id read here
        // would make two merged states behave differently. (An id copied into an output's
        // payload is part of the token, which the merge key hashes.)
        let conditions = exprs.len();
        for o in &t.outputs {
            exprs.extend(o.exprs.iter().map(String::as_str));
            match o.ttl_s {
                Some(s) => constants.push(
                    Time::from_secs_f64(s)
                        .ok_or_else(|| refuse(&t.name, format!("ttl {s}")))?
                        .0,
                ),
                None => {
                    return Err(refuse(
                        &t.name,
                        format!("the TTL of its {} output is an expression", o.label),
                    ))
                }
            }
        }
        if let Some(e) = exprs.iter().find(|e| netspec::reads_time(e)) {
            return Err(refuse(
                &t.name,
                format!("`{e}` reads a token's time (its `t`, `ttl` or `expiry`)"),
            ));
        }
        // Outside testing (issue 18): `x.id == 3` "held" with merging and failed without it,
        // since the explorer merges states that differ only in token ids.
        if let Some(e) = exprs[..conditions].iter().find(|e| netspec::reads_id(e)) {
            return Err(refuse(
                &t.name,
                format!(
                    "`{e}` reads a token's `id` other than to bind a decision to its subject: the explorer merges states that differ only in ids"
                ),
            ));
        }
        match t.window {
            Some(WindowRule::Expiry { ths }) => constants.push(ths.0),
            Some(WindowRule::Creation { w }) => constants.push(w.0),
            None => {}
        }
    }
    constants.extend(properties.iter().flat_map(Property::constants));
    for i in &space.inputs {
        constants.push(i.draft.ttl.0);
        constants.push(i.age.0);
        for c in &i.classes {
            constants.push(c.lo.0);
            constants.push(c.hi.0);
        }
    }
    let quantum = constants.iter().fold(0, |g, c| gcd(g, *c)).max(1);
    let n = space.inputs.len() as i64;
    let per_quantum = n + 1;
    let step = quantum / per_quantum;
    if step == 0 {
        return Err(refuse(
            "-",
            format!("the quantum ({quantum} µs) is finer than its {per_quantum} grid points"),
        ));
    }
    let instants = instants(space, quantum, per_quantum, step)?;
    Ok(Grid {
        quantum,
        per_quantum,
        instants,
    })
}

/// Every grid instant of the space's arrival classes: `per_quantum` points `step` apart in
/// each quantum a class covers, sorted, once each; refused when there would be more than
/// [`GRID_INSTANTS_MAX`].
fn instants(
    space: &Space,
    quantum: i64,
    per_quantum: i64,
    step: i64,
) -> Result<Vec<Time>, VerifyError> {
    // Counted before any is made (outside review: `at = [[0, 1e9]]` filled memory until the
    // process aborted, before the state and time limits could apply).
    let wanted: i128 = space
        .inputs
        .iter()
        .flat_map(|i| &i.classes)
        .map(|c| ((c.hi.0 as i128 - c.lo.0 as i128) / quantum as i128 + 2) * per_quantum as i128)
        .sum();
    if wanted > GRID_INSTANTS_MAX as i128 {
        return Err(VerifyError::Timing {
            transition: "-".into(),
            why: format!(
                "the arrival ranges make about {wanted} grid instants (quantum {quantum} µs, {per_quantum} points each), more than {GRID_INSTANTS_MAX}: narrow the `at` ranges, or make the net's and space's time constants share a coarser quantum"
            ),
        });
    }
    let mut instants = Vec::new();
    for i in &space.inputs {
        for c in &i.classes {
            let mut m = c.lo.0 / quantum;
            while m * quantum <= c.hi.0 {
                for k in 0..per_quantum {
                    let x = m * quantum + k * step;
                    if x >= c.lo.0 && x <= c.hi.0 {
                        instants.push(Time(x));
                    }
                }
                m += 1;
            }
        }
    }
    instants.sort();
    instants.dedup();
    Ok(instants)
}

#[cfg(test)]
mod tests {
    /// Issue 18: `.expiry` was not seen as a read of time, and a guard
    /// `g.expiry > 41.4 && g.expiry < 41.45` made `never produced(X)` "hold" while a run in
    /// the input class produced X. Reads are found in the parsed expression, in any form.
    #[test]
    fn time_reads_are_found_and_payload_fields_named_t_are_not_confused() {
        use netspec::reads_time;
        assert!(reads_time("a.t - b.t <= 5.0"));
        assert!(reads_time("x.ttl > 3.0"));
        assert!(reads_time("g.expiry > 41.4 && g.expiry < 41.45"));
        assert!(reads_time("(g).expiry > 1.0"));
        assert!(reads_time("max(a.confidence, b . t) > 1.0"));
        assert!(reads_time("[g.expiry][0] > 1.0"));
        assert!(reads_time("{\"k\": g.ttl}.k > 1.0"));
        assert!(reads_time("this does not parse ((("));
        assert!(!reads_time("a.payload.track_id == b.payload.track_id"));
        assert!(!reads_time("a.payload.t == b.payload.ttl"));
        assert!(!reads_time("a.payload[\"t\"] > 1.0"));
        assert!(!reads_time("3.5 + 1.0 > 2.0"));
    }

    #[test]
    fn every_region_of_two_arrivals_has_a_grid_point() {
        // Two inputs, quantum 1: the grid has 3 points per quantum, so fractional orders
        // < , = , > are all there for each pair of integer parts.
        let q = 3;
        let pts: Vec<i64> = (0..6).collect();
        let classes = |a: i64, b: i64| ((a / q - b / q), (a % q).cmp(&(b % q)));
        let mut seen = std::collections::BTreeSet::new();
        for a in &pts {
            for b in &pts {
                seen.insert(classes(*a, *b));
            }
        }
        for d in -1..=1 {
            for o in [
                std::cmp::Ordering::Less,
                std::cmp::Ordering::Equal,
                std::cmp::Ordering::Greater,
            ] {
                assert!(seen.contains(&(d, o)), "{d} {o:?}");
            }
        }
    }
}
