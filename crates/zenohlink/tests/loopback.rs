//! Zenoh on loopback: a router and clients in one process, the mesh's bus between them.

use mesh::bus::Bus;
use std::time::{Duration, Instant};
use zenohlink::{Join, ZenohBus};

#[test]
fn a_client_receives_what_another_publishes_through_the_router() {
    let connect = zenohlink::loopback_endpoint().expect("a free port");
    let _router = ZenohBus::open(
        &Join::Router {
            listen: connect.clone(),
            connect: None,
        },
        0,
    )
    .expect("router");
    let mut a = ZenohBus::open(
        &Join::Client {
            connect: connect.clone(),
        },
        1,
    )
    .expect("client a");
    let mut b = ZenohBus::open(&Join::Client { connect }, 2).expect("client b");
    a.subscribe(1, "gswarm/s1/sensor/**");
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut got = Vec::new();
    // Subscriptions propagate asynchronously: publish until the first sample arrives.
    while got.is_empty() && Instant::now() < deadline {
        b.put("gswarm/s1/sensor/radar", b"{\"at\": 1}");
        b.put("gswarm/s2/sensor/radar", b"not for a");
        a.wait(Duration::from_millis(100));
        got.extend(a.take(1));
    }
    assert!(!got.is_empty(), "nothing arrived");
    assert!(
        got.iter().all(|(k, _)| &**k == "gswarm/s1/sensor/radar"),
        "{got:?}"
    );
    assert_eq!(&*got[0].1, b"{\"at\": 1}");
}

#[test]
fn clients_come_back_when_their_router_does() {
    let listen = zenohlink::loopback_endpoint().expect("a free port");
    let router = ZenohBus::open(
        &Join::Router {
            listen: listen.clone(),
            connect: None,
        },
        0,
    )
    .expect("router");
    let mut a = ZenohBus::open(
        &Join::Client {
            connect: listen.clone(),
        },
        1,
    )
    .expect("a");
    let mut b = ZenohBus::open(
        &Join::Client {
            connect: listen.clone(),
        },
        2,
    )
    .expect("b");
    a.subscribe(1, "x/**");
    let got = |a: &mut ZenohBus, b: &mut ZenohBus| {
        let deadline = Instant::now() + Duration::from_secs(15);
        while Instant::now() < deadline {
            b.put("x/y", b"1");
            a.wait(Duration::from_millis(200));
            if !a.take(1).is_empty() {
                return true;
            }
        }
        false
    };
    assert!(got(&mut a, &mut b));
    drop(router);
    std::thread::sleep(Duration::from_secs(1));
    let _router = ZenohBus::open(
        &Join::Router {
            listen,
            connect: None,
        },
        0,
    )
    .expect("router again");
    assert!(got(&mut a, &mut b), "the clients reconnected");
}
