//! The net's structure, untimed and uncoloured: its incidence matrix, its P- and
//! T-invariants, and PNML (ISO/IEC 15909-2) for other Petri-net tools.
//!
//! The underlying place/transition net has one arc per input arc (weight = multiplicity),
//! one per output, and a read arc as the pair consume + produce (the standard encoding of a
//! test arc in a P/T net; it leaves the incidence unchanged). Inhibitor arcs are not part of
//! P/T nets: PNML gets them as `toolspecific` entries, which tools that do not know them
//! ignore, and the invariants (which inhibitors cannot break: they only remove behaviour)
//! are computed without them. Topic-fed places are sources: their tokens come from outside.

use netspec::NetSpec;
use serde::Serialize;

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Structure {
    pub places: Vec<String>,
    pub transitions: Vec<String>,
    /// `incidence[p][t]`: tokens transition `t` puts into place `p` minus those it takes.
    pub incidence: Vec<Vec<i64>>,
    /// Minimal semi-positive P-invariants: weights `y ≥ 0` with `yᵀ C = 0`.
    pub p_invariants: Vec<Vec<i64>>,
    /// Minimal semi-positive T-invariants: firing counts `x ≥ 0` with `C x = 0`.
    pub t_invariants: Vec<Vec<i64>>,
}

pub fn incidence(spec: &NetSpec) -> Vec<Vec<i64>> {
    let pi = |name: &str| spec.places.iter().position(|p| p.name == name);
    let mut c = vec![vec![0i64; spec.transitions.len()]; spec.places.len()];
    for (j, t) in spec.transitions.iter().enumerate() {
        for a in &t.inputs {
            if let Some(i) = pi(&a.place) {
                c[i][j] -= a.multiplicity as i64;
            }
        }
        for o in &t.outputs {
            if let Some(i) = pi(&o.place) {
                c[i][j] += 1;
            }
        }
    }
    c
}

fn gcd(a: i64, b: i64) -> i64 {
    if b == 0 {
        a.abs()
    } else {
        gcd(b, a % b)
    }
}

/// Minimal semi-positive solutions of `yᵀ A = 0` (rows of `a` are the unknowns), by the
/// Farkas (Fourier–Motzkin) algorithm: start from `[A | I]`, cancel one column at a time by
/// positive combinations of rows of opposite sign, keep the rows whose support is minimal.
/// `rows_max` bounds the intermediate rows (the algorithm is exponential in the worst case).
fn farkas(a: &[Vec<i64>], rows_max: usize) -> Vec<Vec<i64>> {
    let n = a.len();
    let m = a.first().map_or(0, Vec::len);
    let mut rows: Vec<(Vec<i64>, Vec<i64>)> = (0..n)
        .map(|i| {
            let mut e = vec![0; n];
            e[i] = 1;
            (a[i].clone(), e)
        })
        .collect();
    for col in 0..m {
        let mut next: Vec<(Vec<i64>, Vec<i64>)> =
            rows.iter().filter(|r| r.0[col] == 0).cloned().collect();
        let pos: Vec<&(Vec<i64>, Vec<i64>)> = rows.iter().filter(|r| r.0[col] > 0).collect();
        let neg: Vec<&(Vec<i64>, Vec<i64>)> = rows.iter().filter(|r| r.0[col] < 0).collect();
        for p in &pos {
            for q in &neg {
                let (x, y) = (-q.0[col], p.0[col]);
                let mut l: Vec<i64> = p.0.iter().zip(&q.0).map(|(a, b)| x * a + y * b).collect();
                let mut r: Vec<i64> = p.1.iter().zip(&q.1).map(|(a, b)| x * a + y * b).collect();
                let g = l.iter().chain(&r).fold(0, |g, v| gcd(g, *v)).max(1);
                l.iter_mut().for_each(|v| *v /= g);
                r.iter_mut().for_each(|v| *v /= g);
                next.push((l, r));
                if next.len() > rows_max {
                    return Vec::new();
                }
            }
        }
        // Keep minimal supports only.
        let support = |v: &[i64]| -> Vec<usize> {
            v.iter()
                .enumerate()
                .filter(|(_, x)| **x != 0)
                .map(|(i, _)| i)
                .collect()
        };
        let sup: Vec<Vec<usize>> = next.iter().map(|r| support(&r.1)).collect();
        let keep: Vec<bool> = (0..next.len())
            .map(|i| {
                !(0..next.len()).any(|j| {
                    j != i
                        && sup[j].len() < sup[i].len()
                        && sup[j].iter().all(|x| sup[i].contains(x))
                        || (j < i && sup[j] == sup[i])
                })
            })
            .collect();
        rows = next
            .into_iter()
            .zip(keep)
            .filter(|(_, k)| *k)
            .map(|(r, _)| r)
            .collect();
    }
    let mut out: Vec<Vec<i64>> = rows.into_iter().map(|r| r.1).collect();
    out.sort();
    out
}

