"""CRC-8, the shipped DBC and the frame codec, against facts written here."""
from __future__ import annotations

import math
import random
import struct

import cantools
import pytest

from orchestrator.can import dbc
from orchestrator.can.codec import FrameCodec, codec_for
from orchestrator.can.crc import crc8_bitwise, crc8_sae_j1850
from orchestrator.can.errors import CountRangeError, CrcError, DbcLayoutError, EncodeRangeError, LengthError


def test_crc_check_value():
    assert crc8_sae_j1850(b"123456789") == 0x4B


@pytest.mark.parametrize("data,crc", [  # AUTOSAR SWS CRC Library, CRC-8 SAE J1850 examples
    ("00000000", 0x59), ("F20183", 0x37), ("0FAA0055", 0x79), ("00FF5511", 0xB8),
    ("332255AABBCCDDEEFF", 0xCB), ("926B55", 0x8C), ("FFFFFFFF", 0x74)])
def test_crc_autosar_vectors(data, crc):
    assert crc8_sae_j1850(bytes.fromhex(data)) == crc


def test_crc_table_matches_bitwise_definition():
    rng = random.Random(3)
    for _ in range(200):
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(70)))
        assert crc8_sae_j1850(data) == crc8_bitwise(data)


def test_shipped_dbc_is_the_generator_output_and_loads():
    assert dbc.shipped_dbc_text() == dbc.render_dbc(dbc.SHIPPED_SPECS, dbc.SHIPPED_HEADER)
    db = cantools.database.load_string(dbc.shipped_dbc_text(), database_format="dbc")
    assert {m.name for m in db.messages} >= {"MasterEncodersClassic", "MasterEncodersFD"}


@pytest.mark.parametrize("name,length,width,fd", [("MasterEncodersClassic", 8, 24, False),
                                                  ("SlaveEncodersFD", 64, 32, True),
                                                  ("TorqueCommandClassic", 8, 24, False)])
def test_dbc_layout(name, length, width, fd):
    db = cantools.database.load_string(dbc.shipped_dbc_text(), database_format="dbc")
    msg = db.get_message_by_name(name)
    assert (msg.length, msg.is_fd) == (length, fd)
    joints = [s for s in msg.signals if s.name.startswith("Joint")]
    for j, sig in enumerate(joints):
        assert (sig.start, sig.length, sig.is_signed, sig.byte_order) == (j * width, width, True, "little_endian")
    seq, crc = msg.get_signal_by_name("Seq"), msg.get_signal_by_name("Crc")
    assert (seq.start, seq.length) == (8 * (length - 2), 8) and (crc.start, crc.length) == (8 * (length - 1), 8)
    FrameCodec(msg)  # accepted by the codec


def spec(fd=False, scales=(1e-3, 2e-3), frame_id=0x101):
    return dbc.MessageSpec("Route", frame_id, fd, tuple(scales))


def test_classic_frame_bytes_written_by_hand():
    codec = codec_for(spec())
    data, saturated = codec.encode([1, -2], seq=5)
    body = bytes.fromhex("010000" "feffff" "05")  # int24 LE 1, int24 LE -2, counter
    assert saturated == 0 and data == body + bytes([crc8_sae_j1850(body)])


def test_fd_frame_bytes_written_by_hand():
    codec = codec_for(spec(fd=True, scales=(1.0,) * 4, frame_id=0x1234))
    data, _ = codec.encode([1, -1, 2**31 - 1, -(2**31 - 1)], seq=255)
    body = struct.pack("<4i", 1, -1, 2**31 - 1, -(2**31 - 1)) + bytes(46) + b"\xff"
    assert codec.message.is_extended_frame and data == body + bytes([crc8_sae_j1850(body)])


def test_round_trip_and_scale_is_the_dbc_factor():
    scales = (2 * math.pi / 8000, 0.0005)
    codec = codec_for(spec(scales=scales))
    assert codec.scales == scales
    rng = random.Random(1)
    for seq in range(300):
        counts = [rng.randint(-(2**23 - 1), 2**23 - 1) for _ in range(2)]
        frame = codec.decode(codec.encode(counts, seq)[0])
        assert frame.counts == tuple(counts) and frame.seq == seq % 256
        assert codec.positions(frame.counts) == [float(c) * s for c, s in zip(counts, scales)]


