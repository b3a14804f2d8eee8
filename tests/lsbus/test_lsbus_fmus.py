"""The FMI-LS-BUS FMUs (fmus/dist/fmi3-lsbus/): conformance (fmpy validate, terminals, manifest), a direct
CanEncoderTx -> CanEncoderRx run on tests/lsbus/lsbus_master.py (counts arrive decoded; corrupted, duplicated,
lost, reordered and foreign frames counted as injected), the same nodes through CanBusSimulation (seeded bus
errors retransmitted, delivery times from the shared timing model), timeouts, authentication, bad input and the
FMU state."""
import ctypes
import os
import struct
import xml.etree.ElementTree as ET
import zipfile

import pytest
from fmpy.validation import validate_fmu

from orchestrator import _clib
from orchestrator.can import lsbus
from tests.fmu import fmus
from tests.lsbus.lsbus_master import Master

NAMES = fmus.LSBUS_NAMES
DIRECT = [("tx", "CanBus", "rx", "CanBus"), ("rx", "CanBus", "tx", "CanBus")]
VIA_BUS = [("tx", "CanBus", "bus", "Node1"), ("bus", "Node1", "tx", "CanBus"),
           ("rx", "CanBus", "bus", "Node2"), ("bus", "Node2", "rx", "CanBus")]
COUNTERS = ("received", "corrupted", "lost", "duplicated", "reordered", "implausible", "foreign", "auth_errors")


def archive(name):
    path = fmus.lsbus_archive(name)
    if not path.is_file():
        pytest.fail(f"{path} missing: run `make fmus`")
    return path


def counters(m, rx="rx"):
    return {c: m.get_int(rx, c)[0] for c in COUNTERS}


def test_the_three_fmus_are_discovered():
    assert sorted(NAMES) == ["CanBusSimulation", "CanEncoderRx", "CanEncoderTx"]


@pytest.mark.parametrize("name", NAMES)
def test_validate_terminals_manifest(name):
    path = archive(name)
    assert validate_fmu(str(path)) == []
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
        assert not any(n.startswith("binaries/linux64") for n in names)        # FMI 3 only
        terminals = ET.fromstring(z.read("terminalsAndIcons/terminalsAndIcons.xml"))
        manifest = ET.fromstring(z.read("extra/org.fmi-standard.fmi-ls-bus/fmi-ls-manifest.xml"))
        md = ET.fromstring(z.read("modelDescription.xml"))
    variables = {v.get("name"): v for v in md.find("ModelVariables")}
    found = terminals.findall("Terminals/Terminal")
    assert len(found) == (16 if name == "CanBusSimulation" else 1)
    for t in found:
        assert (t.get("terminalKind"), t.get("matchingRule")) == ("org.fmi-ls-bus.network-terminal",
                                                                  "org.fmi-ls-bus.transceiver")
        members = {m.get("memberName"): m.get("variableName") for m in t.findall("TerminalMemberVariable")}
        assert sorted(members) == ["Rx_Clock", "Rx_Data", "Tx_Clock", "Tx_Data"]
        for member, var in members.items():
            v = variables[var]
            assert v.tag == ("Clock" if member.endswith("Clock") else "Binary")
            if v.tag == "Binary":
                assert v.get("mimeType") == 'application/org.fmi-standard.fmi-ls-bus.can; version="1.0.0"'
                assert v.get("clocks") == variables[members[member.replace("Data", "Clock")]].get("valueReference")
        assert variables[members["Rx_Clock"]].get("intervalVariability") == "triggered"
        assert variables[members["Tx_Clock"]].get("causality") == ("input" if name == "CanBusSimulation"
                                                                    else "output")
    ns = "{http://fmi-standard.org/fmi-ls-manifest}"
    assert manifest.get(f"{ns}fmi-ls-name") == "org.fmi-standard.fmi-ls-bus"
    assert manifest.get(f"{ns}fmi-ls-version") == "1.0.0"
    assert manifest.get("isBusSimulationFMU") == ("true" if name == "CanBusSimulation" else "false")
    assert md.find("CoSimulation").get("hasEventMode") == "true"


def _ops(data: bytes) -> list:
    return lsbus.decode_all(data)


def _encode_all(ops) -> bytes:
    return b"".join(lsbus.encode(op) for op in ops)


