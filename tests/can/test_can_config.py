"""The [can] section: defaults, and one clear problem (key + reason) per mistake."""
from __future__ import annotations

import pytest

from orchestrator.can import CanConfigError, parse, validate

H = 0.0005


def route(**keys):
    return {"name": "enc", "frame_id": 0x101, "sources": ["master.count[1]"],
            "destinations": ["controller.q_m[1]"], "scale": [0.001], **keys}


def keys_of(section, step=H):
    return {p.key for p in validate(section, step)}


def test_defaults():
    cfg = parse({"route": [route()]}, H)
    assert (cfg.interface, cfg.channel, cfg.fd, cfg.mode, cfg.log) == ("virtual", "robosync", False, "lockstep", "")
    r = cfg.routes[0]
    assert (r.period, r.timeout, r.max_age, r.encoding, r.fd, r.fault_flag) == (None, None, None, "counts", False, "")
    assert (r.faults.drop, r.faults.latency, r.faults.seed) == (0.0, 0.0, 1)


@pytest.mark.parametrize("section,key", [
    ({"route": [route()], "bitrate": 500000}, "can.bitrate"),
    ({"route": [route(delay=1)]}, "can.route[0].delay"),
    ({"route": []}, "can.route"),
    ({}, "can.route"),
    ({"route": [route(drop=1.5)]}, "can.route[0].drop"),
    ({"route": [route(drop=True)]}, "can.route[0].drop"),
    ({"route": [route(latency=-1e-3)]}, "can.route[0].latency"),
    ({"route": [route(period=0.0007)]}, "can.route[0].period"),
    ({"route": [route(frame_id=0x20000000)]}, "can.route[0].frame_id"),
    ({"route": [route(scale=[0.0])]}, "can.route[0].scale"),
    ({"route": [route(destinations=["a.b", "c.d"])]}, "can.route[0].destinations"),
    ({"route": [route(sources=["count1"])]}, "can.route[0].sources"),
    ({"route": [route(fd=True)]}, "can.route[0].fd"),
    ({"route": [route(sources=["m.c[1]", "m.c[2]", "m.c[3]"], destinations=["c.q[1]", "c.q[2]", "c.q[3]"],
                      scale=[1.0, 1.0, 1.0])]}, "can.route[0].sources"),
    ({"route": [route(), route(name="other")]}, "can.route[1].frame_id"),
    ({"route": [route(), route(frame_id=0x102)]}, "can.route[1].name"),
    ({"route": [route(silent=[[2.0, 1.0]])]}, "can.route[0].silent"),
    ({"route": [route(fault_flag="sensor_fault")]}, "can.route[0].fault_flag"),
    ({"route": [route()], "log": "bus.txt"}, "can.log"),
    ({"route": [route()], "mode": "fast"}, "can.mode"),
    ({"route": [route(recovery_frames=0)]}, "can.route[0].recovery_frames"),
    ({"route": [route(encoding="float")]}, "can.route[0].encoding"),
    ({"route": [route()], "wake_margin": -1e-5}, "can.wake_margin"),
    ({"route": [route()], "wake_margin": 0.3 * 2 * H + 1e-6}, "can.wake_margin"),    # more than half the step
    ({"route": [route()], "wake_margin": True}, "can.wake_margin"),
    ({"route": [route()], "wake_margin": float("nan")}, "can.wake_margin"),
])
def test_each_mistake_is_named(section, key):
    assert key in keys_of(section)


def test_every_problem_is_reported_at_once_and_parse_raises():
    section = {"route": [route(drop=2.0, jitter=-1.0)], "colour": "red"}
    problems = validate(section, H)
    assert {p.key for p in problems} == {"can.colour", "can.route[0].drop", "can.route[0].jitter"}
    with pytest.raises(CanConfigError) as info:
        parse(section, H, source="scenarios/x.toml")
    assert "scenarios/x.toml" in str(info.value) and "can.route[0].drop" in str(info.value)


def test_four_joints_fit_an_fd_frame():
    sources = [f"master.count[{j}]" for j in range(1, 5)]
    dests = [f"controller.q_m[{j}]" for j in range(1, 5)]
    assert validate({"fd": True, "route": [route(sources=sources, destinations=dests, scale=[1.0] * 4)]}, H) == []


def test_routes_may_share_a_fault_flag_but_not_with_a_data_destination():
    shared = {"route": [route(fault_flag="controller.sensor_fault"),
                        route(name="other", frame_id=0x102, destinations=["controller.q_s[1]"],
                              fault_flag="controller.sensor_fault")]}
    assert validate(shared, H) == []
    clash = {"route": [route(fault_flag="controller.q_s[1]"),
                       route(name="other", frame_id=0x102, destinations=["controller.q_s[1]"])]}
    assert "can.route[0].fault_flag" in keys_of(clash)


def test_a_wake_margin_up_to_half_the_step_is_accepted():
    assert parse({"route": [route()], "wake_margin": 1e-4}, H).wake_margin == 1e-4
    assert validate({"route": [route()], "wake_margin": 0.5 * H}, H) == []


def test_the_pacer_with_a_wake_margin_never_wakes_before_a_deadline():
    """The margin ends the sleep early; the rest is waited awake, so no point starts before its deadline."""
    import time
    from orchestrator.can.realtime import Pacer
    pacer = Pacer(H, 40, 1, (1, 2), 0x7FF, 1.0, wake_margin=2e-4)
    pacer.origin = time.monotonic()
    pacer.wake[0] = pacer.clock()
    for n in range(40):
        pacer.wait(n)
    deadlines = pacer.phase + H * __import__("numpy").arange(1, 41)
    assert (pacer.wake[1:] >= deadlines).all()
