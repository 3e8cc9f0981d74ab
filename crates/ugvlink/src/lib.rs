//! The UGV bridge: navigation goals out as `geometry_msgs/msg/PoseStamped`, odometry in as
//! `nav_msgs/msg/Odometry`, over ROS 2's DDS mapping with `ros2-client` on RustDDS, so a stock
//! ROS 2 node sees ordinary topics (`/gswarm/<ugv>/goal_pose`, `/gswarm/<ugv>/odom`).
//! What has no stock ROS 2 message (the node's heartbeat, task headers, recalls and track
//! updates; the vehicle's mode, battery, task and fallback count) travels as
//! `std_msgs/msg/String` on `/gswarm/<ugv>/command` and `/gswarm/<ugv>/status`; the text is
//! the caller's (the `wire` crate documents its JSON).
//!
//! This crate owns the ROS 2 message shapes it speaks and the DDS participant's network
//! configuration. It must not know the net or the simulator: it takes goals and returns
//! odometry. Kept apart from `bridges` because a DDS stack is heavy to build.
//!
//! **Network rule.** DDS discovers peers by multicast on every interface unless told not
//! to. The participant here announces and sends on 127.0.0.1 only by default
//! (`DomainParticipantBuilder::with_only_networks`: its locators are loopback, discovery is
//! same-host unicast on loopback); a wider network is an explicit choice of the caller.
//! What it cannot do: RustDDS 0.15 binds its sockets on 0.0.0.0 whatever the configuration
//! (`dds/participant.rs`), so they *receive* from any interface; nothing is sent off the
//! machine, but the ports listen beyond loopback (issue 21, blocked on the library).
//!
//! **Opening is bounded.** RustDDS 0.15.1 can deadlock while endpoints are created: its
//! discovery thread holds the discovery database's read lock while it sends to the
//! participant's event loop on a 32-slot channel, the event loop waits for a read lock
//! queued behind the creating thread's write lock, and the creating thread waits for the
//! discovery thread (seen once in CI: the wire test's stranger never got its link, and the
//! run hung until it was killed; fixed upstream in Atostek/RustDDS#440, not released). A
//! link is therefore opened on a thread of its own and waited for at most
//! [`OPEN_WAIT`]; a stuck attempt is left behind (its participant's threads stay parked,
//! holding nothing of ours) and a fresh participant tried, [`OPEN_ATTEMPTS`] times, before
//! [`LinkError::Stuck`] says so. [`abandoned_opens`] counts what was left behind.

// A function longer than this is cut into named steps (issue 23; threshold in clippy.toml).
#![warn(clippy::too_many_lines)]

use ros2_client::{
    Context, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher, QosProfile,
    Subscription,
};
use rustdds::DomainParticipantBuilder;
use serde::de::{SeqAccess, Visitor};
use serde::ser::SerializeTuple;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;
use std::net::{IpAddr, Ipv4Addr};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc;
use std::time::Duration;

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub position: Point,
    pub orientation: Quaternion,
}

/// `geometry_msgs/msg/PoseStamped`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    pub header: Header,
    pub pose: Pose,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    pub linear: Vector3,
    pub angular: Vector3,
}

/// A 6×6 row-major covariance: a fixed CDR array of 36 doubles (no length prefix).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Covariance(pub [f64; 36]);

impl Default for Covariance {
    fn default() -> Self {
        Covariance([0.0; 36])
    }
}

impl Serialize for Covariance {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(36)?;
        for x in &self.0 {
            t.serialize_element(x)?;
        }
        t.end()
    }
}

impl<'de> Deserialize<'de> for Covariance {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Covariance;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("36 doubles")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut a: A) -> Result<Covariance, A::Error> {
                let mut c = [0.0; 36];
                for (i, x) in c.iter_mut().enumerate() {
                    *x = a
                        .next_element()?
                        .ok_or_else(|| serde::de::Error::invalid_length(i, &self))?;
                }
                Ok(Covariance(c))
            }
        }
        d.deserialize_tuple(36, V)
    }
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    pub pose: Pose,
    pub covariance: Covariance,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    pub twist: Twist,
    pub covariance: Covariance,
}

