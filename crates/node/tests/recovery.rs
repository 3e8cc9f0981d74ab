//! Recorded runs replay exactly; a node recovers from its store and dispatches each mission
//! exactly once (the kill test is `crates/gswarm/tests/crash.rs`).

mod common;
use common::case_study_seed;

use node::{kind, record_run, replay, NetSource, Node, NodeError};
use std::path::Path;
use store::Store;
use tbcspn::Config;
use testkit::records;

fn coastal() -> NetSource<'static> {
    NetSource {
        file: "nets/coastal.toml",
        text: scenario::COASTAL_NET,
        without_windows: false,
    }
}

fn nominal() -> &'static str {
    scenario::builtin("nominal").expect("nominal").inputs
}

#[test]
fn a_recorded_run_replays_identically_and_a_different_history_is_caught() {
    let d = testkit::scratch("gs-node", "replay");
    let spec = scenario::coastal_net().expect("net");
    let out = scenario::run(&spec, nominal(), Config::default()).expect("runs");
    let db = d.join("run.db");
    record_run(
        &db,
        coastal(),
        Some(scenario::REGISTRY),
        &scenario::deployment(),
        &Config::default(),
        &out,
    )
    .expect("recorded");
    let all = Store::read(&db)
        .expect("open")
        .entries(None)
        .expect("entries");
    assert!(
        all.windows(2).all(|w| w[0].t_us <= w[1].t_us),
        "the store is one time line"
    );
    assert!(all.iter().any(|e| e.kind == kind::SAFETY) || out.safety.is_empty());
    let r = replay(&Store::read(&db).expect("open")).expect("identical");
    assert_eq!(r.events as usize, out.record.events().len());
    assert_eq!(r.record.tokens_labelled("InterceptMission").len(), 1);
    // A record whose firings came from another net (the civilian inhibitor removed) under
    // this net's name: the chain is sound, the replay is not.
    let altered = scenario::COASTAL_NET.replace(
        "inhibitors = [{ place = \"civilian_traffic\", scope = \"window\" }]\n",
        "",
    );
    let other = netspec::parse_net("x", &altered).expect("net");
    let conflicting = scenario::builtin("conflicting")
        .expect("conflicting")
        .inputs;
    let out = scenario::run(&other, conflicting, Config::default()).expect("runs");
    let db = d.join("other.db");
    record_run(
        &db,
        coastal(),
        None,
        &scenario::deployment(),
        &Config::default(),
        &out,
    )
    .expect("recorded");
    assert!(store::verify(&db, &store::Anchors::default()).is_ok());
    match replay(&Store::read(&db).expect("open")) {
        Err(NodeError::Diverged(div)) => assert!(div.seq > 0, "{div}"),
        other => panic!("expected a divergence, got {other:?}"),
    }
}

fn lines(text: &str) -> Vec<String> {
    text.lines().map(str::to_string).collect()
}

/// A node created as the case study's deployment, which its signed authorisations are for.
fn start(
    path: &Path,
    file: &str,
    net: &str,
    registry: &str,
    deliver: node::Deliver,
) -> Result<(Node, node::Recovery), NodeError> {
    Node::start_as(
        path,
        file,
        net,
        registry,
        Some(&scenario::deployment()),
        deliver,
    )
}

fn acked() -> node::Deliver {
    Box::new(|_, _, _| true)
}

/// A node of the case study's net and registry whose deliveries all succeed.
fn coastal_node(path: &Path) -> Result<(Node, node::Recovery), NodeError> {
    start(
        path,
        "nets/coastal.toml",
        scenario::COASTAL_NET,
        scenario::REGISTRY,
        acked(),
    )
}

