"""CAN security (issue 14 #7): frames matched by (id, extended flag, FD flag, length); a per-route
plausibility limit on the count change; SecOC-style authentication (truncated HMAC-SHA256 over id,
freshness and payload): forged, tampered and replayed frames counted exactly as auth_errors, never
delivered, and the receive timeout fires while only forged frames arrive. Attacks are frames an
intruder puts on the same virtual bus, built independently here with hmac/hashlib and the CRC."""
from __future__ import annotations

import hashlib
import hmac
import json
import math
import os
import re
import struct
from pathlib import Path

import can
import numpy as np
import pytest

from can_harness import H, counts_at, run_virtual, section
from orchestrator.can import build_channels, parse
from orchestrator.can.crc import crc8_sae_j1850
from orchestrator.can.errors import CanConfigError
from orchestrator.cli import main
from orchestrator.execution import run_scenario
from orchestrator.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
KEY_ENV = "ROBOSYNC_TEST_CAN_KEY"
KEY = bytes(range(1, 33))
WRONG_KEY = bytes(range(101, 133))
SCALE = 2 * math.pi / 8000


@pytest.fixture
def key_env(monkeypatch):
    monkeypatch.setenv(KEY_ENV, KEY.hex())
    return KEY_ENV


def channel_of(sec: dict, name: str):
    sec = {**sec, "interface": "virtual", "channel": f"security-{name}-{os.getpid()}"}
    channel, = build_channels(parse(sec, H), H)
    return channel, can.Bus(interface="virtual", channel=sec["channel"])


def classic_frame(counts: list[int], seq: int) -> bytes:
    """Independent classic layout: two 24-bit counts, reserved byte, Seq, CRC-8 SAE J1850."""
    data = bytearray(8)
    for j, c in enumerate(counts):
        data[3 * j:3 * j + 3] = (c & 0xFFFFFF).to_bytes(3, "little")
    data[6] = seq & 0xFF
    data[7] = crc8_sae_j1850(data[:7])
    return bytes(data)


def authenticated_frame(counts: list[int], n: int, key: bytes, frame_id: int = 0x101) -> bytes:
    """Independent FD_AUTH layout: 32-bit counts, MAC = HMAC-SHA256(key, id32 || n64 || bytes 0..55)[:4]
    in bytes 56..59, Seq = n mod 256 in byte 62, CRC over bytes 0..62 in byte 63."""
    data = bytearray(64)
    for j, c in enumerate(counts):
        data[4 * j:4 * j + 4] = struct.pack("<i", c)
    mac = hmac.new(key, struct.pack("<IQ", frame_id, n) + bytes(data[:56]), hashlib.sha256).digest()[:4]
    data[56:60] = mac
    data[62] = n & 0xFF
    data[63] = crc8_sae_j1850(data[:63])
    return bytes(data)


def auth_section(key_env: str, **route) -> dict:
    return {**section(joints=2, fd=True, scale=SCALE, **route), "auth": "hmac-sha256", "auth_key_env": key_env}


def truth(k: int, joints: int = 2) -> list[float]:
    return [float(c) * SCALE * (j + 1) for j, c in enumerate(counts_at(k, joints))]


def drive(channel, steps: int, intrude=None, counts=counts_at):
    """Sender and receiver at each step; `intrude(k)` puts its frames on the bus just before the
    genuine frame of step k (the order that made a forged frame win without these defences)."""
    delivered, fault = [], []
    for k in range(steps):
        t = k * H
        if intrude is not None:
            intrude(k)
        channel.send(k, t, counts(k, 2))
        delivered.append(channel.receive(k, t))
        fault.append(channel.fault_outputs()[channel.fault_key])
    return delivered, fault


# ---------------------------------------------------------------- matching by (id, extended, FD, length)

