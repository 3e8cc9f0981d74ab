//! The feed's promises, against a plain TCP sink on 127.0.0.1 that reads what arrives: nothing
//! sent while nothing changes; at most one event per object per interval, and the latest; every
//! live object sent again on a new connection, none that is stale.

use bridges::cot::{self, CotEvent, Frame, Framer, Point};
use std::io::Read;
use std::net::{TcpListener, TcpStream};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use tak::{Feed, Target};

fn event(uid: &str, remark: &str, stale_us: i64) -> CotEvent {
    CotEvent {
        uid: uid.into(),
        kind: "a-h-A".into(),
        how: "m-f".into(),
        time_us: 1_000_000,
        start_us: 1_000_000,
        stale_us,
        point: Point {
            lat: 43.7,
            lon: 10.3,
            hae: 120.0,
            ce: 50.0,
            le: 50.0,
        },
        callsign: None,
        remarks: Some(remark.into()),
        track: None,
        links: Vec::new(),
        account: None,
    }
}

/// What one accepted connection delivers, event by event, until it closes.
fn reader(mut s: TcpStream) -> mpsc::Receiver<CotEvent> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let mut framer = Framer::default();
        let mut buf = [0u8; 4096];
        while let Ok(n) = s.read(&mut buf) {
            if n == 0 {
                return;
            }
            for f in framer.push(&buf[..n]) {
                if let Frame::Event(b) = f {
                    if tx
                        .send(cot::decode(&b).expect("the feed's own events decode"))
                        .is_err()
                    {
                        return;
                    }
                }
            }
        }
    });
    rx
}

fn within(rx: &mpsc::Receiver<CotEvent>, d: Duration) -> Vec<CotEvent> {
    let until = Instant::now() + d;
    let mut out = Vec::new();
    while let Some(left) = until.checked_duration_since(Instant::now()) {
        match rx.recv_timeout(left) {
            Ok(e) => out.push(e),
            Err(_) => break,
        }
    }
    out
}

fn sink() -> (TcpListener, Target) {
    let l = TcpListener::bind("127.0.0.1:0").expect("bind");
    let url = format!("tcp://{}", l.local_addr().expect("addr"));
    (l, Target::parse(&url, None).expect("target"))
}

const FAR: i64 = 4_000_000_000_000_000;

#[test]
fn nothing_is_sent_while_nothing_changes_and_an_object_goes_at_most_once_per_interval() {
    let (l, target) = sink();
    let feed = Feed::start(target, Duration::from_millis(300)).expect("feed");
    feed.offer(&[event("a", "v1", FAR), event("b", "v1", FAR)], 0);
    let rx = reader(l.accept().expect("the feed connects").0);
    let first = within(&rx, Duration::from_millis(400));
    assert_eq!(first.len(), 2, "{first:?}");
    for _ in 0..5 {
        feed.offer(&[event("a", "v1", FAR), event("b", "v1", FAR)], 0);
    }
    assert!(within(&rx, Duration::from_millis(400)).is_empty());
    assert_eq!(feed.stats().unchanged, 10);
    // Nine changes of one object at once: at most the first and then, an interval later,
    // the last; never the ones between.
    for v in 2..=10 {
        feed.offer(&[event("a", &format!("v{v}"), FAR)], 0);
    }
    let burst = within(&rx, Duration::from_millis(800));
    let remarks: Vec<_> = burst
        .iter()
        .map(|e| e.remarks.clone().unwrap_or_default())
        .collect();
    assert!(!remarks.is_empty() && remarks.len() <= 2, "{remarks:?}");
    assert_eq!(
        remarks.last().map(String::as_str),
        Some("v10"),
        "{remarks:?}"
    );
    assert_eq!(feed.stats().sent, 2 + remarks.len() as u64);
}