#[test]
fn a_restarted_node_resumes_and_ends_as_an_uninterrupted_one() {
    let d = testkit::scratch("gs-node", "resume");
    let input = lines(nominal());
    let whole = d.join("whole.db");
    let (mut n, _) = coastal_node(&whole).expect("node");
    for l in &input {
        n.feed(l).expect("fed");
    }
    drop(n);
    let cut = d.join("cut.db");
    let (mut n, rec) = coastal_node(&cut).expect("node");
    assert_eq!(rec.inputs, 0);
    for l in &input[..3] {
        n.feed(l).expect("fed");
    }
    drop(n);
    let (mut n, rec) = coastal_node(&cut).expect("restarts");
    assert_eq!(rec.inputs, 3);
    for l in &input[rec.inputs as usize..] {
        n.feed(l).expect("fed");
    }
    drop(n);
    assert_eq!(
        records::bodies(&cut, kind::ENGINE),
        records::bodies(&whole, kind::ENGINE)
    );
    assert_eq!(
        (
            records::count(&cut, Some(kind::DISPATCH)),
            records::count(&cut, Some(kind::ACK))
        ),
        (1, 1)
    );
    assert!(store::verify(&cut, &store::Anchors::default()).is_ok());
    // Another net on this store is refused.
    let other = scenario::COASTAL_NET.replace("ths_s = 5.0", "ths_s = 6.0");
    assert!(matches!(
        start(
            &cut,
            "nets/coastal.toml",
            &other,
            scenario::REGISTRY,
            acked()
        ),
        Err(NodeError::NetChanged { .. })
    ));
}

#[test]
fn an_unacknowledged_dispatch_is_delivered_again_never_dispatched_twice() {
    let d = testkit::scratch("gs-node", "ack");
    let db = d.join("n.db");
    let (mut n, _) = start(
        &db,
        "nets/coastal.toml",
        scenario::COASTAL_NET,
        scenario::REGISTRY,
        Box::new(|_, _, _| false),
    )
    .expect("node");
    for l in lines(nominal()) {
        n.feed(&l).expect("fed");
    }
    drop(n);
    assert_eq!(
        (
            records::count(&db, Some(kind::DISPATCH)),
            records::count(&db, Some(kind::ACK))
        ),
        (1, 0)
    );
    let delivered = std::rc::Rc::new(std::cell::RefCell::new(Vec::new()));
    let seen = delivered.clone();
    let (_, rec) = start(
        &db,
        "nets/coastal.toml",
        scenario::COASTAL_NET,
        scenario::REGISTRY,
        Box::new(move |id, _, _| {
            seen.borrow_mut().push(id.to_string());
            true
        }),
    )
    .expect("restarts");
    assert_eq!(rec.redelivered.len(), 1);
    assert!(rec.dispatched_now.is_empty());
    assert_eq!(delivered.borrow().len(), 1);
    assert_eq!(
        (
            records::count(&db, Some(kind::DISPATCH)),
            records::count(&db, Some(kind::ACK))
        ),
        (1, 1)
    );
    // The authorisation presented again after the restart: refused (its threat went into the
    // mission it released), recorded, and no second mission.
    let (mut n, _) = coastal_node(&db).expect("restarts");
    let auth = lines(nominal())
        .into_iter()
        .find(|l| l.contains("\"Authorisation\""))
        .expect("auth");
    n.feed(&auth.replace("\"at\":25.0", "\"at\":31.0"))
        .expect("fed");
    n.flush().expect("committed");
    let last = records::bodies(&db, kind::ENGINE)
        .last()
        .cloned()
        .unwrap_or_default();
    assert!(last.contains("\"why\":\"unauthorised\""), "{last}");
    assert_eq!(records::count(&db, Some(kind::DISPATCH)), 1);
}