def test_frames_are_matched_by_id_extended_fd_and_length():
    channel, intruder = channel_of(section(scale=SCALE), "match")
    try:
        def intrude(k):
            if k == 5:
                good = classic_frame(counts_at(k, 2), k)     # right content, wrong identity or format
                intruder.send(can.Message(arbitration_id=0x101, is_extended_id=True, data=good))
                intruder.send(can.Message(arbitration_id=0x101, is_extended_id=False, is_fd=True, data=good))
                intruder.send(can.Message(arbitration_id=0x101, is_extended_id=False, data=good[:7]))
                intruder.send(can.Message(arbitration_id=0x101, is_extended_id=True, is_fd=True,
                                          data=good + bytes(4)))
        delivered, _ = drive(channel, 10, intrude)
        rx = channel.statistics()["receiver"]
        assert rx["format_errors"] == 1 and rx["length_errors"] == 1 and rx["delivered"] == 10
        assert rx["received"] == 12 and rx["duplicates"] == 0
        assert channel.transport.counts["foreign"] == 2      # the two 29-bit frames 0x101
    finally:
        intruder.shutdown()
        channel.close()


def test_an_extended_and_a_classic_route_with_the_same_number_are_separate():
    sec = {"route": [
        {**section(scale=SCALE)["route"][0]},
        {"name": "other", "frame_id": 0x101, "extended": True, "sources": ["slave.count[1]"],
         "destinations": ["controller.q_s[1]"], "scale": [1.0]}]}
    config = parse(sec, H)
    assert [r.extended for r in config.routes] == [False, True]
    sec = {**sec, "interface": "virtual", "channel": f"security-two-{os.getpid()}"}
    classic, extended = build_channels(parse(sec, H), H)
    try:
        for k in range(6):
            classic.send(k, k * H, counts_at(k, 2))
            extended.send(k, k * H, [1000 + k])
            assert classic.receive(k, k * H) == truth(k)
            assert extended.receive(k, k * H) == [1000.0 + k]
        for ch in (classic, extended):
            assert ch.statistics()["receiver"]["delivered"] == 6
    finally:
        classic.close()
        extended.close()
    with pytest.raises(CanConfigError, match="needs a 29-bit identifier"):
        parse({"route": [{**section()["route"][0], "frame_id": 0x800, "extended": False}]}, H)


# ---------------------------------------------------------------- plausibility

def test_a_jump_beyond_the_velocity_limit_is_counted_and_not_delivered():
    # limit: 100 counts per period -> a change of at most 100 * periods + 1 counts passes
    limit = 100 * SCALE / H
    sec = section(joints=1, scale=SCALE, max_velocity=[limit])
    channel, intruder = channel_of(sec, "plausible")
    script = [0, 101, 204, 204, 8_000_000, 305]     # +101 ok, +103 no, +103 over 2 periods ok, jump no, +101 ok
    try:
        delivered = []
        for k, count in enumerate(script):
            channel.send(k, k * H, [count])
            delivered.append(channel.receive(k, k * H))
        assert delivered == [[0.0], [101 * SCALE], None, [204 * SCALE], None, [305 * SCALE]]
        rx = channel.statistics()["receiver"]
        assert rx["implausible"] == 2 and rx["delivered"] == 4 and rx["missing"] == 2   # like a CRC error
    finally:
        intruder.shutdown()
        channel.close()


def test_a_forged_804_rad_jump_with_the_current_counter_is_refused_and_the_genuine_frame_delivered():
    sec = section(scale=SCALE, max_velocity=[1000.0, 1000.0])    # rad/s (the fake source moves <= 490)
    channel, intruder = channel_of(sec, "jump")
    jump = int(round(804 / SCALE / 2))                          # counts; joint 2 has scale 2*SCALE
    try:
        def intrude(k):                                          # before the genuine frame of step k
            if k % 3 == 1:
                intruder.send(can.Message(arbitration_id=0x101, is_extended_id=False,
                                          data=classic_frame([counts_at(k, 2)[0], jump], k)))
        delivered, _ = drive(channel, 30, intrude)
        rx = channel.statistics()["receiver"]
        assert rx["implausible"] == 10 and rx["delivered"] == 30 and rx["duplicates"] == 0
        assert delivered == [truth(k) for k in range(30)]
    finally:
        intruder.shutdown()
        channel.close()


# ---------------------------------------------------------------- authentication

