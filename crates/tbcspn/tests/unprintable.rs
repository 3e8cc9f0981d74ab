//! The fast check of names and values for unprintable characters (ASCII a byte at a time,
//! the rest char by char) refuses exactly what the char-by-char rule refuses.

use proptest::prelude::*;
use tbcspn::{has_unprintable, is_unprintable};

proptest! {
    #![proptest_config(ProptestConfig::with_cases(5000))]
    #[test]
    fn the_fast_check_is_the_rule(s in any::<String>()) {
        prop_assert_eq!(has_unprintable(&s), s.chars().any(is_unprintable));
    }

    #[test]
    fn ascii_with_one_character_of_any_kind(prefix in "[ -~]{0,40}", c in any::<char>(), suffix in "[ -~]{0,40}") {
        let s = format!("{prefix}{c}{suffix}");
        prop_assert_eq!(has_unprintable(&s), is_unprintable(c));
    }
}

#[test]
fn every_ascii_byte_and_the_invisible_ones() {
    for b in 0u8..=0x7f {
        let s = format!("abc{}def", b as char);
        assert_eq!(has_unprintable(&s), b < 0x20 || b == 0x7f, "byte {b:#x}");
    }
    for c in [
        '\u{0085}', '\u{00AD}', '\u{200B}', '\u{202E}', '\u{2066}', '\u{FEFF}',
    ] {
        assert!(has_unprintable(&format!("radar{c}1")), "{c:?}");
    }
    // Default-ignorable ones an outside reviewer got through the earlier list: a tag, a
    // variation selector, the combining grapheme joiner, the Hangul fillers.
    for c in [
        '\u{E0001}',
        '\u{E007F}',
        '\u{FE0F}',
        '\u{E0100}',
        '\u{034F}',
        '\u{115F}',
        '\u{3164}',
        '\u{FFA0}',
        '\u{180B}',
    ] {
        assert!(has_unprintable(&format!("radar{c}1")), "{c:?}");
    }
    assert!(!has_unprintable("Zürich ✈ radar/1"));
}

/// A head's check is made once, when it is made, and every draft that shares it is refused
/// for what its head holds, before and after a good draft with another head.
#[test]
fn a_heads_verdict_is_kept_with_it_and_every_draft_sharing_it_is_refused() {
    use std::sync::Arc;
    use tbcspn::{DraftProblem, Payload, Span, Time, TokenDraft, TokenHead, Topic};
    let draft = |head: &Arc<TokenHead>| TokenDraft {
        head: head.clone(),
        confidence: 0.5,
        t: Time::ZERO,
        ttl: Span::from_secs_f64(1.0).expect("finite"),
        payload: Payload::new(Vec::new()),
    };
    let weighted = |r: f64| {
        vec![Topic {
            name: Arc::from("radar"),
            relevance: r,
        }]
    };
    let field = |f: &str| DraftProblem::ControlCharacter { field: f.into() };
    let cases = [
        (
            TokenHead::new("", weighted(1.0), "s"),
            DraftProblem::EmptyLabel,
        ),
        (
            TokenHead::new("L", weighted(1.5), "s"),
            DraftProblem::RelevanceOutOfRange {
                topic: "radar".into(),
            },
        ),
        (
            TokenHead::new("L", weighted(f64::NAN), "s"),
            DraftProblem::RelevanceOutOfRange {
                topic: "radar".into(),
            },
        ),
        (
            TokenHead::new("L\u{202E}", weighted(1.0), "s"),
            field("the label"),
        ),
        (
            TokenHead::new("L", weighted(1.0), "s\n"),
            field("the source"),
        ),
        (
            TokenHead::new("L", vec![Topic::new("ra\u{200B}dar")], "s"),
            field("a topic"),
        ),
    ];
    let good = TokenHead::new("L", weighted(1.0), "s");
    assert_eq!(good.fault(), None);
    for (head, problem) in &cases {
        assert_eq!(head.fault(), Some(problem));
        for _ in 0..3 {
            assert_eq!(draft(head).check(), Err(problem.clone()));
            assert_eq!(draft(&good).check(), Ok(()));
        }
    }
    // A draft's own faults still come first, as before the head's verdict was kept.
    let mut d = draft(&cases[0].0);
    d.confidence = 2.0;
    assert_eq!(
        d.check(),
        Err(DraftProblem::ConfidenceOutOfRange { confidence: 2.0 })
    );
}

/// A third outside review: a 200,000-byte track id was taken in and became a 400 KB event
/// on every TAK client, and a 20 MB string entered a sensor place. Text from outside is
/// bounded where every draft is checked: 4096 bytes in one label, source, topic, field name
/// or string value, at any depth.
#[test]
fn text_from_outside_longer_than_the_bound_is_refused_wherever_it_is() {
    use std::sync::Arc;
    use tbcspn::{
        DraftProblem, Payload, Span, Time, TokenDraft, TokenHead, Topic, Value, TEXT_MAX,
    };
    let draft = |label: &str, topic: &str, payload: Vec<(&str, Value)>| TokenDraft {
        head: TokenHead::new(label, vec![Topic::new(topic)], "radar/coastal-1"),
        confidence: 0.5,
        t: Time::ZERO,
        ttl: Span::from_secs_f64(30.0).expect("finite"),
        payload: Payload::new(
            payload
                .into_iter()
                .map(|(k, v)| (Arc::from(k), v))
                .collect(),
        ),
    };
    let at_bound = "x".repeat(TEXT_MAX);
    let over = "x".repeat(TEXT_MAX + 1);
    let too_long = |d: TokenDraft| matches!(d.check(), Err(DraftProblem::TextTooLong { .. }));
    assert!(draft(
        "R",
        "sensor/radar",
        vec![("track_id", Value::str(&at_bound))]
    )
    .check()
    .is_ok());
    assert!(too_long(draft(
        "R",
        "sensor/radar",
        vec![("track_id", Value::str(&over))]
    )));
    assert!(too_long(draft(&over, "sensor/radar", vec![])));
    assert!(too_long(draft("R", &over, vec![])));
    assert!(too_long(draft(
        "R",
        "sensor/radar",
        vec![(over.as_str(), Value::Int(1))]
    )));
    let nested = Value::List(vec![Value::Int(1), Value::str(&over)].into());
    assert!(too_long(draft("R", "sensor/radar", vec![("ids", nested)])));
}
