//! A console holding 50,000 live tokens: every answer of the API stays under a megabyte, and
//! while nothing happens the node does nothing (no publication, no commit). `cargo bench -p
//! webconsole --bench load` measures its idle CPU.

mod common;
use common::*;
use std::time::{Duration, Instant};

#[test]
fn with_50000_live_tokens_every_answer_is_under_a_megabyte_and_idle_is_idle() {
    let (addr, _) = start_custom("scale", 1.0, &[], |c| c.inputs = Some(contacts(LIVE)));
    let (op, _) = login(addr, OPERATOR);
    let get = |path: &str| http(addr, "GET", path, &[("Cookie", &op)], b"");
    let t = Instant::now();
    loop {
        let st = get("/api/state").json();
        if st["counts"]["radar_obs"].as_u64() == Some(LIVE as u64) {
            break;
        }
        assert!(t.elapsed() < Duration::from_secs(600), "{st}");
        std::thread::sleep(Duration::from_millis(500));
    }
    let mut sizes = Vec::new();
    for path in [
        "/api/state",
        "/api/net",
        "/api/places/radar_obs",
        "/api/places/radar_obs?limit=100000",
        "/api/places/radar_obs?offset=49990&limit=100",
        "/api/transitions/t1_radar_suspicious",
        "/api/queue",
        "/api/missions",
        "/api/events",
        "/api/events?limit=100000",
        "/api/events?q=sea-&limit=100000",
        "/api/map",
        "/api/tracks",
        "/api/alerts",
        "/api/tokens/1/evidence",
    ] {
        let r = get(path);
        assert_eq!(r.status, 200, "{path}: {}", r.body);
        assert!(r.body.len() < 1_000_000, "{path}: {} bytes", r.body.len());
        sizes.push((path, r.body.len()));
    }
    let page = get("/api/places/radar_obs?limit=100000").json();
    assert_eq!(page["total"], LIVE);
    assert_eq!(page["tokens"].as_array().map(Vec::len), Some(200));
    let tracks = get("/api/tracks").json();
    assert_eq!(tracks["total"], LIVE);
    let ev = get("/api/events?limit=100000").json();
    assert!(ev["total"].as_u64() > Some(LIVE as u64), "{}", ev["total"]);
    assert!(ev["before"].is_u64(), "a next page is offered");
    eprintln!("answer sizes: {sizes:?}");
    // Idle: the tokens live for an hour, nothing is due; over three seconds nothing is
    // published and nothing committed.
    let before = get("/api/state").json();
    std::thread::sleep(Duration::from_secs(3));
    let after = get("/api/state").json();
    assert_eq!(before["version"], after["version"]);
    assert_eq!(before["head"], after["head"]);
}

/// The node thread's request queue is bounded (`CMDS_MAX`): while the node cannot take
/// requests (here it waits on its store, whose write lock another process sits on), the
/// requests beyond the queue are refused at once with 503 "the node is busy", none is queued
/// without end, and once the node goes on every queued one is answered.
#[test]
fn a_flood_of_requests_while_the_node_waits_is_refused_with_503_and_the_queued_are_answered() {
    let (addr, dir) = start_custom("busy", 1.0, &[], |c| c.inputs = Some(contacts(5_000)));
    let (cookie, _) = login(addr, OPERATOR);
    let hostile = rusqlite::Connection::open(dir.join("console.db")).expect("a second connection");
    hostile
        .execute_batch("BEGIN IMMEDIATE")
        .expect("the store's write lock");
    // The contacts arrive at 0.5 s: the node feeds them, and waits on its store.
    std::thread::sleep(std::time::Duration::from_secs(3));
    let flood: Vec<_> = (0..webconsole::live::CMDS_MAX + 100)
        .map(|_| {
            let cookie = cookie.clone();
            std::thread::spawn(move || {
                let r = http(
                    addr,
                    "GET",
                    "/api/transitions/t6_mission_release",
                    &[("Cookie", &cookie)],
                    b"",
                );
                (r.status, r.body)
            })
        })
        .collect();
    std::thread::sleep(std::time::Duration::from_secs(2));
    hostile.execute_batch("ROLLBACK").expect("released");
    let answers: Vec<(u16, String)> = flood
        .into_iter()
        .map(|h| h.join().expect("request"))
        .collect();
    let busy = answers
        .iter()
        .filter(|(s, b)| *s == 503 && b.contains("busy"))
        .count();
    let served = answers.iter().filter(|(s, _)| *s == 200).count();
    assert!(busy >= 1, "no request refused as busy: {:?}", &answers[..3]);
    let other: Vec<&(u16, String)> = answers
        .iter()
        .filter(|(s, b)| *s != 200 && !(*s == 503 && (b.contains("busy") || b.contains("in time"))))
        .collect();
    assert!(
        other.is_empty(),
        "every request answered: 200, busy, or not answered in time: {} others, {:?}",
        other.len(),
        &other[..other.len().min(3)]
    );
    let late = answers.len() - busy - served;
    eprintln!("{busy} refused busy, {late} not answered in time, {served} served");
    assert!(
        served >= 1,
        "the queued requests are answered once the node goes on"
    );
    assert!(
        busy + late + served == answers.len() && busy >= answers.len() - webconsole::live::CMDS_MAX,
        "{busy} busy, {late} late, {served} served"
    );
}
