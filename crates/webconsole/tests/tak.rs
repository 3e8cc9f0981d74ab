//! The console's picture in the tools operators already run: `gswarm serve`'s live node
//! streams Cursor on Target to the `taky` TAK server, and a `pytak` client connected to that
//! server sees, field by field, the track promoted to hostile, its mission, the UAVs and the
//! UGV moving, the zones, and the track's stale time at its token's expiry (positions checked
//! against pymap3d's geodesy, not ours). The server is then killed and started again: the
//! client sees every live object again within a second of its return.

mod common;

use common::{approve, http, login, threat, OPERATOR};
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use testkit::taky::{geodetic, Client, Server};

/// Everything the client said, as it arrives.
fn collect(client: Client) -> Arc<Mutex<Vec<Value>>> {
    let seen: Arc<Mutex<Vec<Value>>> = Arc::default();
    let s = seen.clone();
    std::thread::spawn(move || {
        let c = client;
        while let Ok(line) = c.lines.recv() {
            if let Ok(v) = serde_json::from_str::<Value>(&line) {
                s.lock().expect("lines").push(v);
            }
        }
    });
    seen
}

fn events(seen: &Arc<Mutex<Vec<Value>>>, uid: &str) -> Vec<Value> {
    seen.lock()
        .expect("lines")
        .iter()
        .filter(|v| v["uid"] == uid)
        .cloned()
        .collect()
}