def test_the_authenticated_frame_is_the_documented_layout(key_env):
    channel, intruder = channel_of(auth_section(key_env), "layout")
    listener = intruder                                       # an independent node on the same bus
    try:
        channel.send(0, 0.0, counts_at(0, 2))
        channel.send(1, H, counts_at(1, 2))
        frames = []
        while (msg := listener.recv(timeout=0)) is not None:
            frames.append(msg)
        assert [bytes(m.data) for m in frames] == [authenticated_frame(counts_at(n, 2), n, KEY) for n in (0, 1)]
        assert all(m.is_fd and len(m.data) == 64 for m in frames)
    finally:
        intruder.shutdown()
        channel.close()


def test_forged_tampered_and_replayed_frames_are_auth_errors_never_delivered(key_env):
    channel, intruder = channel_of(auth_section(key_env), "attacks")
    sent: dict[int, bytes] = {}
    expected = {"forged": 0, "replayed": 0}

    def send(data):
        intruder.send(can.Message(arbitration_id=0x101, is_extended_id=False, is_fd=True, data=data))

    def intrude(k):
        sent[k] = authenticated_frame(counts_at(k, 2), k, KEY)   # what the genuine sender put on the bus
        if k % 4 == 1:                          # forged with the wrong key, current counter, valid CRC
            send(authenticated_frame([c + 7 for c in counts_at(k, 2)], k, WRONG_KEY))
            expected["forged"] += 1
        if k % 4 == 2:                          # tampered genuine frame of step k: CRC fixed up, MAC kept
            data = bytearray(sent[k])
            data[0] ^= 0x10
            data[63] = crc8_sae_j1850(data[:63])
            send(bytes(data))
            expected["forged"] += 1
        if k % 4 == 3 and k >= 3:               # replay of a genuine frame 3 periods old (inside the window)
            send(sent[k - 3])
            expected["replayed"] += 1
        if k in (300, 301):                     # replay 256 periods later: same Seq, wrong freshness -> MAC
            send(sent[k - 256])
            expected["forged"] += 1
    try:
        delivered, fault = drive(channel, 320, intrude)
        rx = channel.statistics()["receiver"]
        assert rx["auth_forged"] == expected["forged"] and rx["auth_replayed"] == expected["replayed"]
        assert rx["auth_errors"] == expected["forged"] + expected["replayed"]
        assert rx["duplicates"] == rx["out_of_order"] == rx["crc_errors"] == 0
        assert rx["delivered"] == 320 and set(fault) == {0.0}
        assert delivered == [truth(k) for k in range(320)]
    finally:
        intruder.shutdown()
        channel.close()


def test_the_timeout_fires_while_only_forged_frames_arrive(key_env):
    silent = (20 * H, 40 * H)                   # the genuine sender is silent for steps 20..39
    channel, intruder = channel_of(auth_section(key_env, silent=[list(silent)]), "timeout")

    def intrude(k):
        if 20 <= k < 40:
            intruder.send(can.Message(arbitration_id=0x101, is_extended_id=False, is_fd=True,
                                      data=authenticated_frame(counts_at(k, 2), k, WRONG_KEY)))
    try:
        delivered, fault = drive(channel, 60, intrude)
        rx = channel.statistics()["receiver"]
        assert rx["auth_errors"] == rx["auth_forged"] == 20 and rx["timeouts"] == 1
        # timeout 10 periods after the last genuine sample (t = 19 H): raised at step 30, cleared at 40
        assert fault == [0.0] * 30 + [1.0] * 10 + [0.0] * 20
        assert all(v is None for v in delivered[20:40])
    finally:
        intruder.shutdown()
        channel.close()


def test_injected_faults_on_an_authenticated_route_are_counted_exactly(key_env):
    steps, seed = 600, 5
    trace = run_virtual(auth_section(key_env, duplicate=0.1, corrupt=0.1, seed=seed, timeout=1.0), steps)
    u = np.random.default_rng(seed).random((steps, 6))
    corrupted, duplicated = u[:, 3] < 0.1, u[:, 1] < 0.1
    rx = trace.stats["receiver"]
    # faults.py: a corrupted frame's duplicate is corrupted too; an intact copy is a replay
    assert rx["crc_errors"] == int(corrupted.sum() + (corrupted & duplicated).sum())
    assert rx["auth_replayed"] == rx["auth_errors"] == int((duplicated & ~corrupted).sum())
    assert rx["delivered"] == int((~corrupted).sum()) and rx["duplicates"] == 0
    for k in range(steps):
        assert trace.delivered[k] == (None if corrupted[k] else truth(k)), k


