//! The console under attack from this machine, measured in one process against the same
//! console unattacked:
//!
//! - an operator polling `/api/state` (and approving a threat) while 2,000 sockets hold half
//!   a request each and six loops guess passwords (three at the operator's account, three at
//!   invented names): the operator's latency p50 / p99 / max, against the same polling with
//!   no attack, and how the guessing loops ended (locked out: 429);
//! - a console holding 50,000 live tokens, left idle: the process's CPU over ten seconds (in
//!   % of one core, from `/proc/self/stat`), and the largest answer of its API.
//!
//!   cargo bench -p webconsole --bench load

#[path = "../tests/common/mod.rs"]
mod common;
use common::*;
use std::io::Write;
use std::net::TcpStream;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

fn percentile(v: &mut [Duration], q: f64) -> Duration {
    v.sort();
    v[((v.len() as f64 - 1.0) * q).round() as usize]
}

fn poll(addr: std::net::SocketAddr, cookie: &str, n: usize) -> Vec<Duration> {
    (0..n)
        .map(|_| {
            let t = Instant::now();
            let r = http(addr, "GET", "/api/state", &[("Cookie", cookie)], b"");
            let took = t.elapsed();
            assert_eq!(r.status, 200);
            // An operator's page polls; it does not hammer.
            std::thread::sleep(Duration::from_millis(5));
            took
        })
        .collect()
}

fn report(name: &str, mut v: Vec<Duration>) {
    eprintln!(
        "{name}: {} requests, p50 {:?}, p99 {:?}, max {:?}",
        v.len(),
        percentile(&mut v, 0.5),
        percentile(&mut v, 0.99),
        percentile(&mut v, 1.0)
    );
}

/// CPU time of this process so far (user + system), from /proc.
fn cpu() -> Duration {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<u64> = after
        .split_whitespace()
        .filter_map(|x| x.parse().ok())
        .collect();
    // Fields 14 and 15 (utime, stime) are the 12th and 13th after the command name.
    let ticks = f.get(11).copied().unwrap_or(0) + f.get(12).copied().unwrap_or(0);
    Duration::from_millis(ticks * 10)
}

fn guessing(
    addr: std::net::SocketAddr,
    k: usize,
    stop: Arc<AtomicBool>,
) -> std::collections::BTreeMap<u16, u32> {
    let mut codes = std::collections::BTreeMap::new();
    let mut n = 0;
    while !stop.load(Ordering::Relaxed) {
        let user = if k.is_multiple_of(2) {
            OPERATOR.0.to_string()
        } else {
            format!("guess-{k}-{n}")
        };
        *codes
            .entry(guess(addr, &user, &format!("try-{n}")))
            .or_insert(0) += 1;
        n += 1;
    }
    codes
}

fn main() {
    let (addr, _) = start("bench-load", 10.0);
    let (op, csrf) = login(addr, OPERATOR);
    let id = threat(addr, &op);
    report(
        "baseline: operator polling /api/state, no attack",
        poll(addr, &op, 500),
    );

    let mut hung = Vec::new();
    for _ in 0..2000 {
        if let Ok(mut s) = TcpStream::connect(addr) {
            let _ = s.write_all(b"GET /api/state HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ");
            hung.push(s);
        }
    }
    let stop = Arc::new(AtomicBool::new(false));
    let loops: Vec<_> = (0..6)
        .map(|k| {
            let stop = stop.clone();
            std::thread::spawn(move || guessing(addr, k, stop))
        })
        .collect();
    std::thread::sleep(Duration::from_millis(500));
    let polled = poll(addr, &op, 500);
    let t = Instant::now();
    let r = approve(addr, &op, &csrf, id);
    let approve = t.elapsed();
    stop.store(true, Ordering::Relaxed);
    eprintln!(
        "attack: {} half-open sockets held, 6 guessing loops",
        hung.len()
    );
    report("under attack: operator polling /api/state", polled);
    eprintln!(
        "under attack: approval answered {} in {approve:?}",
        r.status
    );
    for (k, l) in loops.into_iter().enumerate() {
        eprintln!("guessing loop {k}: {:?}", l.join().unwrap_or_default());
    }
    drop(hung);

    let (addr, _) = start_custom("bench-scale", 1.0, &[], |c| c.inputs = Some(contacts(LIVE)));
    let (op, _) = login(addr, OPERATOR);
    let t = Instant::now();
    while http(addr, "GET", "/api/state", &[("Cookie", &op)], b"").json()["counts"]["radar_obs"]
        .as_u64()
        != Some(LIVE as u64)
    {
        assert!(t.elapsed() < Duration::from_secs(300));
        std::thread::sleep(Duration::from_millis(200));
    }
    eprintln!("{LIVE} live tokens loaded in {:?}", t.elapsed());
    let mut largest = (0, "");
    for path in [
        "/api/state",
        "/api/net",
        "/api/places/radar_obs?limit=100000",
        "/api/transitions/t1_radar_suspicious",
        "/api/queue",
        "/api/missions",
        "/api/events?limit=100000",
        "/api/map",
        "/api/tracks",
        "/api/alerts",
    ] {
        let n = http(addr, "GET", path, &[("Cookie", &op)], b"").body.len();
        if n > largest.0 {
            largest = (n, path);
        }
    }
    eprintln!("largest answer: {} bytes ({})", largest.0, largest.1);
    std::thread::sleep(Duration::from_secs(1));
    let (c0, t0) = (cpu(), Instant::now());
    std::thread::sleep(Duration::from_secs(10));
    let (c1, t1) = (cpu(), Instant::now());
    eprintln!(
        "idle with {LIVE} live tokens: {:?} CPU (10 ms resolution) in {:?} = {:.2} % of one core",
        c1 - c0,
        t1 - t0,
        100.0 * (c1 - c0).as_secs_f64() / (t1 - t0).as_secs_f64()
    );
}