fn wait_for(what: &str, limit: Duration, mut ok: impl FnMut() -> bool) {
    let until = Instant::now() + limit;
    while !ok() {
        assert!(Instant::now() < until, "waited {limit:?} for {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn get(addr: std::net::SocketAddr, cookie: &str, path: &str) -> Value {
    http(addr, "GET", path, &[("Cookie", cookie)], b"").json()
}

fn wall_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// Metres between a received event's point and a WGS84 position (lat, lon), on the sphere
/// of the mean radius (ample at a metre).
fn metres(e: &Value, p: [f64; 3]) -> f64 {
    let (lat, lon) = (
        e["lat"].as_f64().unwrap_or(0.0),
        e["lon"].as_f64().unwrap_or(0.0),
    );
    let dn = (lat - p[0]).to_radians() * 6_371_000.0;
    let de = (lon - p[1]).to_radians() * 6_371_000.0 * p[0].to_radians().cos();
    dn.hypot(de)
}

/// A position as the API writes it: `[e, n, u]`, or a token's `{"$pos": [e, n, u]}`.
fn enu(v: &Value) -> [f64; 3] {
    let a = if v["$pos"].is_array() { &v["$pos"] } else { v };
    let n = |i: usize| a[i].as_f64().unwrap_or(f64::NAN);
    [n(0), n(1), n(2)]
}

/// CoT's stale as taky writes it (to the millisecond) for a UTC instant in µs.
fn cot_ms(us: i64) -> String {
    let t = bridges::cot::utc_text(us);
    format!("{}Z", &t[..t.len() - 4])
}

/// The sources of the sensor reports a token's evidence tree rests on, as the console says.
fn threat_token_sources(addr: std::net::SocketAddr, cookie: &str, id: u64) -> BTreeSet<String> {
    let tree = get(addr, cookie, &format!("/api/tokens/{id}/evidence"));
    let mut out = BTreeSet::new();
    fn walk(v: &Value, out: &mut BTreeSet<String>) {
        if let (Some(s), Some(p)) = (v["source"].as_str(), v["provenance"].as_array()) {
            if p.is_empty() {
                out.insert(s.to_string());
            }
        }
        match v {
            Value::Array(a) => a.iter().for_each(|x| walk(x, out)),
            Value::Object(o) => o.values().for_each(|x| walk(x, out)),
            _ => {}
        }
    }
    walk(&tree, &mut out);
    assert!(out.len() >= 3, "radar, RF and EO: {out:?} in {tree}");
    out
}

#[test]
fn a_tak_client_sees_the_picture_field_by_field_and_all_of_it_again_after_the_server_restarts() {
    let dir = testkit::scratch("console-tak", "picture");
    let mut server = Server::start(&dir, None);
    let client = Client::start(&format!("tcp://127.0.0.1:{}", server.port), None);
    let seen = collect(client);
    wait_for("the client to connect", Duration::from_secs(30), || {
        seen.lock()
            .expect("lines")
            .iter()
            .any(|v| v.get("connected").is_some())
    });
    let url = format!("tcp://127.0.0.1:{}", server.port);
    let (addr, _) = common::start_custom("tak", 20.0, &[], |c| {
        c.tak = Some(tak::Config {
            target: tak::Target::parse(&url, None).expect("target"),
            interval: Duration::from_millis(200),
            frame: tak::COASTAL,
        })
    });
    let (cookie, csrf) = login(addr, OPERATOR);
    let id = threat(addr, &cookie);
    let seen_at = Instant::now();
    let place = get(addr, &cookie, "/api/places/confirmed_threat");
    let threat_token = place["tokens"]
        .as_array()
        .and_then(|ts| ts.iter().find(|t| t["id"] == id))
        .cloned()
        .expect("the threat in its place");
    let target = threat_token["payload"]["target"]
        .as_str()
        .expect("target")
        .to_string();
    let state = get(addr, &cookie, "/api/state");
    // The feed's mapping of engine time to UTC: on the wall clock, at the console's 20
    // simulated seconds a second (`Site::keep_to_wall`).
    let (epoch_us, rate) = (
        state["tak_clock"]["epoch_us"].as_i64().expect("epoch"),
        state["tak_clock"]["rate"].as_f64().expect("rate"),
    );
    assert_eq!(rate, 20.0);
    let utc_us = |engine_s: f64| epoch_us + (engine_s * 1e6 / rate).round() as i64;
    // A picture far from full: the page has no full-picture notice to show.
    assert!(state.get("tak_full").is_some_and(Value::is_null), "{state}");
    assert_eq!(approve(addr, &cookie, &csrf, id).status, 200);
    wait_for("a mission", Duration::from_secs(30), || {
        get(addr, &cookie, "/api/missions")
            .as_array()
            .is_some_and(|m| !m.is_empty())
    });
    let mission = get(addr, &cookie, "/api/missions")[0].clone();
    let mission_id = mission["mission_id"]
        .as_str()
        .expect("mission id")
        .to_string();
    let track_uid = format!("gswarm.track.{target}");
    let mission_uid = format!("gswarm.mission.{mission_id}");
    // The vehicles move: two different points of a UAV and of the UGV reach the client.
    let moved = |uid: &str| {
        events(&seen, uid)
            .iter()
            .map(|e| format!("{}/{}", e["lat"], e["lon"]))
            .collect::<BTreeSet<_>>()
            .len()
            >= 2
    };
    wait_for("the vehicles moving", Duration::from_secs(60), || {
        moved("gswarm.vehicle.uav-1") && moved("gswarm.vehicle.ugv-1")
    });

    // The server restarts while the track, its mission and the vehicles are live. The
    // console's clock runs at 20 simulated seconds a second (its snapshot moves only when
    // something happens): objects whose stale time falls within the next 40 simulated
    // seconds are left out of the count, either way.
    let t = threat_token["t"].as_f64().expect("t");
    let expiry = threat_token["expiry"].as_f64().expect("expiry");
    let clock = t + seen_at.elapsed().as_secs_f64() * 20.0 + 40.0;
    assert!(
        clock < expiry,
        "the track is live at the restart ({clock} < {expiry})"
    );
    let now_us = utc_us(clock);
    let mut live: BTreeMap<String, String> = BTreeMap::new();
    for e in seen
        .lock()
        .expect("lines")
        .iter()
        .filter(|e| e["uid"].is_string())
    {
        live.insert(
            e["uid"].as_str().unwrap_or("").into(),
            e["stale"].as_str().unwrap_or("").into(),
        );
    }
    live.retain(|_, stale| *stale > cot_ms(now_us));
    assert!(
        live.contains_key(&track_uid) && live.contains_key(&mission_uid),
        "{live:?}"
    );
    server.kill();
    // What arrives after the kill came from the new server; the feed and the client may
    // both be back on it before this thread (slowed under strace) sees it listen, so "again"
    // counts from the kill, and the second is counted from when it was seen listening.
    let killed = wall_s();
    server.up();
    let back = wall_s();
    let again = |uid: &String| {
        events(&seen, uid)
            .iter()
            .any(|e| e["rx"].as_f64().is_some_and(|rx| rx > killed))
    };
    let until = Instant::now() + Duration::from_secs(5);
    while !live.keys().all(again) {
        let missing: Vec<_> = live.keys().filter(|u| !again(u)).collect();
        assert!(
            Instant::now() < until,
            "not seen again: {missing:?} of {live:?}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let mut slowest = 0.0f64;
    for uid in live.keys() {
        let first = events(&seen, uid)
            .iter()
            .filter_map(|e| e["rx"].as_f64())
            .find(|rx| *rx > killed)
            .unwrap_or(f64::INFINITY);
        assert!(
            first - back < 1.0,
            "{uid} came back {:.3} s after the server",
            first - back
        );
        slowest = slowest.max(first - back);
    }
    eprintln!(
        "every one of {} live objects back within {slowest:.3} s of the server",
        live.len()
    );

    // Field by field, once the track's token has expired (the console's clock runs at 20
    // simulated seconds a second; its snapshot moves only when something happens).
    let expired = Duration::from_secs_f64((expiry - t) / 20.0 + 1.0);
    wait_for(
        "the track's expiry",
        expired + Duration::from_secs(5),
        || seen_at.elapsed() > expired,
    );
    let track = events(&seen, &track_uid);
    let kinds: Vec<&str> = track.iter().filter_map(|e| e["type"].as_str()).collect();
    let hostile_at = kinds.iter().position(|k| *k == "a-h-A").expect("hostile");
    assert!(
        kinds[..hostile_at]
            .iter()
            .any(|k| *k == "a-p-A" || *k == "a-s-A"),
        "seen before its promotion, under the same uid: {kinds:?}"
    );
    let last = track.last().expect("a track event");
    assert_eq!(last["type"], "a-h-A");
    assert_eq!(last["stale"], cot_ms(utc_us(expiry)), "{last}");
    // Stale on TAK when the console's clock reaches its expiry, by the wall clock: mapped
    // from the epoch alone, a console at 20 times kept it live there 19 times too long.
    let stale_wall_s = utc_us(expiry) as f64 / 1e6;
    let console_expiry_wall_s = wall_s() - seen_at.elapsed().as_secs_f64() + (expiry - t) / 20.0;
    assert!(
        (stale_wall_s - console_expiry_wall_s).abs() < 3.0,
        "TAK stale {stale_wall_s} vs the console's {console_expiry_wall_s}"
    );
    assert_eq!(last["callsign"], target.as_str());
    let origin = [
        tak::COASTAL.lat0_deg,
        tak::COASTAL.lon0_deg,
        tak::COASTAL.alt0_m,
    ];
    let threat_at = geodetic(origin, &[enu(&threat_token["payload"]["pos"])])[0];
    assert!(metres(last, threat_at) < 1.0, "{last} vs {threat_at:?}");
    assert!(
        (last["hae"].as_f64().unwrap_or(0.0) - threat_at[2]).abs() < 1.0,
        "{last}"
    );
    let tokens = last["gswarm"]["tokens"].as_str().unwrap_or("");
    assert!(tokens.split(',').any(|t| t == id.to_string()), "{last}");
    assert_eq!(last["gswarm"]["label"], "ConfirmedThreat");
    // Its evidence: every sensor whose report the threat rests on (radar, RF, EO).
    let evidence = last["gswarm"]["evidence"].as_str().unwrap_or("");
    for s in threat_token_sources(addr, &cookie, id) {
        assert!(
            evidence.split(' ').any(|e| e == s),
            "{s} not in {evidence:?}"
        );
    }
    // The mission: at its target, linked to its vehicles and its track, and who authorised it.
    let m = events(&seen, &mission_uid);
    let m = m.last().expect("the mission reached the client");
    assert_eq!(m["type"], "b-m-p-w-GOTO");
    assert_eq!(m["gswarm"]["authorised_by"], mission["authorised_by"]);
    let links: Vec<&str> = m["links"]
        .as_array()
        .map(|l| l.iter().filter_map(|l| l["uid"].as_str()).collect())
        .unwrap_or_default();
    assert!(
        links.contains(&track_uid.as_str())
            && links.iter().any(|l| l.starts_with("gswarm.vehicle.")),
        "{links:?}"
    );
    // The vehicles: friendly air and ground, where the console says they are.
    let map = get(addr, &cookie, "/api/map");
    let fleet = map["vehicles"].as_array().cloned().unwrap_or_default();
    assert_eq!(fleet.len(), 3);
    let at = geodetic(
        origin,
        &fleet.iter().map(|v| enu(&v["pos"])).collect::<Vec<_>>(),
    );
    for (v, p) in fleet.iter().zip(at) {
        let id = v["id"].as_str().unwrap_or("");
        let last = events(&seen, &format!("gswarm.vehicle.{id}"));
        let last = last.last().unwrap_or_else(|| panic!("{id} never arrived"));
        assert_eq!(
            last["type"],
            if v["kind"] == "ugv" { "a-f-G" } else { "a-f-A" },
            "{last}"
        );
        assert!(metres(last, p) < 1.0, "{id}: {last} vs {p:?}");
        assert_eq!(last["gswarm"]["mode"], v["mode"], "{last}");
    }
    // The zones, as drawn polygons.
    let zones = map["zones"].as_array().cloned().unwrap_or_default();
    assert!(!zones.is_empty());
    for z in &zones {
        let e = events(
            &seen,
            &format!("gswarm.zone.{}", z["name"].as_str().unwrap_or("")),
        );
        assert_eq!(
            e.last().map(|e| e["type"].clone()),
            Some(Value::from("u-d-f")),
            "{z}"
        );
    }
}