# ---------------------------------------------------------------- configuration and the flex1 run

def flex1_can_text(extra_bus: str = "") -> str:
    text = (ROOT / "scenarios" / "flex1_can.toml").read_text(encoding="utf-8")
    text = text.replace('fmu = "../fmus/', f'fmu = "{(ROOT / "fmus").as_posix()}/')
    return text.replace('mode = "lockstep"', f'mode = "lockstep"\n{extra_bus}', 1)


def test_flex1_can_with_authentication_gives_the_same_results(tmp_path, key_env):
    for name in ("Flex1MasterRobot", "Flex1SlavePlant", "Flex1SlaveController"):
        if not (ROOT / "fmus" / "dist" / "fmi2" / f"{name}.fmu").is_file():
            pytest.fail(f"fmus/dist/fmi2/{name}.fmu is missing: run `make fmus` first")
    runs = {}
    for label, extra in (("plain", ""), ("auth", f'fd = true\nauth = "hmac-sha256"\nauth_key_env = "{key_env}"')):
        path = tmp_path / f"{label}.toml"
        path.write_text(flex1_can_text(extra), encoding="utf-8")
        scenario = load_scenario(path)
        scenario.stop_time, scenario.record_interval = 1.0, None
        scenario.write_csv = scenario.write_plots = False
        result, memory, summary = run_scenario(scenario, tmp_path / label)
        assert result.completed, result.error
        runs[label] = (memory, summary)
    (plain, _), (auth, summary) = runs["plain"], runs["auth"]
    assert len(plain.time) == 2001
    for name in plain.names:
        assert np.array_equal(plain[name], auth[name]), name
    routes = [c for c in summary["channels"] if c.get("kind") == "can"]
    assert all(c["authenticated"] and c["fd"] and c["receiver"]["delivered"] == 2001 for c in routes)
    assert KEY.hex() not in json.dumps(summary)


@pytest.mark.parametrize("extra,key,reason", [
    ('auth = "hmac-sha256"\nauth_key_env = "ROBOSYNC_NO_SUCH_KEY"\nfd = true', "can.auth_key_env", "is not set"),
    ('auth = "hmac-sha256"\nauth_key_env = "ROBOSYNC_TEST_CAN_KEY"', "can.route[0].fd", "CAN FD"),
    ('auth = "hmac-sha256"\nfd = true', "can.auth_key_env", "exactly one of"),
    ('auth = "hmac-sha256"\nfd = true\nauth_key_file = "missing.key"', "can.auth_key_file", "cannot read"),
    ('auth = "hmac-sha256"\nfd = true\nauth_key_file = "short.key"', "can.auth_key_file", "at least 16"),
    ('auth = "hmac-sha256"\nfd = true\nauth_key = "00112233445566778899aabbccddeeff"', "can.auth_key",
     "never written into a scenario"),
    ('auth = "md5"', "can.auth", "must be one of"),
])
def test_bad_authentication_settings_are_named(tmp_path, capsys, key_env, extra, key, reason):
    (tmp_path / "short.key").write_bytes(b"0011")
    path = tmp_path / "bad.toml"
    path.write_text(flex1_can_text(extra), encoding="utf-8")
    assert main(["validate", str(path)]) == 3
    err = capsys.readouterr().err
    assert key in err and reason in err and "Traceback" not in err, err


def test_a_key_file_relative_to_the_scenario_works(tmp_path):
    (tmp_path / "bus.key").write_text(KEY.hex() + "\n")
    path = tmp_path / "keyfile.toml"
    path.write_text(flex1_can_text('fd = true\nauth = "hmac-sha256"\nauth_key_file = "bus.key"'), encoding="utf-8")
    assert main(["run", str(path), "--stop-time", "0.01", "--no-plots", "--no-progress",
                 "--output", str(tmp_path / "out")]) == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert all(c["receiver"]["delivered"] == 21 for c in summary["channels"] if c.get("kind") == "can")
    assert KEY.hex() not in (tmp_path / "out" / "summary.json").read_text()
