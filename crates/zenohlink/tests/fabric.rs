//! The scale study's deployment on Zenoh: every node its own session, all clients of one
//! router on 127.0.0.1. The case study reaches the same missions and tasks as on the
//! in-process bus, with the same number of messages per sensor event under each routing.

use mesh::deploy::Routing;
use zenohlink::fabric::Fabric;

#[test]
fn on_zenoh_the_deployment_forms_the_same_missions_with_the_same_messages_per_event() {
    let spec = scenario::coastal_net().expect("net");
    for routing in [Routing::Hierarchical, Routing::Flat] {
        let vehicles = 30;
        let ep = zenohlink::loopback_endpoint().expect("a free port");
        let fabric =
            Fabric::open(&ep, mesh::scale::nodes_for(vehicles)).expect("router and sessions");
        let z = mesh::scale::run_on(fabric, &spec, vehicles, routing, 2, &|| 0.0, &|| 0.0)
            .expect("runs");
        let local = mesh::scale::run(&spec, vehicles, routing, 2, &|| 0.0).expect("runs");
        assert_eq!((z.missions, z.tasks), (6, 18), "{routing:?}: {z:?}");
        assert_eq!((z.missions, z.tasks), (local.missions, local.tasks));
        assert!(
            (z.messages_per_event - local.messages_per_event).abs() < 1e-9,
            "{routing:?}: {} on Zenoh, {} in process",
            z.messages_per_event,
            local.messages_per_event
        );
    }
}
