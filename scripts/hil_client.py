#!/usr/bin/env python3
"""A HIL client on the iceoryx2 PyPI bindings: it takes the place of egodrive-node.

It subscribes to egodrive's observations (`egodrive::ObservationV1`) in a domain and answers
each with a `egodrive::CommandV1` that echoes the observation's identity and carries a
trivial plan (the controller rejects it, but the simulator counts the step as answered).
The ctypes structs mirror `ipc/src/payload.rs` field for field (sizes are checked below).
It connects with `hil_snippet.connect` (the README's snippet) under a node name of its own:
`egodrive-sim serve --pace lock-step` waits for any process publishing commands.

    python3 scripts/hil_client.py --domain rig1 --steps 20

Prints one line per answered observation: `answered <tick> <agent> <sequence>`. After the
last one it waits (within `--timeout`) for the simulator's next observation, the sign that
the last command was taken, so the simulator never sees the client leave mid-step.
"""

import argparse
import ctypes
import os
import sys
import time

import iceoryx2 as iox2

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from hil_snippet import connect  # noqa: E402  (the scripts folder, whatever the caller's cwd)

MESSAGE_VERSION = 2  # shared/src/messages.rs; version 2 added the lane model
IMAGE_LEN = 84 * 84 * 3
ACTION_DIM = 12
TRAJECTORY_POINTS = 23


class Frame(ctypes.Structure):
    _fields_ = [("tick", ctypes.c_uint64), ("reset_id", ctypes.c_uint32), ("agent", ctypes.c_uint32)]


class ObservationHeader(ctypes.Structure):
    _fields_ = [
        ("version", ctypes.c_uint32),
        ("agent", ctypes.c_uint32),
        ("sequence", ctypes.c_uint64),
        ("timestamp_ns", ctypes.c_uint64),
        ("height", ctypes.c_uint16),
        ("width", ctypes.c_uint16),
        ("channels", ctypes.c_uint16),
        ("reserved", ctypes.c_uint16),
    ]


class EgoState(ctypes.Structure):
    _fields_ = [
        ("speed", ctypes.c_float),
        ("accel", ctypes.c_float),
        ("yaw_rate", ctypes.c_float),
        ("steering", ctypes.c_float),
        ("timestamp_ns", ctypes.c_uint64),
    ]


class LaneModel(ctypes.Structure):
    _fields_ = [
        ("center_offset", ctypes.c_float),
        ("heading", ctypes.c_float),
        ("curvature", ctypes.c_float),
        ("curvature_rate", ctypes.c_float),
        ("width", ctypes.c_float),
        ("lanes_left", ctypes.c_uint8),
        ("lanes_right", ctypes.c_uint8),
        ("valid", ctypes.c_uint8),
        ("reserved", ctypes.c_uint8),
    ]


class Observation(ctypes.Structure):
    _fields_ = [
        ("header", ObservationHeader),
        ("ego", EgoState),
        ("lane", LaneModel),
        ("pixels", ctypes.c_uint8 * IMAGE_LEN),
    ]


class ObservationV1(ctypes.Structure):
    _fields_ = [("frame", Frame), ("observation", Observation)]

    @staticmethod
    def type_name() -> str:
        return "egodrive::ObservationV1"


class CommandHeader(ctypes.Structure):
    _fields_ = [
        ("version", ctypes.c_uint32),
        ("agent", ctypes.c_uint32),
        ("sequence", ctypes.c_uint64),
        ("timestamp_ns", ctypes.c_uint64),
        ("policy_id", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
    ]


class SafetyReport(ctypes.Structure):
    _fields_ = [
        ("flags", ctypes.c_uint32),
        ("clamped_values", ctypes.c_uint16),
        ("fallback_used", ctypes.c_uint8),
        ("reserved", ctypes.c_uint8),
        ("blend", ctypes.c_float),
        ("stop_distance", ctypes.c_float),
    ]


class PolicyOutput(ctypes.Structure):
    _fields_ = [
        ("raw_action", ctypes.c_float * ACTION_DIM),
        ("mean", ctypes.c_float * ACTION_DIM),
        ("log_std", ctypes.c_float * ACTION_DIM),
        ("log_prob", ctypes.c_float * ACTION_DIM),
        ("value", ctypes.c_float),
    ]


class Command(ctypes.Structure):
    _fields_ = [
        ("header", CommandHeader),
        ("trajectory", ctypes.c_float * (TRAJECTORY_POINTS * 10)),
        ("safety", SafetyReport),
        ("policy", PolicyOutput),
    ]


class CommandV1(ctypes.Structure):
    _fields_ = [
        ("frame", Frame),
        ("policy_seq", ctypes.c_uint64),
        ("flags", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("command", Command),
    ]

    @staticmethod
    def type_name() -> str:
        return "egodrive::CommandV1"


assert ctypes.sizeof(LaneModel) == 24, ctypes.sizeof(LaneModel)
assert Observation.lane.offset == 56, Observation.lane.offset
assert Observation.pixels.offset == 80, Observation.pixels.offset
assert ctypes.sizeof(Observation) == 21248, ctypes.sizeof(Observation)
assert ctypes.sizeof(ObservationV1) == 21264, ctypes.sizeof(ObservationV1)
assert ctypes.sizeof(CommandV1) == 1200, ctypes.sizeof(CommandV1)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--domain", default="default")
    ap.add_argument("--steps", type=int, default=20, help="observations to answer before exiting")
    ap.add_argument("--timeout", type=float, default=30.0)
    ap.add_argument("--name", default="hil-client-py", help="the client's iceoryx2 node name")
    ap.add_argument("--delay", type=float, default=0.0, help="seconds per answer (a slow policy)")
    args = ap.parse_args()

    node, observations, commands = connect(args.domain, args.name, ObservationV1, CommandV1)
    # Wakes a blocking simulator at once (it would otherwise notice the command within 20 ms).
    wake_sim = (
        node.service_builder(iox2.ServiceName.new("egodrive/wake/sim"))
        .event()
        .max_notifiers(8)
        .max_listeners(4)
        .max_nodes(16)
        .open_or_create()
        .notifier_builder()
        .create()
    )

    answered = 0
    last_tick = None
    deadline = time.monotonic() + args.timeout
    while time.monotonic() < deadline:
        sample = observations.receive()
        if sample is None:
            time.sleep(0.0005)
            continue
        obs = sample.payload().contents
        if answered >= args.steps:
            if last_tick is not None and obs.frame.tick > last_tick:
                break  # the simulator stepped past the last answer
            continue
        if args.delay > 0:
            time.sleep(args.delay)
        h = obs.observation.header
        if h.version != MESSAGE_VERSION:
            print(f"observation of message version {h.version}; this client mirrors {MESSAGE_VERSION}", file=sys.stderr)
            return 2
        cmd = CommandV1()
        cmd.frame = obs.frame
        cmd.command.header.version = MESSAGE_VERSION
        cmd.command.header.agent = h.agent
        cmd.command.header.sequence = h.sequence
        cmd.command.header.timestamp_ns = h.timestamp_ns
        commands.send_copy(cmd)
        wake_sim.notify()
        print(f"answered {obs.frame.tick} {obs.frame.agent} {h.sequence}", flush=True)
        answered += 1
        last_tick = obs.frame.tick
    return 0 if answered >= args.steps else 1


if __name__ == "__main__":
    sys.exit(main())