/// Issue 16: a node restarted used to re-admit its recorded authorisations at their issue
/// time; when the key's validity began after that, re-admission failed, the error was
/// discarded, and the nonce was forgotten, so the same token counted again after a restart.
/// Now the restart rebuilds the gate by replaying the recorded calls at their arrival times,
/// through the engine's one authority path: the nonce is remembered whatever the verdict.
#[test]
fn a_replay_after_restart_is_refused_even_when_the_key_became_valid_after_issue() {
    let d = testkit::scratch("gs-node", "late-key");
    let db = d.join("node.db");
    let key = authority::Key::from_seed("late-2026", "operator/late", [5; 32]);
    let registry = format!(
        "[[key]]\nid = \"late-2026\"\nholder = \"operator/late\"\npublic = \"{}\"\nmission_types = [\"intercept\"]\nvalid_from = \"2027-03-14T09:00:20Z\"\nvalid_until = \"2027-03-14T09:16:40Z\"\n",
        key.public_hex()
    );
    let sensors: Vec<String> = lines(nominal())
        .into_iter()
        .filter(|l| l.contains("\"token\"") && !l.contains("\"Authorisation\""))
        .collect();
    let spec = scenario::coastal_net().expect("net");
    let at = tbcspn::Time::from_secs_f64(25.0).expect("t");
    let gate = authority::Gate::new(
        authority::Registry::parse("r", &registry).expect("registry"),
        scenario::deployment(),
    );
    let (marking, record) = scenario::state_at(&spec, &sensors.join("\n"), gate, at).expect("runs");
    let threat = marking
        .into_iter()
        .find(|t| t.label() == "ConfirmedThreat")
        .expect("the threat");
    // Issued at 19 s, before the key's validity; presented at 25 s, inside it. A denial, so
    // that the threat stays live for the replay to name.
    let issued = tbcspn::Time::from_secs_f64(19.0).expect("t");
    let grant = authority::grant_for(
        &threat,
        authority::evidence_digest_in(&record, &threat),
        &scenario::deployment(),
        "deny",
        "intercept",
        "hold",
        scenario::deployment().utc(issued),
        scenario::deployment().utc(issued.plus(tbcspn::Span::from_secs_f64(120.0).expect("ttl"))),
        "late/1",
    );
    let line = netspec::draft_line(
        at,
        &authority::sign_as(
            &key,
            &grant,
            "Authorisation",
            "supervisor/authorisation",
            Vec::new(),
        ),
    );
    let (mut n, _) = start(
        &db,
        "nets/coastal.toml",
        scenario::COASTAL_NET,
        &registry,
        acked(),
    )
    .expect("node");
    for l in &sensors {
        n.feed(l).expect("fed");
    }
    n.feed(&line).expect("fed");
    assert_eq!(
        n.engine().tokens_in("authorisation").len(),
        1,
        "admitted once"
    );
    drop(n);
    let (mut n, _) = start(
        &db,
        "nets/coastal.toml",
        scenario::COASTAL_NET,
        &registry,
        acked(),
    )
    .expect("restarts");
    n.feed(&line.replace("\"at\":25.0", "\"at\":26.0"))
        .expect("fed");
    n.flush().expect("committed");
    let last = records::bodies(&db, kind::ENGINE)
        .last()
        .cloned()
        .unwrap_or_default();
    assert!(last.contains("\"kind\":\"replayed\""), "{last}");
    assert_eq!(n.engine().tokens_in("authorisation").len(), 1, "not twice");
    drop(n);
    // A registry swapped on restart is refused before anything is fed.
    let other = registry.replace("09:16:40Z", "09:33:20Z");
    match start(
        &db,
        "nets/coastal.toml",
        scenario::COASTAL_NET,
        &other,
        acked(),
    ) {
        Err(NodeError::RegistryChanged) => {}
        other => panic!("expected RegistryChanged, got {other:?}"),
    }
}

/// Issue 17: one corrupted byte made `node`, `replay`, `explain` and `serve` panic: the
/// divergence message cut a recorded body at byte 300, inside a multi-byte character. It
/// now cuts at a character boundary.
#[test]
fn a_divergence_in_multi_byte_text_is_shown_without_a_panic() {
    let d = node::Divergence {
        seq: 7,
        of: Some(6),
        recorded: Some(format!("{}é{}", "a".repeat(299), "ü".repeat(200))),
        replayed: Some("é".repeat(1000)),
    };
    let shown = d.to_string();
    assert!(shown.contains('…') && shown.contains("aé"), "{shown}");
}

