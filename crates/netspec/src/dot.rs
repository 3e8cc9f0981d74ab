//! Graphviz rendering of a net: places as circles, transitions as boxes labelled with their
//! guard and window, read arcs dashed, inhibitor arcs ending in a circle.

use crate::NetSpec;
use std::fmt::Write;
use tbcspn::{InhibitorScope, WindowRule};

/// Text as a DOT string holds it; a control or invisible character (a guard's string
/// literal may hold one) is written as its code, `\u{202e}`, so that neither a terminal nor
/// a renderer shows something other than the net says.
fn esc(s: &str) -> String {
    // The escape of an unprintable character (`\u{202e}`) is then itself escaped for DOT.
    let s = tbcspn::escape_unprintable(s, true);
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '\\' => out.push_str("\\\\"),
            '"' => out.push_str("\\\""),
            '\n' => out.push_str("\\n"),
            c => out.push(c),
        }
    }
    out
}

pub fn to_dot(spec: &NetSpec) -> String {
    let mut o = String::new();
    let _ = writeln!(o, "digraph \"{}\" {{", esc(&spec.name));
    let _ = writeln!(
        o,
        "  rankdir=LR;\n  node [fontname=\"Helvetica\" fontsize=10];"
    );
    for p in &spec.places {
        let topics: Vec<&str> = p.topics.iter().map(|(t, _)| t.as_str()).collect();
        let label = if topics.is_empty() {
            p.name.clone()
        } else {
            format!("{}\n[{}]", p.name, topics.join(", "))
        };
        let _ = writeln!(
            o,
            "  \"p:{}\" [shape=circle label=\"{}\"];",
            esc(&p.name),
            esc(&label)
        );
    }
    for t in &spec.transitions {
        let mut label = t.name.clone();
        match t.window {
            Some(WindowRule::Expiry { ths }) => {
                label.push_str(&format!("\nwindow |Δexpiry| ≤ {ths}"))
            }
            Some(WindowRule::Creation { w }) => label.push_str(&format!("\nwindow Δt ≤ {w}")),
            None => {}
        }
        if let Some(g) = &t.guard {
            let g: String = g.split_whitespace().collect::<Vec<_>>().join(" ");
            let short = if g.chars().count() > 60 {
                format!("{}…", g.chars().take(60).collect::<String>())
            } else {
                g
            };
            label.push_str(&format!("\n[{short}]"));
        }
        let _ = writeln!(
            o,
            "  \"t:{}\" [shape=box style=filled fillcolor=\"#e8eef7\" label=\"{}\"];",
            esc(&t.name),
            esc(&label)
        );
        for a in &t.inputs {
            let m = if a.multiplicity > 1 {
                format!("{} ×{}", a.var, a.multiplicity)
            } else {
                a.var.clone()
            };
            let _ = writeln!(
                o,
                "  \"p:{}\" -> \"t:{}\" [label=\"{}\"];",
                esc(&a.place),
                esc(&t.name),
                esc(&m)
            );
        }
        for a in &t.reads {
            let _ = writeln!(
                o,
                "  \"p:{}\" -> \"t:{}\" [style=dashed dir=none label=\"{} (read)\"];",
                esc(&a.place),
                esc(&t.name),
                esc(&a.var)
            );
        }
        for inh in &t.inhibitors {
            let p = &inh.place;
            let l = match inh.scope {
                InhibitorScope::Any => "inhibit",
                InhibitorScope::Window => "inhibit in window",
            };
            let l = match &inh.when {
                Some((_, when)) => format!("{l} if {}", esc(when)),
                None => l.to_string(),
            };
            let _ = writeln!(
                o,
                "  \"p:{}\" -> \"t:{}\" [arrowhead=odot color=\"#b03030\" label=\"{l}\"];",
                esc(p),
                esc(&t.name)
            );
        }
        for out in &t.outputs {
            let _ = writeln!(
                o,
                "  \"t:{}\" -> \"p:{}\" [label=\"{}\"];",
                esc(&t.name),
                esc(&out.place),
                esc(&out.label)
            );
        }
    }
    o.push_str("}\n");
    o
}

#[cfg(test)]
mod tests {
    /// What the loader lets through is printable; the drawing escapes anything that is not
    /// all the same, as its code.
    #[test]
    fn dot_text_escapes_quotes_newlines_and_unprintable_characters() {
        assert_eq!(
            super::esc("a\u{202e}b\"c\nd\u{1b}"),
            "a\\\\u{202e}b\\\"c\\nd\\\\u{1b}"
        );
    }
}
