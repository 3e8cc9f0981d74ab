//! What a store keeps of an input and of a call is canonical JSON: every line `draft_line`
//! and `Call::to_json` write is byte for byte the line a `serde_json::Value` prints (keys in
//! byte order at every level), so stores written before and after they stopped building a
//! `Value` compare equal on replay; and each reads back to what was written.

use netspec::{draft_line, parse_inputs, Call};
use std::sync::Arc;
use tbcspn::{Payload, Position, Span, Time, TokenDraft, TokenHead, Topic, Value};

fn canonical(line: &str) -> String {
    serde_json::from_str::<serde_json::Value>(line)
        .expect("json")
        .to_string()
}

fn pos(e_m: f64, n_m: f64, u_m: f64) -> Position {
    Position { e_m, n_m, u_m }
}

fn drafts() -> Vec<TokenDraft> {
    let nested = Value::Map(Arc::new(
        [
            (
                Arc::from("z"),
                Value::List(Arc::from(vec![Value::Int(-3), Value::Null])),
            ),
            (Arc::from("a"), Value::Pos(pos(1.5, -2.25, 0.0))),
        ]
        .into_iter()
        .collect(),
    ));
    let payloads = [
        vec![],
        vec![
            (
                Arc::from("track_id"),
                Value::Str(Arc::from("trk-\"17\"\n é")),
            ),
            (Arc::from("altitude_m"), Value::Float(120.0)),
            (Arc::from("speed_mps"), Value::Float(1e-7)),
            (Arc::from("remote_id"), Value::Bool(false)),
            (Arc::from("pos"), Value::Pos(pos(800.0, 2400.0, 120.0))),
        ],
        vec![
            (Arc::from("nested"), nested),
            (Arc::from("n"), Value::Int(i64::MIN)),
            (Arc::from("big"), Value::Float(1.7976931348623157e308)),
        ],
    ];
    let heads = [
        TokenHead::new(
            "RadarTrack",
            vec![Topic::new("sensor/radar")],
            "radar/coastal-1",
        ),
        TokenHead::new(
            "Authorisation",
            vec![
                Topic::new("supervisor/authorisation"),
                Topic {
                    name: Arc::from("a/weighted"),
                    relevance: 0.25,
                },
            ],
            "operator/lt.rossi",
        ),
        TokenHead::new("Bare", vec![], ""),
    ];
    let mut out = Vec::new();
    for (i, head) in heads.iter().enumerate() {
        for (j, p) in payloads.iter().enumerate() {
            out.push(TokenDraft {
                head: head.clone(),
                confidence: [0.72, 1.0, 0.0][(i + j) % 3],
                t: Time(9_800_000 + j as i64 * 1_000_000),
                ttl: Span([30_000_000, 500_000, 600_000_000][j]),
                payload: Payload::new(p.clone()),
            });
        }
    }
    out
}

#[test]
fn a_draft_line_is_canonical_and_reads_back_to_its_draft() {
    for d in drafts() {
        let at = Time(d.t.0 + 200_000);
        let line = draft_line(at, &d);
        assert_eq!(line, canonical(&line));
        let back = parse_inputs(&line)
            .pop()
            .expect("one line")
            .expect("parses");
        assert_eq!(back.at, at);
        let got = back.token.expect("a token");
        assert_eq!(
            (&got.head, got.confidence, got.t, got.ttl),
            (&d.head, d.confidence, d.t, d.ttl)
        );
        assert_eq!(got.payload, d.payload);
    }
}

#[test]
fn every_call_is_canonical_and_reads_back() {
    let mut calls: Vec<Call> = drafts()
        .into_iter()
        .flat_map(|d| {
            let at = d.t;
            [
                Call::Inject {
                    at,
                    draft: d.clone(),
                },
                Call::Publish { at, draft: d },
            ]
        })
        .collect();
    calls.push(Call::Advance { at: Time(-5) });
    calls.push(Call::Reject {
        at: Time(12_345_678),
        origin: "input 7".into(),
        reason: "bad \"line\"\t".into(),
    });
    for c in calls {
        let text = c.to_json();
        assert_eq!(text, canonical(&text));
        assert_eq!(Call::from_json(&text).expect("reads"), c);
    }
}

