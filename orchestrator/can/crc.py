"""CRC-8 SAE J1850: poly 0x1D, init 0xFF, xorout 0xFF, not reflected (check 0x4B)."""
from __future__ import annotations

from orchestrator._clib import crc8_function

POLY = 0x1D
INIT = 0xFF
XOROUT = 0xFF


def _table() -> bytes:
    rows = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ POLY) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        rows.append(crc)
    return bytes(rows)


TABLE = _table()


def crc8_python(data: bytes | bytearray | memoryview) -> int:
    """CRC-8 SAE J1850 of `data` (table driven, pure Python)."""
    crc = INIT
    table = TABLE
    for byte in data:
        crc = table[crc ^ byte]
    return crc ^ XOROUT


def _native_crc():
    """The same CRC from the native library (one C call per frame, ~6x faster on 63 bytes), else None."""
    function = crc8_function()
    if function is None or function(bytes(range(9)), 9) != crc8_python(bytes(range(9))):
        return None
    return function


_NATIVE = _native_crc()


def crc8_sae_j1850(data: bytes | bytearray | memoryview) -> int:
    """CRC-8 SAE J1850 of `data` (the native library's when built, else crc8_python)."""
    if _NATIVE is not None and len(data) > 8:
        return _NATIVE(bytes(data), len(data))
    return crc8_python(data)


def crc8_bitwise(data: bytes | bytearray | memoryview) -> int:
    """Bit-by-bit reference of the same CRC (slow; used to cross-check the table)."""
    crc = INIT
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ POLY) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ XOROUT
