//! A net changed mid-run (issue 26, the engine's part): the coastal net's t3 window narrowed
//! between the radar report and the RF report. The PossibleUAV alive across the change keeps
//! its identity and expiry and is searched again under the new window: narrowed to 2 s it
//! still fires with the RF link (spread 1.5 s), narrowed to 1 s it does not; the change is an
//! event of the record between the events before and after it, and the same inputs with the
//! same change at the same instant give the same event stream.

use tbcspn::{Config, Engine, EventBody, Time};

const COASTAL: &str = include_str!("../../../nets/coastal.toml");
const NOMINAL: &str = include_str!("../../../scenarios/coastal/nominal.jsonl");

/// The coastal net with t3's expiry window at `ths_s`.
fn narrowed(ths_s: f64) -> netspec::NetSpec {
    let text = COASTAL.replacen(
        "window = { rule = \"expiry\", ths_s = 5.0 }",
        &format!("window = {{ rule = \"expiry\", ths_s = {ths_s:?} }}"),
        1,
    );
    assert_ne!(text, COASTAL, "t3's window is where the test expects it");
    netspec::parse_net("nets/coastal.toml", &text).expect("the changed net")
}

/// The case study's inputs, with the net changed to `change` just before the first input
/// at or after `at_s`; the record's events as JSON lines.
fn run(change: Option<(f64, &netspec::NetSpec)>) -> (Engine, Vec<String>) {
    let spec = netspec::parse_net("nets/coastal.toml", COASTAL).expect("coastal");
    let mut e = Engine::new(spec.build().expect("net"), Config::default());
    let mut changed = false;
    let mut out = Vec::new();
    for item in netspec::parse_inputs(NOMINAL) {
        if let (Some((at_s, new)), Ok(ev)) = (change, &item) {
            if !changed && ev.at >= Time::from_secs_f64(at_s).expect("time") {
                e.advance(Time::from_secs_f64(at_s).expect("time"))
                    .expect("advance");
                e.change_net(new.build().expect("net"));
                changed = true;
            }
        }
        let now = e.now();
        let _ = netspec::Call::for_input(&item, now, "test").feed(&mut e, "test");
        out.extend(
            e.take_events()
                .iter()
                .map(|ev| serde_json::to_string(ev).expect("json")),
        );
    }
    (e, out)
}

/// The coastal net after the case study's first `n` input lines (their events taken).
fn after_inputs(n: usize) -> Engine {
    let spec = netspec::parse_net("nets/coastal.toml", COASTAL).expect("coastal");
    let mut e = Engine::new(spec.build().expect("net"), Config::default());
    for item in netspec::parse_inputs(NOMINAL).into_iter().take(n) {
        let now = e.now();
        let _ = netspec::Call::for_input(&item, now, "test").feed(&mut e, "test");
    }
    e.take_events();
    e
}

fn firings_of(events: &[String], transition: &str) -> usize {
    events
        .iter()
        .filter(|e| {
            e.contains(&format!("\"transition\":\"{transition}\""))
                && e.contains("\"kind\":\"fired\"")
        })
        .count()
}

#[test]
fn a_window_narrowed_mid_run_rules_the_tokens_alive_across_it_and_replays_identically() {
    let (_, before) = run(None);
    assert_eq!(
        firings_of(&before, "t3_candidate_target"),
        1,
        "the unchanged net forms it"
    );
    for (ths, forms) in [(2.0, 1), (1.0, 0)] {
        let new = narrowed(ths);
        let (e, events) = run(Some((11.0, &new)));
        assert_eq!(e.net_version(), 1);
        let at = events
            .iter()
            .position(|l| l.contains("\"kind\":\"net_changed\""))
            .expect("the change is in the record");
        // The PossibleUAV of the 10 s radar report came across with its identity.
        assert!(events[at].contains("\"carried\":"), "{}", events[at]);
        assert!(events[..at].iter().any(|l| l.contains("\"PossibleUAV\"")));
        let fired_after: Vec<&String> = events[at..]
            .iter()
            .filter(|l| {
                l.contains("\"transition\":\"t3_candidate_target\"")
                    && l.contains("\"kind\":\"fired\"")
            })
            .collect();
        assert_eq!(fired_after.len(), forms, "t3 under a {ths} s window");
        if let Some(f) = fired_after.first() {
            // It bound the token made before the change: #2, the PossibleUAV.
            assert!(f.contains("\"token\":2,\"label\":\"PossibleUAV\""), "{f}");
            assert!(f.contains("\"bound\":2.0"), "under the new window: {f}");
        }
        let (_, again) = run(Some((11.0, &new)));
        assert_eq!(again, events, "the same inputs and change, the same record");
    }
}