/// Lines share token heads by label, source and topics. Kept apart, not joined by a
/// separator: a label holding the separator does not pass for another label and source, so a
/// refused line is recorded under its own head (found by an outside reviewer).
#[test]
fn a_label_holding_a_separator_keeps_its_own_head() {
    let text = concat!(
        r#"{"at":1.0,"token":{"label":"A\u001fB","topics":["sensor/radar"],"source":"C","confidence":0.7,"ttl_s":30,"payload":{}}}"#,
        "\n",
        r#"{"at":1.0,"token":{"label":"A","topics":["sensor/radar"],"source":"B\u001fC","confidence":0.7,"ttl_s":30,"payload":{}}}"#,
    );
    let heads: Vec<(String, String)> = netspec::parse_inputs(text)
        .into_iter()
        .map(|e| {
            let d = e.expect("parses").token.expect("a token");
            (d.head.label().to_string(), d.head.source().to_string())
        })
        .collect();
    assert_eq!(
        heads,
        vec![
            ("A\u{1f}B".to_string(), "C".to_string()),
            ("A".to_string(), "B\u{1f}C".to_string())
        ]
    );
}

/// A key written twice in one object is read as its first value by some parsers and its last
/// by others, so the line says two things: refused with a reason, at any depth, and the
/// field names of the line itself too (found by an outside reviewer: `{"x":"\u202e","x":"ok"}`
/// made a clean token of a line that kept the bidi override).
#[test]
fn a_key_written_twice_makes_a_line_refused() {
    let token = |payload: &str| {
        format!(
            r#"{{"at":1.0,"token":{{"label":"R","topics":["sensor/radar"],"source":"r","confidence":0.7,"ttl_s":30,"payload":{payload}}}}}"#
        )
    };
    for (line, why) in [
        (token(r#"{"x":"\u202e","x":"ok"}"#), "written twice"),
        (token(r#"{"a":{"b":1,"b":2}}"#), "written twice"),
        (token(r#"{"a":[{"c":1},{"c":2,"c":3}]}"#), "written twice"),
        (r#"{"at":1.0,"at":2.0}"#.to_string(), "duplicate field"),
        (
            r#"{"at":1.0,"token":{"label":"R","label":"S","topics":[],"source":"r","confidence":0.7,"ttl_s":30}}"#.to_string(),
            "duplicate field",
        ),
    ] {
        let got = netspec::parse_inputs(&line);
        match &got[..] {
            [Err(e)] => assert!(e.message.contains(why), "{line}: {}", e.message),
            other => panic!("{line}: {other:?}"),
        }
    }
    // Distinct keys, at every depth, are read as before.
    let ok = token(r#"{"a":{"b":1,"c":[{"b":2}]},"pos":{"$pos":[1,2,3]},"n":null,"f":1.5}"#);
    let got = netspec::parse_inputs(&ok);
    assert!(matches!(&got[..], [Ok(e)] if e.token.is_some()), "{got:?}");
}

/// A line and its token are JSON objects: serde would read either from an array of its
/// fields in order too, so one line had two spellings (found by an outside reviewer: an
/// authorisation written `[at, [label, topics, …]]` was admitted as the object one).
#[test]
fn a_line_or_a_token_written_as_an_array_is_refused() {
    let object = r#"{"at":1.0,"token":{"label":"R","topics":["sensor/radar"],"source":"r","confidence":0.7,"ttl_s":30}}"#;
    assert!(matches!(&netspec::parse_inputs(object)[..], [Ok(e)] if e.token.is_some()));
    for line in [
        r#"[1.0,{"label":"R","topics":["sensor/radar"],"source":"r","confidence":0.7,"ttl_s":30}]"#,
        r#"{"at":1.0,"token":["R",["sensor/radar"],"r",0.7,null,30,{}]}"#,
        r#"[1.0,["R",["sensor/radar"],"r",0.7,null,30,{}]]"#,
        r#"[1.0]"#,
    ] {
        match &netspec::parse_inputs(line)[..] {
            [Err(e)] => assert!(
                e.message.contains("expected a JSON object"),
                "{line}: {}",
                e.message
            ),
            other => panic!("{line}: {other:?}"),
        }
    }
}
