"""CRC-8 SAE J1850: poly 0x1D, init 0xFF, xorout 0xFF, not reflected (check 0x4B)."""
from __future__ import annotations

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


def crc8_sae_j1850(data: bytes | bytearray | memoryview) -> int:
    """CRC-8 SAE J1850 of `data`."""
    crc = INIT
    table = TABLE
    for byte in data:
        crc = table[crc ^ byte]
    return crc ^ XOROUT


def crc8_bitwise(data: bytes | bytearray | memoryview) -> int:
    """Bit-by-bit reference of the same CRC (slow; used to cross-check the table)."""
    crc = INIT
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ POLY) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ XOROUT
