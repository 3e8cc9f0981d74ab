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