/// `std_msgs/msg/String`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Text {
    pub data: String,
}

/// `nav_msgs/msg/Odometry`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    pub header: Header,
    pub child_frame_id: String,
    pub pose: PoseWithCovariance,
    pub twist: TwistWithCovariance,
}

#[derive(Debug)]
pub enum LinkError {
    Dds(String),
    /// Every attempt to open the link outlasted its wait (the module's "Opening is bounded").
    Stuck {
        attempts: u32,
        wait: Duration,
    },
}

impl fmt::Display for LinkError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LinkError::Dds(e) => write!(f, "ROS 2 / DDS: {e}"),
            LinkError::Stuck { attempts, wait } => write!(
                f,
                "ROS 2 / DDS: {attempts} attempts to open a participant and its endpoints each \
                 outlasted {wait:?} (RustDDS 0.15.1's creation deadlock, Atostek/RustDDS#440)"
            ),
        }
    }
}

impl std::error::Error for LinkError {}

fn dds<E: fmt::Debug>(e: E) -> LinkError {
    LinkError::Dds(format!("{e:?}"))
}

/// The UGV's topics: goal, odometry, command, status.
struct Topics {
    goal: rustdds::Topic,
    odom: rustdds::Topic,
    command: rustdds::Topic,
    status: rustdds::Topic,
}

/// A node for `ugv` (`/gswarm/<ugv>_<role>`) on a participant restricted to `networks`,
/// and the UGV's topics.
fn ugv_topics(
    domain: u16,
    ugv: &str,
    networks: &[IpAddr],
    role: &str,
) -> Result<(Node, Topics), LinkError> {
    let dp = DomainParticipantBuilder::new(domain)
        .with_only_networks(networks.iter().copied())
        .same_host_loopback(true)
        .build()
        .map_err(dds)?;
    let ctx = Context::from_domain_participant(dp).map_err(dds)?;
    let node = ctx
        .new_node(
            NodeName::new("/gswarm", &format!("{ugv}_{role}")).map_err(dds)?,
            NodeOptions::new(),
        )
        .map_err(dds)?;
    let ns = format!("/gswarm/{ugv}");
    let qos = QosProfile::publisher_default();
    let goal = node
        .create_topic(
            &Name::new(&ns, "goal_pose").map_err(dds)?,
            MessageTypeName::new("geometry_msgs", "PoseStamped"),
            &qos,
        )
        .map_err(dds)?;
    let odom = node
        .create_topic(
            &Name::new(&ns, "odom").map_err(dds)?,
            MessageTypeName::new("nav_msgs", "Odometry"),
            &qos,
        )
        .map_err(dds)?;
    let text = |node: &mut Node, name: &str| {
        node.create_topic(
            &Name::new(&ns, name).map_err(dds)?,
            MessageTypeName::new("std_msgs", "String"),
            &qos,
        )
        .map_err(dds)
    };
    let mut node = node;
    let command = text(&mut node, "command")?;
    let status = text(&mut node, "status")?;
    Ok((
        node,
        Topics {
            goal,
            odom,
            command,
            status,
        },
    ))
}

/// How long one attempt at opening a link may take. Opening takes well under a second here,
/// several under strace in CI; a deadlocked attempt never ends.
pub const OPEN_WAIT: Duration = Duration::from_secs(20);
/// Attempts at opening a link before [`LinkError::Stuck`].
pub const OPEN_ATTEMPTS: u32 = 3;

static ABANDONED: AtomicU64 = AtomicU64::new(0);

/// How many attempts at opening a link this process has left behind, stuck.
pub fn abandoned_opens() -> u64 {
    ABANDONED.load(Ordering::Relaxed)
}

