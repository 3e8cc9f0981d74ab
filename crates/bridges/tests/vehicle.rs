//! The vehicle links' application layer: every instruction reads back off its mission items
//! as it was sent, the mode, availability and fallbacks share `custom_mode` without loss, and
//! no mission plan a vehicle receives panics its reading.

use agents::workers::{Instruction, Role};
use bridges::geo::LocalFrame;
use bridges::vehicle::{instruction, items, pack_custom_mode, unpack_custom_mode};
use mavlink::dialects::common::{MavCmd, MISSION_ITEM_INT_DATA};
use proptest::prelude::*;
use tbcspn::Position;

const FRAME: LocalFrame = LocalFrame {
    lat0_deg: 43.70,
    lon0_deg: 10.30,
    alt0_m: 0.0,
};

fn close(a: &Position, b: &Position) -> bool {
    a.distance_m(b) < 0.05
}

fn same(sent: &Instruction, back: &Instruction) -> bool {
    match (sent, back) {
        (
            Instruction::Intercept {
                at: a,
                speed_mps: s,
                ..
            },
            Instruction::Intercept {
                at: b,
                speed_mps: s2,
                ..
            },
        ) => close(a, b) && (*s as f32) == (*s2 as f32),
        (
            Instruction::Shadow {
                at: a,
                standoff_m: s,
                offset_m: o,
                ..
            },
            Instruction::Shadow {
                at: b,
                standoff_m: s2,
                offset_m: o2,
                ..
            },
        ) => close(a, b) && (*s as f32) == (*s2 as f32) && (*o as f32) == (*o2 as f32),
        (
            Instruction::Observe {
                at: a,
                standoff_m: s,
                ..
            },
            Instruction::Observe {
                at: b,
                standoff_m: s2,
                ..
            },
        ) => close(a, b) && (*s as f32) == (*s2 as f32),
        (Instruction::Navigate { goal: a }, Instruction::Navigate { goal: b }) => close(a, b),
        (Instruction::ReturnToBase, Instruction::ReturnToBase) => true,
        _ => false,
    }
}

const MODES: [&str; 6] = [
    "idle",
    "tasked",
    "fallback_loiter",
    "return",
    "cut",
    "landed",
];

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    /// Within 20 km of the site and below 2 km: every instruction, read back by the vehicle,
    /// is the one sent (positions to MAVLink's 1e-7°, parameters to f32) in the role it implies.
    #[test]
    fn every_instruction_reads_back_as_it_was_sent(e in -20_000.0f64..20_000.0, n in -20_000.0f64..20_000.0, u in 0.0f64..2_000.0, speed in 0.0f64..60.0, standoff in 0.0f64..1_000.0, offset in -200.0f64..200.0, which in 0usize..5, sys in 1u8..255) {
        let at = Position { e_m: e, n_m: n, u_m: u };
        let t = "task-9".to_string();
        let (role, i) = match which {
            0 => (Role::Intercept, Instruction::Intercept { target: t.clone(), at, speed_mps: speed }),
            1 => (Role::EoShadow, Instruction::Shadow { target: t.clone(), at, standoff_m: standoff, offset_m: offset }),
            2 => (Role::Observe, Instruction::Observe { target: t.clone(), at, standoff_m: standoff }),
            3 => (Role::ShorelineObserve, Instruction::Navigate { goal: at }),
            _ => (Role::Intercept, Instruction::ReturnToBase),
        };
        let sent = items(&FRAME, sys, &i);
        prop_assert!(sent.iter().all(|m| m.target_system == sys));
        let (r, back) = instruction(&FRAME, &t, &sent).expect("reads");
        prop_assert_eq!(r, role);
        prop_assert!(same(&i, &back), "{:?} read back as {:?}", i, back);
    }

    #[test]
    fn mode_availability_and_fallbacks_share_custom_mode_without_loss(mode in 0usize..6, available in any::<bool>(), fallbacks in any::<u32>()) {
        let c = pack_custom_mode(MODES[mode], available, fallbacks);
        prop_assert_eq!(unpack_custom_mode(c), (MODES[mode], available, fallbacks.min(0x7f)));
        // The upper half is PX4's layout of the same mode.
        prop_assert_eq!(((c >> 16) & 0xff, c >> 24), bridges::vehicle::px4_mode(MODES[mode]));
    }

    /// Any plan a vehicle could receive (any commands, any values): read as an instruction
    /// or refused, never a panic; only the five plans `items` makes are read.
    #[test]
    fn any_received_plan_is_read_or_refused(cmds in prop::collection::vec(prop_oneof![Just(MavCmd::MAV_CMD_NAV_WAYPOINT), Just(MavCmd::MAV_CMD_DO_CHANGE_SPEED), Just(MavCmd::MAV_CMD_DO_SET_ROI_LOCATION), Just(MavCmd::MAV_CMD_NAV_LOITER_UNLIM), Just(MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH), Just(MavCmd::MAV_CMD_NAV_LAND)], 0..5), x in any::<i32>(), y in any::<i32>(), z in any::<f32>(), p in any::<f32>()) {
        let plan: Vec<MISSION_ITEM_INT_DATA> = cmds.iter().map(|c| MISSION_ITEM_INT_DATA { command: *c, x, y, z, param2: p, param3: p, ..Default::default() }).collect();
        let read = instruction(&FRAME, "task-1", &plan);
        let known = matches!(cmds.as_slice(), [MavCmd::MAV_CMD_DO_CHANGE_SPEED, MavCmd::MAV_CMD_NAV_WAYPOINT] | [MavCmd::MAV_CMD_DO_SET_ROI_LOCATION, MavCmd::MAV_CMD_NAV_WAYPOINT] | [MavCmd::MAV_CMD_DO_SET_ROI_LOCATION, MavCmd::MAV_CMD_NAV_LOITER_UNLIM] | [MavCmd::MAV_CMD_NAV_WAYPOINT] | [MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH]);
        prop_assert_eq!(read.is_some(), known);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    /// The UGV's command and status lines read back as they were written; any other text is
    /// an error, never a panic.
    #[test]
    fn ugv_lines_read_back_and_anything_else_is_refused(issued in 0.0f64..1e6, task in any::<u64>(), at in any::<[i32; 3]>(), battery in 0.0f64..1.0, fallbacks in any::<u32>(), junk in ".{0,200}") {
        use bridges::vehicle::{UgvCommand, UgvStatus};
        let at = at.map(f64::from);
        for c in [
            UgvCommand::Heartbeat { issued },
            UgvCommand::Recall { issued, task },
            UgvCommand::Track { issued, task: Some(task), at, measured: issued },
            UgvCommand::Track { issued, task: None, at, measured: issued },
            UgvCommand::Task { issued, task, role: "observe".into(), instruction: "navigate".into(), goal: Some(at) },
        ] {
            prop_assert_eq!(UgvCommand::read(&c.line()), Ok(c));
        }
        let s = UgvStatus { pos: at, mode: "tasked".into(), available: false, battery, fallbacks, task: Some(task), captured: Some((format!("task-{task}"), "hostile-1".into())), aborted: None };
        prop_assert_eq!(UgvStatus::read(&s.line()), Ok(s));
        let _ = UgvCommand::read(&junk);
        let _ = UgvStatus::read(&junk);
        let launch = r#"{"msg":"launch","issued":1}"#;
        let partial = r#"{"mode":"tasked"}"#;
        prop_assert!(UgvCommand::read(launch).is_err(), "an unknown command");
        prop_assert!(UgvStatus::read(partial).is_err(), "a status without its fields");
    }
}