#[test]
fn a_new_connection_gets_every_live_object_again_and_no_stale_one() {
    let (l, target) = sink();
    let feed = Feed::start(target, Duration::from_millis(200)).expect("feed");
    // At the node's now of 5 s, `b` went stale at 2 s.
    feed.offer(
        &[event("a", "live", FAR), event("b", "stale", 2_000_000)],
        5_000_000,
    );
    let (first, _) = l.accept().expect("connects");
    let rx = reader(first.try_clone().expect("clone"));
    let got = within(&rx, Duration::from_millis(400));
    assert_eq!(
        got.iter().map(|e| e.uid.as_str()).collect::<Vec<_>>(),
        ["a"]
    );
    // The server goes away; the feed connects again and sends the live object at once.
    first.shutdown(std::net::Shutdown::Both).expect("shutdown");
    drop(first);
    let t = Instant::now();
    let (second, _) = l.accept().expect("connects again");
    let again = within(&reader(second), Duration::from_millis(400));
    assert_eq!(
        again.iter().map(|e| e.uid.as_str()).collect::<Vec<_>>(),
        ["a"]
    );
    assert!(t.elapsed() < Duration::from_secs(1), "{:?}", t.elapsed());
    assert_eq!(feed.stats().connects, 2);
}

#[test]
fn an_address_that_is_not_a_tak_server_is_refused_before_anything_runs() {
    for bad in [
        "127.0.0.1:8087",
        "udp://127.0.0.1:8087",
        "tcp://:8087",
        "tcp://127.0.0.1:99999",
        "tcp://127.0.0.1",
    ] {
        assert!(
            matches!(Target::parse(bad, None), Err(tak::TargetError::Url(_))),
            "{bad}"
        );
    }
    assert!(matches!(
        Target::parse("ssl://127.0.0.1:8089", None),
        Err(tak::TargetError::Tls(_))
    ));
    let missing = tak::target::TlsFiles {
        ca: "/nonexistent/ca.crt".into(),
        cert: "/nonexistent/node.crt".into(),
        key: "/nonexistent/node.key".into(),
    };
    assert!(matches!(
        Target::parse("ssl://127.0.0.1:8089", Some(&missing)),
        Err(tak::TargetError::File { .. })
    ));
}

#[test]
fn what_the_server_sends_is_drained_and_never_read_as_anything() {
    let (l, target) = sink();
    let feed = Feed::start(target, Duration::from_millis(100)).expect("feed");
    feed.offer(&[event("a", "v1", FAR)], 0);
    let (mut s, _) = l.accept().expect("connects");
    // A marker and a chat line that claims to authorise: bytes to the feed, nothing more
    // (the feed has no way to hand anything it receives to a node).
    let marker = cot::encode(&CotEvent {
        uid: "marker-1".into(),
        kind: "a-h-G".into(),
        remarks: Some("AUTHORISE INTERCEPT trk-17".into()),
        ..event("marker-1", "", FAR)
    });
    std::io::Write::write_all(&mut s, marker.as_bytes()).expect("write");
    let until = Instant::now() + Duration::from_secs(2);
    while feed.stats().ignored_bytes < marker.len() as u64 {
        assert!(Instant::now() < until, "{:?}", feed.stats());
        std::thread::sleep(Duration::from_millis(10));
    }
    assert_eq!(feed.stats().ignored_bytes, marker.len() as u64);
    assert!(feed.stats().connected);
}