/// `open`, run on a thread of its own and waited for at most `wait`, tried afresh up to
/// `attempts` times while it outlasts its wait: the one way every link of this crate is
/// opened.
fn open_bounded<T, F>(wait: Duration, attempts: u32, open: F) -> Result<T, LinkError>
where
    T: Send + 'static,
    F: Fn() -> Result<T, LinkError> + Clone + Send + 'static,
{
    for _ in 0..attempts {
        let (tx, rx) = mpsc::sync_channel(1);
        let open = open.clone();
        let spawned = std::thread::Builder::new()
            .name("ugvlink-open".into())
            .spawn(move || {
                // The receiver is gone only when this attempt was given up on: what it made
                // is dropped here.
                let _ = tx.send(open());
            });
        if let Err(e) = spawned {
            return Err(LinkError::Dds(format!(
                "cannot start the opening thread: {e}"
            )));
        }
        match rx.recv_timeout(wait) {
            Ok(r) => return r,
            Err(mpsc::RecvTimeoutError::Timeout) => {
                ABANDONED.fetch_add(1, Ordering::Relaxed);
            }
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                return Err(LinkError::Dds(
                    "the opening thread ended without a link".into(),
                ))
            }
        }
    }
    Err(LinkError::Stuck { attempts, wait })
}

fn drain<T>(s: &Subscription<T>) -> Vec<T>
where
    T: 'static + for<'de> Deserialize<'de>,
{
    let mut out = Vec::new();
    while let Ok(Some((m, _))) = s.take() {
        out.push(m);
    }
    out
}

/// One UGV's ROS 2 link: a goal publisher and an odometry subscription.
pub struct UgvLink {
    _node: Node,
    goals: Publisher<PoseStamped>,
    odom: Subscription<Odometry>,
    command: Publisher<Text>,
    status: Subscription<Text>,
}

impl fmt::Debug for UgvLink {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("UgvLink")
    }
}

impl UgvLink {
    /// A link for `ugv` (e.g. `ugv_1`) on DDS domain `domain`, loopback only.
    pub fn loopback(domain: u16, ugv: &str) -> Result<UgvLink, LinkError> {
        UgvLink::on(domain, ugv, &[IpAddr::V4(Ipv4Addr::LOCALHOST)])
    }

    /// A link restricted to these local interface addresses.
    pub fn on(domain: u16, ugv: &str, networks: &[IpAddr]) -> Result<UgvLink, LinkError> {
        let (ugv, networks) = (ugv.to_string(), networks.to_vec());
        open_bounded(OPEN_WAIT, OPEN_ATTEMPTS, move || {
            UgvLink::open(domain, &ugv, &networks)
        })
    }

    fn open(domain: u16, ugv: &str, networks: &[IpAddr]) -> Result<UgvLink, LinkError> {
        let (mut node, t) = ugv_topics(domain, ugv, networks, "bridge")?;
        let goals = node
            .create_publisher::<PoseStamped>(&t.goal, None)
            .map_err(dds)?;
        let odom = node
            .create_subscription::<Odometry>(&t.odom, None)
            .map_err(dds)?;
        let command = node
            .create_publisher::<Text>(&t.command, None)
            .map_err(dds)?;
        let status = node
            .create_subscription::<Text>(&t.status, None)
            .map_err(dds)?;
        Ok(UgvLink {
            _node: node,
            goals,
            odom,
            command,
            status,
        })
    }

    /// Publishes a navigation goal (local frame: x east, y north, metres).
    pub fn send_goal(&self, frame_id: &str, x: f64, y: f64, stamp: Time) -> Result<(), LinkError> {
        let msg = PoseStamped {
            header: Header {
                stamp,
                frame_id: frame_id.into(),
            },
            pose: Pose {
                position: Point { x, y, z: 0.0 },
                orientation: Quaternion::default(),
            },
        };
        self.goals.publish(msg).map_err(dds)
    }

    /// Odometry received since the last call.
    pub fn odometry(&self) -> Vec<Odometry> {
        drain(&self.odom)
    }

    /// Publishes a line on `/gswarm/<ugv>/command`.
    pub fn send_command(&self, text: &str) -> Result<(), LinkError> {
        self.command
            .publish(Text { data: text.into() })
            .map_err(dds)
    }