def test_direct_counts_arrive_and_faults_are_counted():
    """20 frames sent directly; the test master alters the Tx_Data of chosen steps: a flipped data bit (CRC),
    a frame sent twice, a frame removed, two frames swapped, a frame of another identifier added."""
    plan = {3: "corrupt", 5: "duplicate", 8: "drop", 11: "hold", 12: "release", 15: "foreign"}
    held = []
    step = {"k": 0}
    frames_seen = []

    def tap(src, dst, data):
        if src != "tx":
            return data
        ops = _ops(data)
        frames = [op for op in ops if isinstance(op, lsbus.CanTransmit)]
        if not frames:
            return data
        what = plan.get(step["k"])
        frames_seen.append(step["k"])
        rest = [op for op in ops if not isinstance(op, lsbus.CanTransmit)]
        if what == "corrupt":
            f = frames[0]
            frames = [lsbus.CanTransmit(f.id, bytes([f.data[0] ^ 0x04]) + f.data[1:])]
        elif what == "duplicate":
            frames = frames + frames
        elif what == "drop":
            frames = []
        elif what == "hold":
            held.extend(frames)
            frames = []
        elif what == "release":
            frames = frames + held          # the held (older) frame arrives after the newer one
        elif what == "foreign":
            frames = frames + [lsbus.CanTransmit(0x155, bytes(8))]
        return _encode_all(rest + frames)

    m = Master({"tx": archive("CanEncoderTx"), "rx": archive("CanEncoderRx")}, DIRECT,
               structural={"tx": {"n": 2}, "rx": {"n": 2}}, parameters={"rx": {"scale": [0.001, -0.25]}})
    m.tap = tap
    try:
        sent = []

        def feed(m):
            step["k"] += 1
            counts = [1000 * step["k"] - 7, -3 * step["k"]]
            sent.append(counts)
            m.set("tx", "count", counts)
        m.run_until(0.01, 0.0005, before_step=feed)
        got = counters(m)
        # received: the frame of the initial event (count's start values, sample 0) + 20 - 1 dropped + 1 duplicate;
        # lost: the dropped sample and the corrupted one (its sample never arrived valid); the held frame was
        # first counted lost, then reordered
        assert got == {"received": 1 + 20 - 1 + 1, "corrupted": 1, "lost": 2, "duplicated": 1, "reordered": 1,
                       "implausible": 0, "foreign": 1, "auth_errors": 0}
        assert m.get_int("rx", "count", 2) == sent[-1]
        assert m.get_real("rx", "q", 2) == [sent[-1][0] * 0.001, sent[-1][1] * -0.25]
        assert not m.get_bool("rx", "fault")
        assert m.get_int("tx", "frames") == [1 + 20]
    finally:
        m.close()


def test_the_frame_carries_the_count_set_in_the_event_once_per_tick():
    """CanEncoderTx builds a tick's frame at the event's first read from count as the importer set it there (not
    the count held over the step); a second read of Tx_Data in the same event returns the same bytes (a count
    set in between does not enter it); the sequence counter moves by one per frame. The classic frame of
    orchestrator/can/encoders.dbc: two signed 24-bit little-endian counts, byte 6 the sequence counter."""
    m = Master({"tx": archive("CanEncoderTx")}, [], structural={"tx": {"n": 2}})
    try:
        node = m.nodes["tx"]
        fmu, tx_data, tx_clock = node.fmu, node.vr("CanBus.Tx_Data"), node.vr("CanBus.Tx_Clock")
        h, sequences = 0.0005, []
        for k in range(3):
            m.set("tx", "count", [-100 - k, 3])                     # held over the step
            event, *_ = fmu.doStep(k * h, h)
            assert event
            fmu.enterEventMode()
            m.set("tx", "count", [1000 * (k + 1), -7 - k])          # the inputs of t_k+1, set in the event
            assert fmu.getClock([tx_clock])[0]
            first = fmu.getBinary([tx_data])[0]
            m.set("tx", "count", [5, 5])
            assert fmu.getBinary([tx_data])[0] == first
            frame, = [op for op in _ops(first) if isinstance(op, lsbus.CanTransmit)]
            counts = [int.from_bytes(frame.data[3 * j:3 * j + 3], "little", signed=True) for j in (0, 1)]
            assert counts == [1000 * (k + 1), -7 - k]
            sequences.append(frame.data[6])
            fmu.updateDiscreteStates()
            fmu.enterStepMode()
        assert sequences == [1, 2, 3]          # 0: the frame of the initial event
        assert m.get_int("tx", "frames") == [1 + 3]
    finally:
        m.close()