/// Issue 17: a registry file that does not parse is an error naming the problem, before
/// anything is written (it used to read as "entry 0 cannot be read").
#[test]
fn a_malformed_registry_is_refused_before_the_store_is_created() {
    let dir = std::env::temp_dir().join(format!("gs-badreg-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let db = dir.join("n.db");
    match start(
        &db,
        "nets/coastal.toml",
        scenario::COASTAL_NET,
        "[[key]]\nid = \"x\"\n",
        acked(),
    ) {
        Err(NodeError::BadRegistry(why)) => assert!(why.contains("holder"), "{why}"),
        other => panic!("expected BadRegistry, got {:?}", other.map(|_| ())),
    }
    assert!(!db.exists(), "nothing was written");
}

/// Issue 17: the node resumed on a broken store. With a dispatch entry deleted it
/// re-dispatched an acknowledged mission; with the tail cut it re-fed inputs. Now it
/// verifies the chain first and refuses, naming the first bad entry, and nothing is
/// delivered again.
#[test]
fn a_node_does_not_resume_on_a_store_that_does_not_verify() {
    let d = testkit::scratch("gs-node", "broken");
    type Edit = fn(&mut Vec<store::Sealed>);
    let cases: [(&str, Edit); 2] = [
        ("deleted-dispatch", |all| {
            all.retain(|e| e.kind != kind::DISPATCH)
        }),
        ("cut-tail", |all| {
            let keep = all.len().saturating_sub(3);
            all.truncate(keep)
        }),
    ];
    for (case, edit) in cases {
        let db = d.join(format!("{case}.db"));
        case_study_seed(&db);
        store::forgery::rewrite(&db, edit).expect("tampered");
        let delivered = std::rc::Rc::new(std::cell::Cell::new(0));
        let seen = delivered.clone();
        let again = start(
            &db,
            "nets/coastal.toml",
            scenario::COASTAL_NET,
            scenario::REGISTRY,
            Box::new(move |_, _, _| {
                seen.set(seen.get() + 1);
                true
            }),
        );
        match again {
            Err(NodeError::Broken(why)) => assert!(why.contains("entry"), "{case}: {why}"),
            other => panic!("{case}: expected Broken, got {:?}", other.map(|_| ())),
        }
        assert_eq!(delivered.get(), 0, "{case}: nothing delivered again");
    }
}

/// Issue 17: a forger who also recomputes the chain after deleting a dispatch or cutting the
/// tail is refused too (the store's seals and signed head), and replay alone, which does not
/// verify the chain, still checks every dispatch and acknowledgement against the missions
/// the net formed.
#[test]
fn a_rechained_store_is_refused_and_replay_checks_dispatches() {
    let d = testkit::scratch("gs-node", "rechained");
    let fresh = |name: &str| {
        let db = d.join(format!("{name}.db"));
        case_study_seed(&db);
        db
    };
    let seq_of = |db: &Path, k: &str| {
        Store::read(db)
            .expect("store")
            .entries(Some(k))
            .expect("entries")[0]
            .seq
    };
    let db = fresh("deleted-dispatch");
    let dispatch = seq_of(&db, kind::DISPATCH);
    store::forgery::delete(&db, dispatch).expect("deleted");
    // Renumber what follows so that no entry is missing, then rechain.
    store::forgery::rewrite(&db, |all| {
        for e in all.iter_mut().filter(|e| e.seq > dispatch) {
            e.seq -= 1;
        }
    })
    .expect("renumbered");
    store::forgery::rechain(&db, dispatch).expect("rechained");
    match coastal_node(&db) {
        Err(NodeError::Broken(why)) => {
            assert!(
                why.contains(&format!("entry {dispatch} was not written by this store")),
                "{why}"
            )
        }
        other => panic!("expected Broken, got {:?}", other.map(|_| ())),
    }
    // Replay on its own: the acknowledgement now has no dispatch before it.
    match replay(&Store::read(&db).expect("store")) {
        Err(NodeError::BadEntry { why, .. }) => assert!(why.contains("not dispatched"), "{why}"),
        other => panic!("expected BadEntry, got {:?}", other.map(|_| ())),
    }
    let db = fresh("twice");
    let dispatch = seq_of(&db, kind::DISPATCH);
    let body = Store::read(&db)
        .expect("store")
        .entries(Some(kind::DISPATCH))
        .expect("e")[0]
        .body
        .clone();
    let last = Store::read(&db).expect("store").head().0;
    store::forgery::insert(&db, last + 1, kind::DISPATCH, &body).expect("inserted");
    store::forgery::rechain(&db, last + 1).expect("rechained");
    match replay(&Store::read(&db).expect("store")) {
        Err(NodeError::BadEntry { seq, why }) => {
            assert_eq!(seq, last + 1);
            assert!(
                why.contains("dispatched twice"),
                "{why} (first at {dispatch})"
            );
        }
        other => panic!("expected BadEntry, got {:?}", other.map(|_| ())),
    }
}

/// Issue 17: a registry change is itself a recorded entry. A node started with another
/// registry refuses unless told to record the change; then the change is an entry, replay
/// applies it where it stands, and admissions follow the new registry from there on.
#[test]
fn a_registry_change_is_recorded_and_replayed_where_it_stands() {
    let d = testkit::scratch("gs-node", "registry-change");
    let db = d.join("live.db");
    let input = lines(nominal());
    let k = input
        .iter()
        .position(|l| l.contains("\"Authorisation\""))
        .expect("a decision");
    let (sensors, decisions) = input.split_at(k);
    let (mut n, _) = coastal_node(&db).expect("node");
    for l in sensors {
        n.feed(l).expect("fed");
    }
    drop(n);
    // The operator's key is revoked in the new registry.
    let revoked = scenario::REGISTRY.replacen(
        "valid_until = \"2028-01-01T00:00:00Z\"",
        "valid_until = \"2028-01-01T00:00:00Z\"\nrevoked = true",
        1,
    );
    assert_ne!(
        revoked,
        scenario::REGISTRY,
        "the registry has a key to revoke"
    );
    assert!(matches!(
        start(
            &db,
            "nets/coastal.toml",
            scenario::COASTAL_NET,
            &revoked,
            acked()
        ),
        Err(NodeError::RegistryChanged)
    ));
    let (mut n, _) = Node::start_with(
        &db,
        "nets/coastal.toml",
        scenario::COASTAL_NET,
        &revoked,
        Some(&scenario::deployment()),
        node::OnRegistry::RecordChange,
        &store::Anchors::default(),
        node::ClockAsked {
            clock: node::InputClock::Feed,
            insisted: false,
        },
        acked(),
    )
    .expect("starts, recording the change");
    for l in decisions {
        n.feed(l).expect("fed");
    }
    assert_eq!(
        n.engine().tokens_in("authorisation").len(),
        0,
        "the revoked key's decision is refused"
    );
    n.flush().expect("committed");
    let refused = records::bodies(&db, kind::ENGINE)
        .iter()
        .any(|b| b.contains("revoked"));
    assert!(refused, "refused as revoked");
    drop(n);
    assert_eq!(records::count(&db, Some(kind::REGISTRY)), 2);
    let r = replay(&Store::read(&db).expect("store")).expect("replays");
    assert_eq!(r.registry_changes, 1);
    assert_eq!(r.registry.as_deref(), Some(revoked.as_str()));
    assert!(r.authorisations.is_empty());
    // Started again with the new registry, it resumes without another change.
    let (_, rec) = start(
        &db,
        "nets/coastal.toml",
        scenario::COASTAL_NET,
        &revoked,
        acked(),
    )
    .expect("resumes");
    assert_eq!(rec.inputs as usize, input.len());
    assert_eq!(records::count(&db, Some(kind::REGISTRY)), 2);
}

/// Outside testing (issue 17): one input line of 9 MiB of quotes escaped to a 37 MB entry,
/// larger than a store takes. The commit holding it (and a dispatched mission's
/// acknowledgement staged with it) failed, and on every restart the same line failed again:
/// the mission was never acknowledged and the node never got past it. Now a line over
/// `MAX_INPUT_BYTES` is refused before the engine sees it, recorded by its length and opening.
#[test]
fn an_oversized_input_line_is_refused_and_the_node_goes_on() {
    let d = testkit::scratch("gs-node", "oversized");
    let db = d.join("run.db");
    let input = lines(nominal());
    let (mut n, _) = coastal_node(&db).expect("node");
    let huge = format!(
        "{{\"at\":40.0,\"token\":{{\"label\":\"RadarTrack\",\"topics\":[\"sensor/radar\"],\"payload\":{{\"track_id\":\"{}\"}}}}}}",
        "\\\"".repeat(9 << 19)
    );
    let mut dispatched = Vec::new();
    for (i, l) in input.iter().enumerate() {
        dispatched.extend(n.feed(l).expect("fed"));
        if i == 3 {
            assert!(n.feed(&huge).expect("refused, not an error").is_empty());
        }
    }
    drop(n);
    assert_eq!(dispatched.len(), 1);
    assert_eq!(
        (
            records::count(&db, Some(kind::DISPATCH)),
            records::count(&db, Some(kind::ACK))
        ),
        (1, 1)
    );
    let refused: Vec<String> = Store::read(&db)
        .expect("open")
        .entries(Some(kind::INPUT))
        .expect("entries")
        .into_iter()
        .map(|e| e.body)
        .filter(|b| b.contains("more than a node takes"))
        .collect();
    assert_eq!(refused.len(), 1);
    assert!(refused[0].len() < 1_000, "the line itself is not kept");
    replay(&Store::read(&db).expect("open")).expect("replays");
    // And a restart goes on from after it, knowing the feed's line again by its length and
    // digest (outside testing: the feed's check compared it with the empty text recorded, and
    // refused every restart).
    let (mut n, rec) = coastal_node(&db).expect("restarts");
    assert_eq!(rec.inputs as usize, input.len() + 1);
    let recorded = n.take_recorded_inputs();
    assert!(recorded[4].is(&huge));
    assert!(!recorded[4].is(&huge.replacen("40.0", "41.0", 1)));
    assert!(recorded[3].is(&input[3]) && !recorded[3].is(&input[4]));
}

/// Outside testing (issue 17): a store rolled back (its WAL deleted while the node was
/// stopped) and grown again by a restarted node came back to exactly the heads it had had,
/// since the chain is deterministic, so the checkpoints kept elsewhere passed it. Each start
/// records a fresh nonce: the regrown chain differs from every head published after the
/// rollback point.
#[test]
fn a_store_rolled_back_and_grown_again_does_not_match_its_checkpoints() {
    let d = testkit::scratch("gs-node", "regrown");
    let db = d.join("run.db");
    let input = lines(nominal());
    let node = |db: &Path| coastal_node(db).expect("node").0;
    let mut n = node(&db);
    for l in &input[..3] {
        n.feed(l).expect("fed");
    }
    drop(n);
    let early = d.join("early.db");
    std::fs::copy(&db, &early).expect("copied");
    let ck = d.join("checkpoints");
    let mut n = node(&db);
    n.checkpoint_to(&ck).expect("checkpoints");
    for l in &input[3..] {
        n.feed(l).expect("fed");
    }
    drop(n);
    // The rollback, then a node that grows the store again from where it was.
    std::fs::copy(&early, &db).expect("rolled back");
    let mut n = node(&db);
    for l in &input[3..] {
        n.feed(l).expect("fed");
    }
    drop(n);
    let anchors = store::Anchors {
        checkpoints: store::Anchors::checkpoints_from(&std::fs::read_to_string(&ck).expect("read"))
            .expect("parse"),
        ..store::Anchors::default()
    };
    assert!(store::verify(&db, &store::Anchors::default()).is_ok());
    assert!(store::verify(&db, &anchors).is_err(), "the rollback shows");
}

/// A process on this machine that takes the store's write lock and sits on it (as any local
/// process with access to the file can) delays the record but cuts nothing from it: the
/// node's writer tries the commit again until the lock is released, and the store then holds
/// every input, verifies, and replays to the events of an undisturbed run.
#[test]
fn a_process_holding_the_stores_write_lock_delays_the_record_and_cuts_nothing() {
    let d = testkit::scratch("gs-node", "locked");
    let input = lines(nominal());
    let calm = d.join("calm.db");
    let (mut n, _) = coastal_node(&calm).expect("node");
    for l in &input {
        n.feed(l).expect("fed");
    }
    drop(n);
    let db = d.join("held.db");
    let (mut n, _) = coastal_node(&db).expect("node");
    n.flush().expect("the start is durable");
    let hostile = rusqlite::Connection::open(&db).expect("a second connection");
    hostile
        .execute_batch("BEGIN IMMEDIATE")
        .expect("the write lock");
    let (locked, release) = std::sync::mpsc::channel::<()>();
    let holder = std::thread::spawn(move || {
        // Longer than SQLite's own five-second busy wait, so the writer sees BUSY.
        let _ = release.recv_timeout(std::time::Duration::from_secs(7));
        hostile.execute_batch("ROLLBACK").expect("released");
    });
    for l in &input {
        n.feed(l).expect("fed while the lock is held");
    }
    n.flush().expect("durable once the lock is released");
    drop(locked);
    holder.join().expect("holder");
    let (retries, now) = n.store_blocked();
    assert!(retries >= 1, "the writer met the lock: {retries} retries");
    assert_eq!(now, None, "and is no longer held back");
    drop(n);
    assert!(store::verify(&db, &store::Anchors::default()).is_ok());
    assert_eq!(records::count(&db, Some(kind::INPUT)), input.len());
    assert_eq!(
        records::bodies(&db, kind::ENGINE),
        records::bodies(&calm, kind::ENGINE)
    );
    let r = replay(&Store::read(&db).expect("open")).expect("replays");
    assert_eq!(r.inputs as usize, input.len());
    // Restarted while the lock is held (outside review: it used to exit after SQLite's five
    // seconds): it waits, then resumes on every input.
    let hostile = rusqlite::Connection::open(&db).expect("a second connection");
    hostile
        .execute_batch("BEGIN IMMEDIATE")
        .expect("the write lock");
    let holder = std::thread::spawn(move || {
        std::thread::sleep(std::time::Duration::from_secs(6));
        hostile.execute_batch("ROLLBACK").expect("released");
    });
    let (n, rec) = coastal_node(&db).expect("starts once the lock is released");
    holder.join().expect("holder");
    assert_eq!(rec.inputs as usize, input.len());
    drop(n);
    assert!(store::verify(&db, &store::Anchors::default()).is_ok());
}

/// What a restarted node skips of its feed is what the entries it verified and replayed at
/// its start record, never a second read of the file (found by outside testing: a file put
/// at the path, and then a forger's write into the file's pages between two reads, misled
/// what the node skipped, and a denial it had never recorded was skipped).
#[test]
fn a_node_knows_what_it_recorded_from_the_entries_it_verified_at_its_start() {
    let d = testkit::scratch("gs-node", "held");
    let input = lines(nominal());
    let path = d.join("live.db");
    let (mut n, _) = coastal_node(&path).expect("node");
    for l in &input[..3] {
        n.feed(l).expect("fed");
    }
    n.flush().expect("flushed");
    let earlier = d.join("earlier.db");
    store::copy(&path, &earlier).expect("copied");
    n.feed(&input[3]).expect("fed");
    drop(n);
    let (mut n, rec) = coastal_node(&path).expect("restarts");
    assert_eq!(rec.inputs, 4);
    // The earlier copy is put at the path, write-ahead log and all moved aside: three
    // inputs there, where the node verified four.
    for side in ["-wal", "-shm"] {
        let f = format!("{}{side}", path.display());
        let _ = std::fs::rename(&f, format!("{f}.aside"));
    }
    std::fs::rename(&earlier, &path).expect("swapped");
    let recorded = n.take_recorded_inputs();
    assert_eq!(
        recorded.len(),
        4,
        "what it verified, not what is at the path"
    );
    assert!(recorded.iter().zip(&input).all(|(r, l)| r.is(l)));
    assert!(n.take_recorded_inputs().is_empty(), "handed out once");
}
