"""A stock-DDS peer for the ROS 2 interop tests, with Cyclone DDS (Python), loopback only.

  ros2_tool.py listen DOMAIN N      -> prints the first N geometry_msgs/PoseStamped received on
                                       /gswarm/ugv_1/goal_pose as JSON lines
  ros2_tool.py odom DOMAIN N        -> publishes N nav_msgs/Odometry on /gswarm/ugv_1/odom

Cyclone is pinned to 127.0.0.1, multicast off, 127.0.0.1 as its only peer: nothing leaves
the machine. Types and topic names follow the ROS 2 DDS mapping (rt/ prefix, ::msg::dds_::).
"""
import json
import os
import sys
import time
from dataclasses import dataclass

os.environ["CYCLONEDDS_URI"] = (
    "<CycloneDDS><Domain id='any'><General><Interfaces>"
    "<NetworkInterface address='127.0.0.1'/></Interfaces>"
    "<AllowMulticast>false</AllowMulticast></General>"
    "<Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>20</MaxAutoParticipantIndex>"
    "<Peers><Peer address='127.0.0.1'/></Peers></Discovery></Domain></CycloneDDS>"
)

from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.idl import IdlStruct  # noqa: E402
from cyclonedds.idl.types import array, float64, int32, uint32  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.core import Qos, Policy  # noqa: E402


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float64
    y: float64
    z: float64


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64
    y: float64
    z: float64
    w: float64


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point
    orientation: Quaternion


@dataclass
class PoseStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
    header: Header
    pose: Pose


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64
    y: float64
    z: float64


@dataclass
class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    linear: Vector3
    angular: Vector3


@dataclass
class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    pose: Pose
    covariance: array[float64, 36]


@dataclass
class TwistWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
    twist: Twist
    covariance: array[float64, 36]


@dataclass
class Odometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    header: Header
    child_frame_id: str
    pose: PoseWithCovariance
    twist: TwistWithCovariance


def reliable():
    return Qos(Policy.Reliability.Reliable(max_blocking_time=1), Policy.History.KeepLast(10))


def listen(domain, n):
    dp = DomainParticipant(domain)
    r = DataReader(dp, Topic(dp, "rt/gswarm/ugv_1/goal_pose", PoseStamped), qos=reliable())
    print(json.dumps({"ready": True}), flush=True)
    got, deadline = 0, time.time() + 20
    while got < n and time.time() < deadline:
        for s in r.take(N=10):
            p = s.pose.position
            print(json.dumps({"frame_id": s.header.frame_id, "sec": s.header.stamp.sec,
                              "x": p.x, "y": p.y, "z": p.z, "w": s.pose.orientation.w}), flush=True)
            got += 1
        time.sleep(0.02)


def odom(domain, n):
    dp = DomainParticipant(domain)
    w = DataWriter(dp, Topic(dp, "rt/gswarm/ugv_1/odom", Odometry), qos=reliable())
    time.sleep(1.5)  # let discovery settle
    for k in range(n):
        cov = [0.0] * 36
        cov[0] = 0.25
        w.write(Odometry(
            header=Header(stamp=Time(sec=100 + k, nanosec=500), frame_id="map"),
            child_frame_id="ugv_1/base_link",
            pose=PoseWithCovariance(pose=Pose(position=Point(x=10.0 + k, y=-20.0, z=0.0),
                                              orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
                                    covariance=cov),
            twist=TwistWithCovariance(twist=Twist(linear=Vector3(x=2.5, y=0.0, z=0.0),
                                                  angular=Vector3(x=0.0, y=0.0, z=0.1)),
                                      covariance=[0.0] * 36)))
        time.sleep(0.2)
    time.sleep(1.0)


if __name__ == "__main__":
    {"listen": listen, "odom": odom}[sys.argv[1]](int(sys.argv[2]), int(sys.argv[3]))
