"""Frame authentication in the spirit of AUTOSAR SecOC (optional, `[can] auth = "hmac-sha256"`).

Each authenticated frame (CAN FD, layout `FD_AUTH` of dbc.py) carries a truncated MAC:

    MAC = HMAC-SHA256(key, id32 || freshness || bytes 0..55)[:4]      (Python's hmac, hashlib)
    id32      = frame id, bit 31 set for a 29-bit identifier       (uint32, little endian)
    freshness = the full sample index n of the frame               (uint64, little endian)

The frame transmits only the low 8 bits of n (`Seq`, the truncated freshness value); the
receiver rebuilds n from its clock (route.RouteReceiver._unwrap) and verifies the MAC with it,
so a frame replayed more than 255 periods later fails the MAC, and a replay within the window
fails the freshness check (not newer than an accepted sample). Both count as `auth_errors`
and are never delivered.

The key (at least 16 bytes) never appears in a scenario: the scenario names an environment
variable (`auth_key_env`, hex digits) or a file (`auth_key_file`, hex text or raw bytes).
"""
from __future__ import annotations

import hashlib
import hmac
import os
import string
import struct
from pathlib import Path

from .dbc import EXTENDED_FLAG, MAC_BYTE, MAC_BYTES
from .errors import CanConfigError

ALGORITHMS = ("none", "hmac-sha256")
KEY_MIN_BYTES = 16
HEADER = struct.Struct("<IQ")       # id32, freshness


def _key_bytes(text: bytes, where: str, key: str) -> bytes:
    stripped = text.strip()
    if stripped and len(stripped) % 2 == 0 and all(chr(b) in string.hexdigits for b in stripped):
        value = bytes.fromhex(stripped.decode("ascii"))
    elif key == "can.auth_key_env":
        raise CanConfigError([(key, f"{where} must hold the key as hex digits")])
    else:
        value = text
    if len(value) < KEY_MIN_BYTES:
        raise CanConfigError([(key, f"{where} holds {len(value)} key bytes, at least {KEY_MIN_BYTES} are needed")])
    return value


def load_key(key_env: str, key_file: str) -> bytes:
    """The authentication key from the environment variable `key_env` or the file `key_file`."""
    if key_env:
        value = os.environ.get(key_env)
        if value is None:
            raise CanConfigError([("can.auth_key_env", f"environment variable {key_env} is not set")])
        return _key_bytes(value.encode("utf-8", "replace"), f"environment variable {key_env}", "can.auth_key_env")
    try:
        data = Path(key_file).read_bytes()
    except OSError as error:
        raise CanConfigError([("can.auth_key_file", f"cannot read {key_file}: {error.strerror or error}")]) from None
    return _key_bytes(data, f"key file {key_file}", "can.auth_key_file")


class FrameAuthenticator:
    """Truncated HMAC-SHA256 of one route (its identifier), see the module docstring."""

    def __init__(self, key: bytes, frame_id: int, extended: bool) -> None:
        self._key = bytes(key)
        self.id32 = frame_id | (EXTENDED_FLAG if extended else 0)

    def mac(self, freshness: int, data: bytes | bytearray) -> bytes:
        message = HEADER.pack(self.id32, freshness & 0xFFFFFFFFFFFFFFFF) + bytes(data[:MAC_BYTE])
        return hmac.new(self._key, message, hashlib.sha256).digest()[:MAC_BYTES]

    def seal(self, freshness: int, data: bytearray) -> None:
        """Write the MAC of `data` (bytes 0..55) into bytes 56..59 (before the CRC is computed)."""
        data[MAC_BYTE:MAC_BYTE + MAC_BYTES] = self.mac(freshness, data)

    def verify(self, freshness: int, data: bytes | bytearray) -> bool:
        return hmac.compare_digest(self.mac(freshness, data), bytes(data[MAC_BYTE:MAC_BYTE + MAC_BYTES]))
