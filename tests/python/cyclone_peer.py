"""A ROS 2 peer written with Eclipse Cyclone DDS (the DDS of rmw_cyclonedds), independent of
zsel's Rust stack: it publishes a label goal and camera frames the way `ros2 topic pub` does
under rmw_cyclonedds (ROS 2 name mangling: topic rt/<name>, type pkg::msg::dds_::Name_) and
reads the navigation node's NavAction and NavStatus back.

    cyclone_peer.py --domain 42 --frames 5 --label chair [--namespace /robot]

Prints one JSON object (statuses seen, actions received) and exits 0 when every frame it sent
before a STOP was answered.
"""

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass


def loopback_config() -> str:
    # Loopback only, no multicast: discovery by unicast to the local participant ports.
    return (
        "<CycloneDDS><Domain id='any'><General>"
        "<Interfaces><NetworkInterface name='lo'/></Interfaces>"
        "<AllowMulticast>false</AllowMulticast></General>"
        "<Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>40</MaxAutoParticipantIndex>"
        "<Peers><Peer address='127.0.0.1'/></Peers></Discovery>"
        "</Domain></CycloneDDS>"
    )


os.environ.setdefault("CYCLONEDDS_URI", loopback_config())

from cyclonedds.core import Policy, Qos  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.idl import IdlStruct  # noqa: E402
from cyclonedds.idl.types import array, float32, int32, sequence, uint8, uint32  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402


@dataclass
class Time_(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
class Header_(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time_
    frame_id: str


@dataclass
class String_(IdlStruct, typename="std_msgs::msg::dds_::String_"):
    data: str


@dataclass
class Image_(IdlStruct, typename="sensor_msgs::msg::dds_::Image_"):
    header: Header_
    height: uint32
    width: uint32
    encoding: str
    is_bigendian: uint8
    step: uint32
    data: sequence[uint8]


@dataclass
class NavAction_(IdlStruct, typename="zsel_msgs::msg::dds_::NavAction_"):
    header: Header_
    action: uint8
    action_name: str
    probabilities: array[float32, 4]
    value: float32
    step: uint32
    goal_modality: str


@dataclass
class NavStatus_(IdlStruct, typename="zsel_msgs::msg::dds_::NavStatus_"):
    header: Header_
    state: uint8
    goal_modality: str
    goal_id: uint32
    steps: uint32
    inference_ms: float32
    message: str


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--domain", type=int, required=True)
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--label", default="chair")
    ap.add_argument("--namespace", default="")
    ap.add_argument("--timeout", type=float, default=60.0)
    args = ap.parse_args()
    ns = args.namespace.rstrip("/")

    dp = DomainParticipant(args.domain)
    # `ros2 topic pub` under rmw_cyclonedds: reliable, transient local, keep last 1.
    latched = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.Durability.TransientLocal,
                  Policy.History.KeepLast(1))
    reliable = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.Durability.Volatile,
                   Policy.History.KeepLast(10))
    goal_w = DataWriter(dp, Topic(dp, f"rt{ns}/goal/label", String_), qos=latched)
    frame_w = DataWriter(dp, Topic(dp, f"rt{ns}/camera/image_raw", Image_), qos=reliable)
    action_r = DataReader(dp, Topic(dp, f"rt{ns}/action", NavAction_), qos=reliable)
    status_r = DataReader(dp, Topic(dp, f"rt{ns}/status", NavStatus_), qos=reliable)

    out = {"statuses": [], "actions": [], "unanswered": []}

    def drain_status():
        for s in status_r.take(N=100):
            out["statuses"].append({"state": s.state, "goal_id": s.goal_id, "goal_modality": s.goal_modality,
                                    "message": s.message})

    deadline = time.time() + args.timeout
    # Wait until the node is matched (it publishes status), then send the goal.
    while not out["statuses"] and time.time() < deadline:
        drain_status()
        time.sleep(0.05)
    if not out["statuses"]:
        out["error"] = "no status from the navigation node"
        print(json.dumps(out))
        return 1
    goal_w.write(String_(data=args.label))
    while time.time() < deadline and not any(s["goal_id"] >= 1 for s in out["statuses"]):
        drain_status()
        time.sleep(0.05)
    if not any(s["goal_id"] >= 1 for s in out["statuses"]):
        out["error"] = "the node did not accept the label goal"
        print(json.dumps(out))
        return 1

    w, h = 80, 60
    pixels = bytes((i * 13) % 256 for i in range(w * h * 3))
    for k in range(1, args.frames + 1):
        frame = Image_(header=Header_(stamp=Time_(sec=1000 + k, nanosec=0), frame_id="camera"), height=h,
                       width=w, encoding="rgb8", is_bigendian=0, step=w * 3, data=list(pixels))
        answer = None
        for _ in range(20):
            frame_w.write(frame)
            t_end = time.time() + 0.5
            while answer is None and time.time() < t_end:
                for a in action_r.take(N=100):
                    if a.header.stamp.sec == 1000 + k:
                        answer = a
                time.sleep(0.005)
            if answer is not None:
                break
        if answer is None:
            out["unanswered"].append(k)
            break
        out["actions"].append({"sec": answer.header.stamp.sec, "frame_id": answer.header.frame_id,
                               "action": answer.action, "action_name": answer.action_name,
                               "probabilities": list(answer.probabilities), "value": answer.value,
                               "step": answer.step, "goal_modality": answer.goal_modality})
        if answer.action == 0:
            break  # STOP: the node idles until the next goal
    drain_status()
    print(json.dumps(out))
    return 0 if not out["unanswered"] else 1


if __name__ == "__main__":
    sys.exit(main())