#[test]
fn tokens_of_a_place_the_new_net_lacks_leave_named_in_the_change() {
    let mut e = after_inputs(2);
    let live_before: Vec<u64> = e.live().map(|(_, t)| t.id().0).collect();
    assert!(!live_before.is_empty());
    // Rename the radar place (and every reference to it): its tokens have nowhere to go.
    let text = COASTAL.replace("radar_obs", "radar_reports");
    let new = netspec::parse_net("nets/coastal.toml", &text).expect("renamed");
    e.change_net(new.build().expect("net"));
    let events = e.take_events();
    let Some(EventBody::NetChanged {
        left,
        carried,
        version,
        ..
    }) = events.first().map(|e| &e.body)
    else {
        panic!("{events:?}");
    };
    assert_eq!(*version, 1);
    assert!(
        left.iter().all(|(_, p)| &**p == "radar_obs") && !left.is_empty(),
        "{left:?}"
    );
    assert_eq!(*carried as usize + left.len(), live_before.len());
    let live_after: Vec<u64> = e.live().map(|(_, t)| t.id().0).collect();
    assert!(live_after.iter().all(|id| live_before.contains(id)));
}

#[test]
fn a_token_never_admitted_by_the_gate_does_not_stay_in_a_place_a_change_makes_an_authority_place() {
    let mut e = after_inputs(3);
    let radar: Vec<u64> = e.tokens_in("radar_obs").iter().map(|t| t.id().0).collect();
    assert!(
        !radar.is_empty(),
        "the boat's radar report waits in radar_obs"
    );
    // The new net declares radar_obs an authority place (and drops t1, which took radar
    // reports without binding them as decisions, which the net format refuses): what is in
    // it entered without the gate, and leaves rather than become a decision.
    let t1 = COASTAL
        .find("[[transition]]\nname = \"t1_radar_suspicious\"")
        .expect("t1");
    let t2 = COASTAL
        .find("[[transition]]\nname = \"t2_rf_suspicious\"")
        .expect("t2");
    let text = format!(
        "{}{}\n[[authority]]\nplace = \"radar_obs\"\nsubjects = [\"confirmed_threat\"]\nposition = \"pos\"\nlabel = \"RadarTrack\"\n",
        &COASTAL[..t1],
        &COASTAL[t2..]
    );
    let new = netspec::parse_net("nets/coastal.toml", &text).expect("the changed net");
    e.change_net(new.build().expect("net"));
    let events = e.take_events();
    let Some(EventBody::NetChanged { left, .. }) = events.first().map(|e| &e.body) else {
        panic!("{events:?}");
    };
    let gone: Vec<u64> = left
        .iter()
        .filter(|(_, p)| &**p == "radar_obs")
        .map(|(t, _)| t.0)
        .collect();
    assert_eq!(gone, radar);
    assert!(e.tokens_in("radar_obs").is_empty());
}