def test_every_single_bit_error_is_a_crc_error():
    for fd in (False, True):
        codec = codec_for(spec(fd=fd))
        data, _ = codec.encode([123456, -654321], 77)
        for bit in range(8 * len(data)):
            bad = bytearray(data)
            bad[bit // 8] ^= 1 << (bit % 8)
            with pytest.raises(CrcError):
                codec.decode(bytes(bad))


def test_length_and_range_errors():
    codec = codec_for(spec())
    data, _ = codec.encode([0, 0], 0)
    with pytest.raises(LengthError):
        codec.decode(data[:7])
    with pytest.raises(LengthError):
        codec.decode(data + b"\x00")
    data, saturated = codec.encode([2**23, 5], 1)  # one count past the 24-bit range
    assert saturated == 1
    with pytest.raises(CountRangeError):
        codec.decode(data)
    with pytest.raises(EncodeRangeError):
        codec.encode([-(2**23), 0], 1, saturate=False)
    with pytest.raises(EncodeRangeError):
        codec.encode([1], 1)


def test_message_without_crc_is_refused():
    text = dbc.render_dbc([spec()]).replace(" SG_ Crc ", " SG_ Check ")
    db = cantools.database.load_string(text.replace("Crc ", "Check "), database_format="dbc")
    with pytest.raises(DbcLayoutError):
        FrameCodec(db.get_message_by_name("Route"))


def test_too_many_joints_for_classic():
    with pytest.raises(DbcLayoutError):
        dbc.render_dbc([spec(scales=(1.0, 1.0, 1.0))])


@pytest.mark.parametrize("fd,joints,authenticated", [(False, 1, False), (False, 2, False), (True, 4, False),
                                                     (True, 15, False), (True, 14, True)])
def test_the_precompiled_codec_equals_cantools_frame_for_frame(fd, joints, authenticated):
    """The codec packs counts itself (layout read from cantools once): every frame equals what cantools
    encodes from the same DBC message, and cantools decodes the codec's frames to the same counts."""
    import random
    from orchestrator.can.auth import FrameAuthenticator
    from orchestrator.can.codec import codec_for
    from orchestrator.can.crc import crc8_sae_j1850
    from orchestrator.can.dbc import MessageSpec
    codec = codec_for(MessageSpec("M", 0x123, fd, (1e-3,) * joints, authenticated=authenticated))
    assert codec.slots is not None
    key = FrameAuthenticator(bytes(range(16)), 0x123, False) if authenticated else None
    rng = random.Random(7)
    for n in range(300):
        counts = [rng.randint(-codec.count_max, codec.count_max) for _ in range(joints)]
        data, saturated = codec.encode(counts, n & 0xFF, authenticator=key, freshness=n)
        values = {f"Joint{j + 1}": c for j, c in enumerate(counts)} | {"Seq": n & 0xFF, "Crc": 0}
        if authenticated:
            values["Mac"] = int.from_bytes(key.mac(n, data), "little")
        reference = bytearray(codec.message.encode(values, scaling=False, padding=False, strict=False))
        reference[-1] = crc8_sae_j1850(reference[:-1])
        assert data == bytes(reference) and saturated == 0
        raw = codec.message.decode(data, decode_choices=False, scaling=False)
        decoded = codec.decode(data)
        assert list(decoded.counts) == [raw[f"Joint{j + 1}"] for j in range(joints)] == counts
        assert decoded.seq == raw["Seq"] == n & 0xFF


def test_the_native_crc_equals_the_python_table_and_the_bitwise_reference():
    from orchestrator.can import crc
    if crc._NATIVE is None:
        pytest.fail("build/native/libstepper.so is missing: run `make native` first")
    rng = random.Random(3)
    for length in range(0, 65):
        data = bytes(rng.randrange(256) for _ in range(length))
        assert crc._NATIVE(data, length) == crc.crc8_python(data) == crc8_bitwise(data)