    /// Status lines received since the last call.
    pub fn statuses(&self) -> Vec<String> {
        drain(&self.status).into_iter().map(|t| t.data).collect()
    }
}

/// The vehicle's side of the same topics: it takes goals and reports odometry. The wire run
/// uses it as the UGV's ROS 2 stack; a real UGV runs its own.
pub struct UgvEndpoint {
    _node: Node,
    goals: Subscription<PoseStamped>,
    odom: Publisher<Odometry>,
    command: Subscription<Text>,
    status: Publisher<Text>,
}

impl fmt::Debug for UgvEndpoint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("UgvEndpoint")
    }
}

impl UgvEndpoint {
    pub fn loopback(domain: u16, ugv: &str) -> Result<UgvEndpoint, LinkError> {
        let ugv = ugv.to_string();
        open_bounded(OPEN_WAIT, OPEN_ATTEMPTS, move || {
            UgvEndpoint::open(domain, &ugv)
        })
    }

    fn open(domain: u16, ugv: &str) -> Result<UgvEndpoint, LinkError> {
        let (mut node, t) = ugv_topics(domain, ugv, &[IpAddr::V4(Ipv4Addr::LOCALHOST)], "vehicle")?;
        let goals = node
            .create_subscription::<PoseStamped>(&t.goal, None)
            .map_err(dds)?;
        let odom = node
            .create_publisher::<Odometry>(&t.odom, None)
            .map_err(dds)?;
        let command = node
            .create_subscription::<Text>(&t.command, None)
            .map_err(dds)?;
        let status = node
            .create_publisher::<Text>(&t.status, None)
            .map_err(dds)?;
        Ok(UgvEndpoint {
            _node: node,
            goals,
            odom,
            command,
            status,
        })
    }

    /// Goals received since the last call.
    pub fn goals(&self) -> Vec<PoseStamped> {
        drain(&self.goals)
    }

    pub fn report(&self, o: Odometry) -> Result<(), LinkError> {
        self.odom.publish(o).map_err(dds)
    }

    /// Command lines received since the last call.
    pub fn commands(&self) -> Vec<String> {
        drain(&self.command).into_iter().map(|t| t.data).collect()
    }

    /// Publishes a line on `/gswarm/<ugv>/status`.
    pub fn report_status(&self, text: &str) -> Result<(), LinkError> {
        self.status.publish(Text { data: text.into() }).map_err(dds)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicU32;
    use std::sync::Arc;

    #[test]
    fn an_open_that_never_ends_is_left_behind_and_tried_afresh_then_refused() {
        let wait = Duration::from_millis(50);
        // The first attempt hangs (as RustDDS's deadlock does), the second opens.
        let tries = Arc::new(AtomicU32::new(0));
        let t = tries.clone();
        let before = abandoned_opens();
        let opened = open_bounded(wait, 3, move || {
            if t.fetch_add(1, Ordering::SeqCst) == 0 {
                std::thread::sleep(Duration::from_secs(3600));
            }
            Ok(7)
        });
        assert_eq!(opened.ok(), Some(7));
        assert_eq!(tries.load(Ordering::SeqCst), 2);
        assert!(abandoned_opens() > before);
        // Every attempt hangs: a typed refusal after three waits, not a hang.
        let stuck = open_bounded(wait, 3, || -> Result<(), LinkError> {
            std::thread::sleep(Duration::from_secs(3600));
            Ok(())
        });
        match stuck {
            Err(LinkError::Stuck {
                attempts: 3,
                wait: w,
            }) => assert_eq!(w, wait),
            other => panic!("expected Stuck, got {other:?}"),
        }
        // An error from the opening itself is the caller's at once, not retried.
        let tries = Arc::new(AtomicU32::new(0));
        let t = tries.clone();
        let failed = open_bounded(wait, 3, move || -> Result<(), LinkError> {
            t.fetch_add(1, Ordering::SeqCst);
            Err(LinkError::Dds("no".into()))
        });
        assert!(matches!(failed, Err(LinkError::Dds(_))));
        assert_eq!(tries.load(Ordering::SeqCst), 1);
    }
}