pub fn structure(spec: &NetSpec) -> Structure {
    let c = incidence(spec);
    let ct: Vec<Vec<i64>> = (0..spec.transitions.len())
        .map(|j| c.iter().map(|row| row[j]).collect())
        .collect();
    Structure {
        places: spec.places.iter().map(|p| p.name.clone()).collect(),
        transitions: spec.transitions.iter().map(|t| t.name.clone()).collect(),
        p_invariants: farkas(&c, 20_000),
        t_invariants: farkas(&ct, 20_000),
        incidence: c,
    }
}

fn xml(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// The net as PNML 2009 (P/T net type).
pub fn to_pnml(spec: &NetSpec) -> String {
    let mut s = String::new();
    s.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    s.push_str("<pnml xmlns=\"http://www.pnml.org/version-2009/grammar/pnml\">\n");
    s.push_str(&format!(
        "  <net id=\"{}\" type=\"http://www.pnml.org/version-2009/grammar/ptnet\">\n    <name><text>{}</text></name>\n    <page id=\"page0\">\n",
        xml(&spec.name),
        xml(&spec.name)
    ));
    for p in &spec.places {
        s.push_str(&format!(
            "      <place id=\"p.{0}\"><name><text>{0}</text></name></place>\n",
            xml(&p.name)
        ));
    }
    // One arc per (source, target), its weight the sum: two outputs into one place are one
    // arc of weight 2, which every P/T tool reads the same way.
    let mut arcs: Vec<((String, String), u32)> = Vec::new();
    let mut add = |from: String, to: String, w: u32| match arcs
        .iter_mut()
        .find(|(k, _)| k.0 == from && k.1 == to)
    {
        Some((_, x)) => *x += w,
        None => arcs.push(((from, to), w)),
    };
    for t in &spec.transitions {
        s.push_str(&format!(
            "      <transition id=\"t.{0}\"><name><text>{0}</text></name>",
            xml(&t.name)
        ));
        for i in &t.inhibitors {
            s.push_str(&format!(
                "<toolspecific tool=\"guarded-swarms\" version=\"1\"><inhibitor place=\"p.{}\" scope=\"{:?}\"/></toolspecific>",
                xml(&i.place),
                i.scope
            ));
        }
        s.push_str("</transition>\n");
        let tid = format!("t.{}", xml(&t.name));
        for a in &t.inputs {
            add(format!("p.{}", xml(&a.place)), tid.clone(), a.multiplicity);
        }
        for r in &t.reads {
            add(format!("p.{}", xml(&r.place)), tid.clone(), 1);
            add(tid.clone(), format!("p.{}", xml(&r.place)), 1);
        }
        for o in &t.outputs {
            add(tid.clone(), format!("p.{}", xml(&o.place)), 1);
        }
    }
    for (k, ((from, to), w)) in arcs.iter().enumerate() {
        s.push_str(&format!(
            "      <arc id=\"a{}\" source=\"{from}\" target=\"{to}\"><inscription><text>{w}</text></inscription></arc>\n",
            k + 1
        ));
    }
    s.push_str("    </page>\n  </net>\n</pnml>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn farkas_finds_the_invariants_of_a_cycle() {
        // p0 -t0-> p1 -t1-> p0: one P-invariant (p0 + p1), one T-invariant (t0 + t1).
        let c = vec![vec![-1, 1], vec![1, -1]];
        assert_eq!(farkas(&c, 100), vec![vec![1, 1]]);
        let ct = vec![vec![-1, 1], vec![1, -1]];
        assert_eq!(farkas(&ct, 100), vec![vec![1, 1]]);
        // A source transition: nothing is conserved.
        let c = vec![vec![1]];
        assert!(farkas(&c, 100).is_empty());
    }
}