def test_timeout_fault_of_a_silent_sender():
    """The sender stops after 5 ms (its frames removed): fault rises once timeout (2 ms) has passed."""
    m = Master({"tx": archive("CanEncoderTx"), "rx": archive("CanEncoderRx")}, DIRECT,
               parameters={"rx": {"timeout": 0.002}})
    m.tap = lambda src, dst, data: (data if src != "tx" or m.time <= 0.005 + 1e-12 else
                                    _encode_all(op for op in _ops(data) if not isinstance(op, lsbus.CanTransmit)))
    faults = []
    try:
        m.run_until(0.01, 0.0005, before_step=lambda m: faults.append((round(m.time, 6), m.get_bool("rx", "fault"))))
        rising = next(t for t, f in faults if f)
        assert all(not f for t, f in faults if t <= 0.007) and rising == pytest.approx(0.0075)
    finally:
        m.close()


def splitmix64_draws(seed: int):
    """splitmix64 (Vigna), top 53 bits / 2^53: src_c/lsbus/README.md's draw, written again here."""
    state = seed
    while True:
        state = (state + 0x9E3779B97F4A7C15) & (2**64 - 1)
        z = state
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & (2**64 - 1)
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & (2**64 - 1)
        z ^= z >> 31
        yield (z >> 11) / 2.0**53


def test_through_the_bus_fmu_with_seeded_errors():
    """Tx (period 0.5 ms) -> CanBusSimulation (500 kbit/s, p = 0.3, seed 7) -> Rx. Every attempt draws once;
    the errors equal the draws below p, each errored frame is retransmitted, all frames arrive in order, and
    each frame's delivery follows its (last) attempt's start by the frame time of the shared model."""
    p, seed = 0.3, 7
    arrivals = []

    def tap(src, dst, data):
        if src == "bus" and dst == "rx":
            arrivals.extend((m.time, op) for op in _ops(data) if isinstance(op, lsbus.CanTransmit))
        if src == "tx" and m.time > 0.010 + 1e-12:      # 21 frames (0, 0.5 .. 10 ms), then silence: all arrive
            return _encode_all(op for op in _ops(data) if not isinstance(op, lsbus.CanTransmit))
        return data

    m = Master({"tx": archive("CanEncoderTx"), "rx": archive("CanEncoderRx"), "bus": archive("CanBusSimulation")},
               VIA_BUS, structural={"tx": {"n": 2}, "rx": {"n": 2}},
               parameters={"tx": {"period": 0.0005}, "bus": {"error_probability": p, "seed": seed}})
    m.tap = tap
    try:
        m.run_until(0.0125, 0.0005, before_step=lambda m: m.set("tx", "count", [round(m.time * 1e5), 7]))
        delivered = m.get_int("bus", "frames")[0]
        errors = m.get_int("bus", "bus_errors")[0]
        draws = splitmix64_draws(seed)
        expected_errors = 0
        for _ in range(delivered):          # each delivered frame: failed attempts until a draw >= p
            while next(draws) < p:
                expected_errors += 1
        assert delivered == 21 and errors == expected_errors > 0
        assert m.get_int("tx", "bus_errors") == [errors] and m.get_int("tx", "confirmed") == [delivered]
        # in order: the frame of the initial event (count's start value 0), then each with the count this master
        # set at the start of the step it was sent at the end of (it sets the next inputs after the event)
        assert [op.data[0] for _, op in arrivals] == [0] + [(50 * k) & 0xFF for k in range(20)]
        got = counters(m)
        assert got["received"] == delivered and got["lost"] == got["duplicated"] == got["corrupted"] == 0
        assert m.get_int("bus", "bus_baud_rate") == [500000]
        lib = _clib.lsbus_library()
        f = _clib.CanFrame(id=0x101, length=8)
        ctypes.memmove(f.data, arrivals[0][1].data, 8)
        bits = _clib.CanFrameBits()
        assert lib.can_frame_bit_length(ctypes.byref(f), ctypes.byref(bits)) == 0
        # the first frame: sent at 0 (the initial event); it arrives one frame time (per failed attempt one more)
        # later
        first_attempts = 1
        draws = splitmix64_draws(seed)
        while next(draws) < p:
            first_attempts += 1
        assert arrivals[0][0] == pytest.approx(first_attempts * bits.total / 500000, abs=1e-12)
    finally:
        m.close()


