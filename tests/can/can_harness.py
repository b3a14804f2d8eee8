"""Fake sources and destinations driving CanChannels at communication points.

Backends: `virtual` (both sides in this process) and `udp_multicast` (the sending side in
a child process, lockstep over the bus with step markers). Run as a script, this file is
that child: `python can_harness.py SECTION_JSON STEPS STEP_SIZE`.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys

from orchestrator.can import build_channels, finish_step, parse

H = 0.0005
UDP_GROUP = "239.74.163.2"
NETNS_FLAG = "ROBOSYNC_CAN_NETNS"  # set by test_can_udp_namespace.py inside `unshare --net`
SENDER_NODE, RECEIVER_NODE = 1, 2
NODES = {SENDER_NODE: ("master",), RECEIVER_NODE: ("controller",)}


def counts_at(step: int, joints: int, amplitude: int = 50_000) -> list[int]:
    """Encoder counts of the fake source at a step: a slow sine per joint, all distinct."""
    return [int(round(amplitude * math.sin(0.0031 * step + 0.7 * j))) + 11 * j for j in range(joints)]


def section(joints: int = 2, fd: bool = False, scale: float = 2 * math.pi / 8000, **route_keys) -> dict:
    route = {"name": "master_encoders", "frame_id": 0x101,
             "sources": [f"master.count[{j + 1}]" for j in range(joints)],
             "destinations": [f"controller.q_m[{j + 1}]" for j in range(joints)],
             "scale": [scale * (j + 1) for j in range(joints)], **route_keys}
    return {"fd": fd, "route": [route]}


@dataclasses.dataclass
class Trace:
    delivered: list           # per step: list of floats or None (nothing new)
    held: list                # per step: what the destination holds (None before the first value)
    fault: list               # per step: fault flag 0/1
    stats: dict               # statistics() of the route, both sides


def _loop(channels, steps, h, joints, amplitude, record: bool) -> Trace:
    trace = Trace([], [], [], {})
    held = None
    for k in range(steps):
        t = k * h
        for ch in channels:
            ch.send(k, t, counts_at(k, joints, amplitude))
        for ch in channels:
            if ch.receiver is not None:
                value = ch.receive(k, t)
                held = value if value is not None else held
                if record:
                    trace.delivered.append(value)
                    trace.held.append(held)
                    trace.fault.append(ch.fault_outputs()[ch.fault_key])
        finish_step(channels, k, t)
    for ch in channels:
        trace.stats.update(ch.statistics())
        ch.close()
    return trace


def run_virtual(sec: dict, steps: int, h: float = H, amplitude: int = 50_000, **bus) -> Trace:
    sec = {**sec, "interface": "virtual", "channel": f"harness-{os.getpid()}-{id(sec)}", **bus}
    joints = len(sec["route"][0]["sources"])
    return _loop(build_channels(parse(sec, h), h), steps, h, joints, amplitude, True)


def run_udp_two_processes(sec: dict, steps: int, h: float = H, amplitude: int = 50_000, **bus) -> Trace:
    sec = {**sec, "interface": "udp_multicast", "channel": UDP_GROUP, "barrier": True, "barrier_timeout": 60.0,
           "bus_options": {"hop_limit": 0}, **bus}
    joints = len(sec["route"][0]["sources"])
    child = subprocess.Popen([sys.executable, __file__, json.dumps(sec), str(steps), repr(h), str(amplitude)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        channels = build_channels(parse(sec, h), h, nodes=NODES, node=RECEIVER_NODE)
        trace = _loop(channels, steps, h, joints, amplitude, True)
        out, err = child.communicate(timeout=600)   # only against a hang
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    if child.returncode != 0:
        raise RuntimeError(f"sender process failed ({child.returncode}): {err}")
    trace.stats["sender"] = json.loads(out.strip().splitlines()[-1])["sender"]
    return trace


BACKENDS = {"virtual": run_virtual, "udp_multicast": run_udp_two_processes}


def _child(argv: list[str]) -> int:
    sec, steps, h, amplitude = json.loads(argv[0]), int(argv[1]), float(argv[2]), int(argv[3])
    channels = build_channels(parse(sec, h), h, nodes=NODES, node=SENDER_NODE)
    joints = len(sec["route"][0]["sources"])
    trace = _loop(channels, steps, h, joints, amplitude, False)
    print(json.dumps(trace.stats))
    return 0


if __name__ == "__main__":
    raise SystemExit(_child(sys.argv[1:]))