#[test]
fn a_server_that_keeps_dropping_the_feed_is_tried_less_and_less_often() {
    let (l, target) = sink();
    let feed = Feed::start(target, Duration::from_millis(100)).expect("feed");
    feed.offer(&[event("a", "v1", FAR), event("b", "v1", FAR)], 0);
    // Accept, let the feed write, drop it 100 ms later; for six seconds.
    l.set_nonblocking(true).expect("nonblocking");
    let until = Instant::now() + Duration::from_secs(6);
    let mut accepted = 0;
    while Instant::now() < until {
        if let Ok((s, _)) = l.accept() {
            accepted += 1;
            std::thread::sleep(Duration::from_millis(100));
            drop(s);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    // Without the backoff a connection every ~0.3 s: twenty; with it, two free, then 0.4,
    // 0.8, 1.6, 3.2 s apart.
    assert!(accepted <= 8, "{accepted} connections in 6 s");
    assert!(
        feed.stats().sent <= 2 * accepted as u64,
        "{:?}",
        feed.stats()
    );
}

/// An event a client could not draw (a point off the Earth, a number that is not finite) is
/// counted and never sent; the others go on as before.
#[test]
fn an_event_with_no_point_on_the_earth_is_counted_and_not_sent() {
    let (l, target) = sink();
    let feed = Feed::start(target, Duration::from_millis(100)).expect("feed");
    let mut off = event("off", "v1", FAR);
    off.point.lat = 91.0;
    let mut nan = event("nan", "v1", FAR);
    nan.point.hae = f64::NAN;
    let mut fast = event("fast", "v1", FAR);
    fast.track = Some((10.0, f64::INFINITY));
    let mut route = event("route", "v1", FAR);
    route.links.push(cot::Link::Point {
        lat: 43.0,
        lon: 181.0,
    });
    feed.offer(&[off, nan, fast, route, event("good", "v1", FAR)], 0);
    let rx = reader(l.accept().expect("the feed connects").0);
    let got = within(&rx, Duration::from_millis(500));
    let uids: Vec<_> = got.iter().map(|e| e.uid.as_str()).collect();
    assert_eq!(uids, ["good"]);
    assert_eq!(feed.stats().unplaceable, 4);
}

/// Reads until an event for `uid` arrives (or `d` passes): every event read on the way.
fn until_uid(rx: &mpsc::Receiver<CotEvent>, uid: &str, d: Duration) -> Vec<CotEvent> {
    let until = Instant::now() + d;
    let mut out = Vec::new();
    while let Some(left) = until.checked_duration_since(Instant::now()) {
        match rx.recv_timeout(left) {
            Ok(e) => {
                let done = e.uid == uid;
                out.push(e);
                if done {
                    break;
                }
            }
            Err(_) => break,
        }
    }
    out
}

#[test]
fn an_object_offered_while_the_picture_is_full_waits_and_is_sent_once_room_appears() {
    use tak::feed::OBJECTS_MAX;
    let (l, target) = sink();
    let feed = Feed::start(target, Duration::from_millis(50)).expect("feed");
    // A full picture: half of it stale at 5 s, half at 50 s.
    let full: Vec<CotEvent> = (0..OBJECTS_MAX)
        .map(|i| {
            let stale = if i % 2 == 0 { 5_000_000 } else { 50_000_000 };
            event(&format!("t{i}"), "full", stale)
        })
        .collect();
    feed.offer(&full, 1_000_000);
    let rx = reader(l.accept().expect("the feed connects").0);
    // At 2 s nothing is stale: the new object finds no room, and waits. The picture offers
    // it once (it does not change again).
    feed.offer(&[event("late", "waits", 100_000_000)], 2_000_000);
    let st = feed.stats();
    assert_eq!((st.refused, st.waiting, st.lost), (1, 1, 0), "{st:?}");
    let before = until_uid(&rx, "late", Duration::from_secs(3));
    assert!(before.iter().all(|e| e.uid != "late"), "sent with no room");
    // At 6 s half the picture is stale: room, and the waiting object goes in and is sent,
    // with no new offer of it.
    feed.offer(&[], 6_000_000);
    let st = feed.stats();
    assert_eq!((st.refused, st.waiting, st.lost), (1, 0, 0), "{st:?}");
    let after = until_uid(&rx, "late", Duration::from_secs(20));
    let late = after.iter().find(|e| e.uid == "late");
    assert_eq!(
        late.and_then(|e| e.remarks.as_deref()),
        Some("waits"),
        "{} events read, none for `late`",
        after.len()
    );
    assert!(
        feed.wait_sent(Duration::from_secs(20)),
        "{:?}",
        feed.stats()
    );
}

#[test]
fn a_busy_node_with_its_server_away_tries_to_connect_once_a_pause_not_once_an_offer() {
    // A port nothing listens on: every attempt is refused at once.
    let addr = TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port");
    let target = Target::parse(&format!("tcp://{addr}"), None).expect("target");
    let feed = Feed::start(target, Duration::from_millis(500)).expect("feed");
    let t = Instant::now();
    let mut offers = 0u64;
    while t.elapsed() < Duration::from_secs(1) {
        feed.offer(&[event(&format!("t{}", offers % 50), "busy", FAR)], 0);
        offers += 1;
        std::thread::sleep(Duration::from_micros(200));
    }
    let elapsed = t.elapsed();
    let failures = feed.stats().failures;
    // One attempt at the start, then one a pause (200 ms): six in a second, with slack for
    // a slow machine's scheduling; one an offer would be thousands.
    let most = 2 + (elapsed.as_millis() / 200) as u64;
    assert!(
        failures >= 1 && failures <= most,
        "{failures} attempts in {elapsed:?} for {offers} offers"
    );
}

#[test]
fn a_flood_of_long_lived_sensor_tracks_keeps_no_threat_or_mission_off_the_server() {
    use tak::feed::OBJECTS_MAX;
    let (l, target) = sink();
    let feed = Feed::start(target, Duration::from_millis(50)).expect("feed");
    // What an outsider who can write a sensor feed made: a full picture of pending tracks
    // that stay live for ever.
    let flood: Vec<CotEvent> = (0..OBJECTS_MAX)
        .map(|i| CotEvent {
            kind: "a-p-A".into(),
            ..event(&format!("gswarm.track.flood-{i}"), "flood", FAR)
        })
        .collect();
    feed.offer(&flood, 1_000_000);
    let rx = reader(l.accept().expect("the feed connects").0);
    // The threat and its mission, stale in minutes, offered to the full picture.
    let threat = event("gswarm.track.trk-17", "threat", 300_000_000);
    let mission = CotEvent {
        kind: "b-m-p-w-GOTO".into(),
        ..event("gswarm.mission.M-trk-17", "mission", 600_000_000)
    };
    feed.offer(&[threat, mission], 2_000_000);
    let st = feed.stats();
    assert_eq!((st.displaced, st.refused, st.lost), (2, 0, 0), "{st:?}");
    // Two of the flood wait now, and a further pending track waits with them.
    feed.offer(
        &[CotEvent {
            kind: "a-p-A".into(),
            ..event("gswarm.track.late", "pending", FAR)
        }],
        2_000_000,
    );
    let st = feed.stats();
    assert_eq!((st.displaced, st.refused, st.waiting), (2, 1, 3), "{st:?}");
    let mut got = until_uid(&rx, "gswarm.mission.M-trk-17", Duration::from_secs(30));
    if got.iter().all(|e| e.uid != "gswarm.track.trk-17") {
        got.extend(until_uid(
            &rx,
            "gswarm.track.trk-17",
            Duration::from_secs(30),
        ));
    }
    for uid in ["gswarm.track.trk-17", "gswarm.mission.M-trk-17"] {
        assert!(
            got.iter().any(|e| e.uid == uid),
            "{uid} never reached the server ({} events read)",
            got.len()
        );
    }
}

#[test]
fn a_full_picture_is_told_the_operator_while_the_node_runs_not_only_at_exit() {
    use tak::feed::OBJECTS_MAX;
    let (_l, target) = sink();
    let spec = netspec::parse_net("coastal.toml", include_str!("../../../nets/coastal.toml"))
        .expect("net");
    let config = tak::Config {
        target,
        interval: Duration::from_millis(50),
        frame: tak::COASTAL,
    };
    let mut live = tak::Live::start(&config, &spec, 0).expect("live");
    let pending = |uid: String| CotEvent {
        kind: "a-p-A".into(),
        ..event(&uid, "flood", FAR)
    };
    let flood: Vec<CotEvent> = (0..OBJECTS_MAX)
        .map(|i| pending(format!("flood-{i}")))
        .collect();
    live.feed.offer(&flood, 1_000_000);
    assert_eq!(
        live.notice(),
        None,
        "a picture just full has refused nothing"
    );
    assert_eq!(live.full_picture(), None, "TAK shows all the node knows");
    live.feed.offer(&[pending("one-more".into())], 1_000_000);
    let told = live.notice().expect("a refusal is told");
    assert!(told.contains("1 wait for room"), "{told}");
    // What the console's page shows for as long as it holds, in the same words.
    assert_eq!(live.full_picture().as_deref(), Some(told.as_str()));
    // Not again within NOTICE_EVERY, however often it refuses.
    live.feed.offer(&[pending("two-more".into())], 1_000_000);
    assert_eq!(live.notice(), None);
}

/// A retraction goes whatever its stale time (the node's clock may be far past it before the
/// connection is up: a restarted node on an unpaced replay), once a connection, for as long
/// as a server could still hold its object: a server that dropped a connection unread (a
/// restarting one) had lost it (an outside review's kept the track hostile). One whose object
/// a server would have dropped by now goes nowhere. An object offered again after its
/// retraction stands, and nothing retracts it.
#[test]
fn a_retraction_goes_on_every_connection_while_its_object_could_be_held_and_not_after() {
    let (l, target) = sink();
    let feed = Feed::start(target, Duration::from_millis(100)).expect("feed");
    // At the node's now of 50 s: `gone` was retracted going stale at 2 s, its object held
    // by a server until far ahead; `lapsed`'s object went stale on the server in 1970;
    // `back` was retracted and then offered again; `old` is an ordinary object stale at 3 s.
    feed.retract(
        &[
            (event("gone", "retract", 2_000_000), FAR),
            (event("lapsed", "retract", 2_000_000), 3_000_000),
            (event("back", "retract", 2_000_000), FAR),
        ],
        50_000_000,
    );
    feed.offer(
        &[
            event("back", "stands", FAR),
            event("old", "stale", 3_000_000),
        ],
        50_000_000,
    );
    let expected = [
        ("back".to_string(), "stands".to_string(), FAR),
        ("gone".to_string(), "retract".to_string(), 2_000_000),
    ];
    let seen = |rx: &mpsc::Receiver<CotEvent>| {
        let mut got: Vec<_> = within(rx, Duration::from_millis(500))
            .into_iter()
            .map(|e| (e.uid, e.remarks.unwrap_or_default(), e.stale_us))
            .collect();
        got.sort();
        got
    };
    let (first, _) = l.accept().expect("connects");
    assert_eq!(seen(&reader(first.try_clone().expect("clone"))), expected);
    assert!(feed.wait_sent(Duration::from_secs(1)), "{:?}", feed.stats());
    let st = feed.stats();
    assert_eq!((st.retracted, st.retracting), (1, 0), "{st:?}");
    // The server goes away and comes back: the live object and the retraction go again,
    // once each.
    first.shutdown(std::net::Shutdown::Both).expect("shutdown");
    drop(first);
    let (second, _) = l.accept().expect("connects again");
    assert_eq!(seen(&reader(second)), expected);
    assert_eq!(feed.stats().retracted, 2);
}

/// With no server, retractions wait (their latest each), and `wait_sent` says the picture is
/// not on the server while one does; a server that comes up later gets each once.
#[test]
fn a_retraction_waits_for_a_server_and_keeps_a_node_from_calling_its_picture_sent() {
    let l = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = l.local_addr().expect("addr");
    drop(l);
    let url = format!("tcp://{addr}");
    let feed = Feed::start(
        Target::parse(&url, None).expect("target"),
        Duration::from_millis(100),
    )
    .expect("feed");
    feed.retract(&[(event("gone", "1", 2_000_000), FAR)], 50_000_000);
    feed.retract(&[(event("gone", "2", 2_000_000), FAR)], 60_000_000);
    assert!(!feed.wait_sent(Duration::from_millis(300)));
    let st = feed.stats();
    assert_eq!((st.retracting, st.retracted, st.sent), (1, 0, 0), "{st:?}");
    // The server comes up on that address.
    let l = TcpListener::bind(addr).expect("the address again");
    let (s, _) = l.accept().expect("the feed connects");
    let got = within(&reader(s), Duration::from_millis(500));
    assert_eq!(
        got.iter()
            .map(|e| (e.uid.as_str(), e.remarks.as_deref()))
            .collect::<Vec<_>>(),
        [("gone", Some("2"))],
        "the latest retraction, once"
    );
    assert!(feed.wait_sent(Duration::from_secs(1)));
    assert_eq!(feed.stats().retracted, 1);
}

/// A node that exits calls its picture sent only once the connection has stayed up a while
/// after the last write: a server that closes its first connection unread (a restarting one
/// does) is noticed, and the picture written again on the next (an outside review's node
/// exited "done" into a dropped connection).
#[test]
fn a_picture_written_into_a_connection_the_server_drops_unread_is_not_called_sent() {
    let (l, target) = sink();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let (first, _) = l.accept().expect("first");
        std::thread::sleep(Duration::from_millis(50));
        drop(first);
        let (second, _) = l.accept().expect("second");
        for e in reader(second) {
            if tx.send(e).is_err() {
                return;
            }
        }
    });
    let feed = Feed::start(target, Duration::from_millis(100)).expect("feed");
    feed.offer(&[event("a", "v1", FAR)], 0);
    assert!(feed.wait_sent(Duration::from_secs(5)), "{:?}", feed.stats());
    let got = rx.try_recv().map(|e| e.uid);
    assert_eq!(
        got.as_deref(),
        Ok("a"),
        "on the second connection before it was called sent"
    );
    assert!(feed.stats().connects >= 2);
}