def test_auth_frames_verify_and_a_wrong_key_is_counted(monkeypatch):
    key = "00112233445566778899aabbccddeeff"
    monkeypatch.setenv("ROBOSYNC_CAN_KEY", key)
    params = {"fd": True, "auth": True, "frame_id": 0x111}
    m = Master({"tx": archive("CanEncoderTx"), "rx": archive("CanEncoderRx")}, DIRECT,
               structural={"tx": {"n": 4}, "rx": {"n": 4}}, parameters={"tx": params, "rx": params})
    try:
        m.run_until(0.005, 0.0005, before_step=lambda m: m.set("tx", "count", [1, 2, 3, int(m.time * 1e4)]))
        assert counters(m)["received"] == 1 + 10 and counters(m)["auth_errors"] == 0     # + the initial event's
        assert m.get_int("rx", "count", 4) == [1, 2, 3, 45]
    finally:
        m.close()
    m = Master({"tx": archive("CanEncoderTx")}, [], structural={"tx": {"n": 4}}, parameters={"tx": params})
    monkeypatch.setenv("ROBOSYNC_CAN_KEY", "ff" * 16)          # the receiver has another key
    rx = Master({"rx": archive("CanEncoderRx")}, [], structural={"rx": {"n": 4}}, parameters={"rx": params})
    try:
        tx_node, rx_node = m.nodes["tx"].fmu, rx.nodes["rx"].fmu
        data = tx_node.getBinary([m.nodes["tx"].vr("CanBus.Tx_Data")])[0]   # Configuration of the first event
        for fmu in (tx_node, rx_node):
            fmu.doStep(0.0, 0.0005)
            fmu.enterEventMode()
        data = tx_node.getBinary([m.nodes["tx"].vr("CanBus.Tx_Data")])[0]
        rx_node.setBinary([rx.nodes["rx"].vr("CanBus.Rx_Data")], [data])
        rx_node.setClock([rx.nodes["rx"].vr("CanBus.Rx_Clock")], [True])
        assert rx.get_int("rx", "auth_errors") == [1] and rx.get_int("rx", "received") == [1]
    finally:
        m.close()
        rx.close()


def test_bad_input_is_refused_with_a_message():
    m = Master({"rx": archive("CanEncoderRx")}, [])
    node = m.nodes["rx"]
    try:
        vr = node.vr("CanBus.Rx_Data")
        with pytest.raises(Exception):
            node.fmu.setBinary([vr], [bytes(4096)])                    # above maxSize
        assert any("maxSize" in msg for _, msg in node.log)
        with pytest.raises(Exception):
            node.fmu.setClock([node.vr("CanBus.Tx_Clock")], [True])    # an output clock
        garbage = struct.pack("<II", 0x10, 200) + bytes(10)            # Length past the end
        node.fmu.doStep(0.0, 0.001)
        node.fmu.enterEventMode()
        node.fmu.setBinary([vr], [garbage])
        node.fmu.setClock([node.vr("CanBus.Rx_Clock")], [True])
        assert m.get_int("rx", "received") == [0]
        assert any("refused" in msg for _, msg in node.log)
        node.fmu.enterStepMode()
        with pytest.raises(Exception):
            node.fmu.getClock([node.vr("CanBus.Tx_Clock")])           # not in Step Mode
    finally:
        m.close()
    with pytest.raises(Exception):                                     # 3 joints in a classic frame
        Master({"tx": archive("CanEncoderTx")}, [], structural={"tx": {"n": 3}})


def test_fmu_state_restores_the_receiver():
    """Get the Rx's state after 5 frames, run on, restore (also through serialization): the counters and counts
    come back."""
    m = Master({"tx": archive("CanEncoderTx"), "rx": archive("CanEncoderRx")}, DIRECT)
    try:
        feed = lambda m: m.set("tx", "count", [int(round(m.time * 1e4))])
        m.run_until(0.0025, 0.0005, before_step=feed)
        rx = m.nodes["rx"].fmu
        state = rx.getFMUState()
        blob = rx.serializeFMUState(state)
        before = (counters(m), m.get_int("rx", "count"))
        m.run_until(0.005, 0.0005, before_step=feed)
        after = (counters(m), m.get_int("rx", "count"))
        assert after != before
        restored = rx.deserializeFMUState(blob)
        rx.setFMUState(restored)
        assert (counters(m), m.get_int("rx", "count")) == before
        rx.freeFMUState(state)
        rx.freeFMUState(restored)
    finally:
        m.close()