/// The inspector's edits rewrite only what they name: the guard of t3 narrowed, the
/// CandidateTarget's lifetime and a payload expression changed, every other line of the
/// file (comments included) as it was; an unknown transition or output is a typed error.
#[test]
fn an_inspector_edit_changes_only_the_lines_it_names() {
    use netspec::edit::{apply, EditError, OutputEdit, TransitionEdit};
    let text = include_str!("../../../nets/coastal.toml");
    let t3 = "angle_diff(bearing_deg(u.payload.pos), l.payload.bearing_deg) <= 10.0 && noisy_or(u.confidence, l.confidence) >= 0.8";
    let edit = TransitionEdit {
        transition: "t3_candidate_target".into(),
        guard: Some(t3.into()),
        outputs: vec![OutputEdit {
            ttl_s: Some(15.0),
            payload: [(
                "target".to_string(),
                "\"C-\" + u.payload.track_id".to_string(),
            )]
            .into(),
            ..OutputEdit::default()
        }],
    };
    let after = apply(text, &edit).expect("applies");
    let changed: Vec<(&str, &str)> = text
        .lines()
        .zip(after.lines())
        .filter(|(a, b)| a != b)
        .collect();
    assert_eq!(text.lines().count(), after.lines().count());
    assert_eq!(changed.len(), 3, "{changed:#?}");
    assert!(changed[0].1.contains("<= 10.0"), "{changed:?}");
    assert_eq!(changed[1].1, "ttl_s = 15.0");
    assert!(
        changed[2].1.contains(r#""C-" + u.payload.track_id"#),
        "{changed:?}"
    );
    let spec = netspec::parse_net("edited.toml", &after).expect("compiles");
    let t = spec
        .transitions
        .iter()
        .find(|t| t.name == "t3_candidate_target")
        .expect("t3");
    assert_eq!(t.guard.as_deref(), Some(t3));
    assert_eq!(
        apply(
            text,
            &TransitionEdit {
                transition: "t99".into(),
                ..TransitionEdit::default()
            }
        ),
        Err(EditError::NoTransition("t99".into()))
    );
    let too_far = TransitionEdit {
        transition: "t3_candidate_target".into(),
        outputs: vec![OutputEdit::default(), OutputEdit::default()],
        ..TransitionEdit::default()
    };
    assert_eq!(
        apply(text, &too_far),
        Err(EditError::NoOutput {
            index: 1,
            outputs: 1
        })
    );
}

/// An outside review carried a radar token of 10^9 s through a change to a net whose radar
/// place lives 600 s at most: it stayed on TAK for decades. A carried token passes the new
/// place's door as if it had just arrived; one it refuses leaves, named in the change.
#[test]
fn a_token_the_new_place_would_refuse_at_its_door_leaves_named_in_the_change() {
    let uncapped = COASTAL.replace("ttl_max_s = 600.0\n", "");
    assert_ne!(uncapped, COASTAL);
    let old = netspec::parse_net("old.toml", &uncapped).expect("uncapped");
    let mut e = Engine::new(old.build().expect("net"), Config::default());
    let line = |id: &str, ttl: f64| {
        format!(
            r#"{{"at": 1.0, "token": {{"label": "RadarTrack", "topics": ["sensor/radar"], "source": "radar/coastal-1", "confidence": 0.3, "ttl_s": {ttl}, "payload": {{"track_id": "{id}", "altitude_m": 1.0, "speed_mps": 1.0, "pos": {{"$pos": [1.0, 1.0, 1.0]}}}}}}}}"#
        )
    };
    for item in netspec::parse_inputs(&[line("flood", 1e9), line("ok", 30.0)].join("\n")) {
        let now = e.now();
        let _ = netspec::Call::for_input(&item, now, "test").feed(&mut e, "test");
    }
    assert_eq!(e.tokens_in("radar_obs").len(), 2, "the old net takes both");
    let long = e
        .tokens_in("radar_obs")
        .into_iter()
        .find(|t| t.ttl().as_secs_f64() > 600.0)
        .expect("the long one");
    e.take_events();
    let capped = netspec::parse_net("nets/coastal.toml", COASTAL).expect("capped");
    e.change_net(capped.build().expect("net"));
    let events = e.take_events();
    let Some(EventBody::NetChanged { left, carried, .. }) = events.first().map(|e| &e.body) else {
        panic!("{events:?}");
    };
    assert_eq!(left.as_slice(), [(long.id(), "radar_obs".into())]);
    assert_eq!(*carried, 1);
    assert_eq!(e.tokens_in("radar_obs").len(), 1);
}