/// A sealed line opens at the far end once, in sequence; a line sealed with another key, in
/// the other direction, replayed, or not sealed at all is refused, typed.
#[test]
fn the_ugv_topics_seal_refuses_strangers_replays_and_reflections() {
    use bridges::vehicle::{LinkSeal, SealError};
    let mut node = LinkSeal::new([7; 32], [1; 16], "node");
    let mut ugv = LinkSeal::new([7; 32], [1; 16], "ugv");
    let a = node.seal(r#"{"msg":"heartbeat","issued":1.0}"#);
    let b = node.seal(r#"{"msg":"heartbeat","issued":2.0}"#);
    assert_eq!(
        ugv.open(&a).as_deref(),
        Ok(r#"{"msg":"heartbeat","issued":1.0}"#)
    );
    assert_eq!(
        ugv.open(&b).as_deref(),
        Ok(r#"{"msg":"heartbeat","issued":2.0}"#)
    );
    assert_eq!(ugv.open(&a), Err(SealError::Replayed { seq: 1, last: 2 }));
    let mut stranger = LinkSeal::new([8; 32], [1; 16], "node");
    for _ in 0..5 {
        stranger.seal("x");
    }
    assert_eq!(
        ugv.open(&stranger.seal(r#"{"msg":"recall"}"#)),
        Err(SealError::BadMac)
    );
    // A status the UGV sealed is not a command to the UGV.
    let mut other_ugv = LinkSeal::new([7; 32], [1; 16], "ugv");
    for _ in 0..5 {
        other_ugv.seal("x");
    }
    assert_eq!(ugv.open(&other_ugv.seal("{}")), Err(SealError::BadMac));
    assert!(matches!(
        ugv.open(r#"{"msg":"task"}"#),
        Err(SealError::NotSealed(_))
    ));
    // Tampering with the body breaks the MAC.
    let c = node.seal(r#"{"msg":"recall","issued":3.0,"task":1}"#);
    let forged = c.replace(r#"\"task\":1"#, r#"\"task\":2"#);
    assert_ne!(forged, c);
    assert_eq!(ugv.open(&forged), Err(SealError::BadMac));
    assert!(ugv.open(&c).is_ok());
}
