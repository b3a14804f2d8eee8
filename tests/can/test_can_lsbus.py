"""FMI-LS-BUS CAN operations against byte vectors written from the standard's field tables
(8-byte header: uint32 OP code, uint32 Total Length; arguments little endian)."""
from __future__ import annotations

import can
import pytest

from orchestrator.can import lsbus
from orchestrator.can.errors import LsBusError

VECTORS = [
    (lsbus.CanTransmit(0x101, b"\x01\x02\x03"),                         # Total = 16 + 3
     "10000000" "13000000" "01010000" "00" "00" "0300" "010203"),
    (lsbus.CanTransmit(0x7FF, b"", rtr=True),
     "10000000" "10000000" "ff070000" "00" "01" "0000"),
    (lsbus.CanFdTransmit(0x18DAF110, bytes(range(8)), ide=True, brs=True, esi=False),  # Total = 17 + 8
     "11000000" "19000000" "10f1da18" "01" "01" "00" "0800" "0001020304050607"),
    (lsbus.Confirm(0x101), "20000000" "0c000000" "01010000"),
    (lsbus.BusError(0x101, lsbus.ErrorCode.CRC_ERROR, lsbus.ErrorFlag.PRIMARY_ERROR_FLAG, True),
     "31000000" "0f000000" "01010000" "04" "01" "01"),
    (lsbus.Status(lsbus.StatusKind.BUS_OFF), "41000000" "09000000" "03"),
    (lsbus.ArbitrationLost(0x102), "30000000" "0c000000" "02010000"),
    (lsbus.Configuration(1, 500000), "40000000" "0d000000" "01" "20a10700"),       # CAN baud rate, bit/s
    (lsbus.Configuration(4, 2), "40000000" "0a000000" "04" "02"),          # arbitration lost: discard, notify
]


@pytest.mark.parametrize("op,hexbytes", VECTORS)
def test_bytes_match_the_field_table(op, hexbytes):
    assert lsbus.encode(op).hex() == hexbytes
    assert lsbus.decode(bytes.fromhex(hexbytes)) == (op, len(hexbytes) // 2)


def test_buffer_of_several_operations_round_trips():
    ops = [op for op, _ in VECTORS]
    assert lsbus.decode_all(b"".join(lsbus.encode(op) for op in ops)) == ops


def test_fd_frame_of_64_bytes():
    op = lsbus.CanFdTransmit(0x111, bytes(range(64)))
    data = lsbus.encode(op)
    assert len(data) == 17 + 64 and data[4:8] == (81).to_bytes(4, "little")
    assert lsbus.decode_all(data) == [op]


@pytest.mark.parametrize("hexbytes,why", [
    ("100000", "header"),
    ("10000000" "20000000" "01010000" "00000300" "010203", "Total Length"),
    ("10000000" "13000000" "01010000" "02" "00" "0300" "010203", "boolean"),
    ("10000000" "13000000" "01010000" "00" "00" "0400" "010203", "DataLength"),
    ("99000000" "08000000", "OP code"),
    ("41000000" "09000000" "07", "StatusKind"),
    ("20000000" "0d000000" "0101000000", "Confirm"),
    ("40000000" "0a000000" "01" "20", "Configuration"),                  # a baud rate needs 4 bytes
    ("40000000" "0d000000" "05" "20a10700", "Configuration"),            # no kind 5
])
def test_malformed_buffers_raise_a_clear_error(hexbytes, why):
    with pytest.raises(LsBusError, match=why):
        lsbus.decode_all(bytes.fromhex(hexbytes))


def test_encode_refuses_what_the_standard_forbids():
    with pytest.raises(LsBusError):
        lsbus.encode(lsbus.CanTransmit(0x101, bytes(9)))
    with pytest.raises(LsBusError):
        lsbus.encode(lsbus.CanFdTransmit(0x101, bytes(13)))
    with pytest.raises(LsBusError):
        lsbus.encode(lsbus.CanTransmit(0x800, b""))


def test_python_can_message_conversion():
    msg = can.Message(arbitration_id=0x123, data=b"\xaa" * 12, is_extended_id=False, is_fd=True, bitrate_switch=True)
    op = lsbus.from_message(msg)
    assert op == lsbus.CanFdTransmit(0x123, b"\xaa" * 12, ide=False, brs=True, esi=False)
    back = lsbus.to_message(op)
    assert back.equals(msg, timestamp_delta=None)
