"""The C operation codec (src_c/lsbus, through the native library) and the Python one (orchestrator/can/lsbus.py)
agree: the same bytes for every operation both have, each decodes the other's, and they refuse the same
malformed buffers."""
import ctypes
import random

import pytest

from orchestrator import _clib
from orchestrator.can import lsbus
from orchestrator.errors import OrchestratorError

LIB = _clib.lsbus_library()
pytestmark = pytest.mark.skipif(LIB is None, reason="native library not built (make native)")


def c_encode(op: _clib.LsbusOp) -> bytes:
    buffer = ctypes.create_string_buffer(4096)
    written = ctypes.c_size_t()
    rc = LIB.lsbus_encode(ctypes.byref(op), buffer, len(buffer), ctypes.byref(written))
    assert rc == 0, LIB.lsbus_strerror(rc)
    return buffer.raw[:written.value]


def c_decode(data: bytes, offset: int = 0) -> tuple[int, _clib.LsbusOp, int, bytes]:
    """(result, op, next offset, op's data bytes)"""
    buffer = ctypes.create_string_buffer(data, max(len(data), 1))
    op, after = _clib.LsbusOp(), ctypes.c_size_t(offset)
    rc = LIB.lsbus_decode(buffer, len(data), offset, ctypes.byref(op), ctypes.byref(after))
    payload = data[op.data_offset: op.data_offset + op.data_length] if rc == 0 else b""
    return rc, op, after.value, payload


def to_c(op) -> tuple[_clib.LsbusOp, ctypes.Array]:
    data = getattr(op, "data", b"")
    keep = (ctypes.c_uint8 * max(len(data), 1)).from_buffer_copy(data.ljust(1, b"\0"))
    c = _clib.LsbusOp(data_length=len(data), data=ctypes.addressof(keep))
    if isinstance(op, lsbus.CanTransmit):
        c.op, c.id, c.ide, c.rtr = 0x10, op.id, op.ide, op.rtr
    elif isinstance(op, lsbus.CanFdTransmit):
        c.op, c.id, c.ide, c.brs, c.esi = 0x11, op.id, op.ide, op.brs, op.esi
    elif isinstance(op, lsbus.Confirm):
        c.op, c.id = 0x20, op.id
    elif isinstance(op, lsbus.BusError):
        c.op, c.id, c.error_code, c.error_flag, c.is_sender = 0x31, op.id, op.error_code, op.error_flag, op.is_sender
    elif isinstance(op, lsbus.Status):
        c.op, c.status = 0x41, op.status
    return c, keep


def from_c(c: _clib.LsbusOp, payload: bytes):
    if c.op == 0x10:
        return lsbus.CanTransmit(c.id, payload, bool(c.ide), bool(c.rtr))
    if c.op == 0x11:
        return lsbus.CanFdTransmit(c.id, payload, bool(c.ide), bool(c.brs), bool(c.esi))
    if c.op == 0x20:
        return lsbus.Confirm(c.id)
    if c.op == 0x31:
        return lsbus.BusError(c.id, lsbus.ErrorCode(c.error_code), lsbus.ErrorFlag(c.error_flag), bool(c.is_sender))
    if c.op == 0x41:
        return lsbus.Status(lsbus.StatusKind(c.status))
    raise AssertionError(f"op 0x{c.op:X}")


OPS = [
    lsbus.CanTransmit(0x101, bytes(range(8))),
    lsbus.CanTransmit(0x1ABCDEF0, b"\x01", ide=True, rtr=True),
    lsbus.CanTransmit(0, b""),
    lsbus.CanFdTransmit(0x111, bytes(range(64)), brs=True),
    lsbus.CanFdTransmit(0x1FFFFFFF, bytes(12), ide=True, brs=False, esi=True),
    lsbus.Confirm(0x7FF),
    lsbus.BusError(0x123, lsbus.ErrorCode.CRC_ERROR, lsbus.ErrorFlag.SECONDARY_ERROR_FLAG, True),
    lsbus.Status(lsbus.StatusKind.BUS_OFF),
]


@pytest.mark.parametrize("op", OPS, ids=lambda op: type(op).__name__)
def test_same_bytes_both_ways(op):
    c, _keep = to_c(op)
    raw = lsbus.encode(op)
    assert c_encode(c) == raw
    rc, back, after, payload = c_decode(raw)
    assert (rc, after) == (0, len(raw))
    assert from_c(back, payload) == op
    assert lsbus.decode(c_encode(c)) == (op, len(raw))


def test_same_refusals():
    """Mutated and truncated buffers of the operations both codecs have: refused by both or by neither, and
    what both accept decodes to the same operation."""
    rng = random.Random(20)
    known = {0x10, 0x11, 0x20, 0x31, 0x41}
    compared = refused = 0
    for _ in range(3000):
        raw = bytearray(lsbus.encode(rng.choice(OPS)))
        for _ in range(rng.randint(1, 3)):
            what = rng.random()
            if not raw:
                break
            if what < 0.4:
                raw[rng.randrange(len(raw))] = rng.randrange(256)
            elif what < 0.6:
                del raw[rng.randrange(len(raw)):]
            elif len(raw) > 4:
                raw[4] = rng.randrange(40)
        raw = bytes(raw)
        if len(raw) >= 4 and int.from_bytes(raw[:4], "little") not in known:
            continue            # an op code only the C codec has (Format Error, XL, Configuration, ...)
        try:
            py = lsbus.decode(raw)
        except OrchestratorError:
            py = None
        rc, c, after, payload = c_decode(raw)
        assert (py is None) == (rc != 0), (raw.hex(), py, LIB.lsbus_strerror(rc))
        if py is not None:
            assert (from_c(c, payload), after) == py
        compared += 1
        refused += py is None
    assert compared > 1000 and 0 < refused < compared


def test_refusal_messages_differ():
    header_only = bytes([0x20, 0, 0, 0, 12, 0, 0])
    messages = {LIB.lsbus_strerror(c_decode(b)[0]) for b in
                (header_only, header_only + b"\0\0", bytes([0x99, 0, 0, 0, 8, 0, 0, 0]))}
    assert len(messages) == 3
