"""Encoder frame codec on cantools: counts + sequence counter + CRC-8 <-> bytes.

cantools is the source of truth for the layout: the codec reads it from the cantools message (parsed
from the DBC text) once and, when every joint signal is byte-aligned (the adapter's layouts are),
precompiles it into byte offsets, so per frame it packs the counts with int.to_bytes / from_bytes
instead of going through cantools (about 2 us instead of 12 per encode + decode; bit-identical, tested
against cantools). A message with other bit positions is encoded by cantools per frame.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import cantools

from .crc import crc8_sae_j1850
from .dbc import CRC_SIGNAL, MAC_BYTE, MAC_BYTES, MAC_SIGNAL, SEQ_SIGNAL, load_database, render_dbc, MessageSpec
from .errors import CountRangeError, CrcError, DbcLayoutError, EncodeRangeError, LengthError


@dataclasses.dataclass(frozen=True)
class DecodedFrame:
    counts: tuple[int, ...]
    seq: int


class FrameCodec:
    """Encode/decode one DBC message of the adapter layout (see dbc.py).

    The joint signals must be named Joint1..JointN, signed, Intel order; `Seq` must be
    byte L-2 and `Crc` byte L-1. `scales` are the DBC factors of the joint signals.
    """

    def __init__(self, message: cantools.database.can.Message) -> None:
        self.message = message
        self.length = message.length
        joints = []
        n = 1
        while True:
            try:
                joints.append(message.get_signal_by_name(f"Joint{n}"))
            except KeyError:
                break
            n += 1
        problems = []
        if not joints:
            problems.append("no Joint1 signal")
        for sig in joints:
            if not sig.is_signed or sig.byte_order != "little_endian" or sig.offset != 0:
                problems.append(f"{sig.name} must be signed, little endian, offset 0")
        bits = {sig.length for sig in joints}
        if len(bits) > 1:
            problems.append("joint signals differ in width")
        for name, byte in ((SEQ_SIGNAL, self.length - 2), (CRC_SIGNAL, self.length - 1)):
            try:
                sig = message.get_signal_by_name(name)
            except KeyError:
                problems.append(f"no {name} signal")
                continue
            if (sig.start, sig.length, sig.byte_order, sig.is_signed) != (byte * 8, 8, "little_endian", False):
                problems.append(f"{name} must be the unsigned byte {byte}")
        try:
            mac = message.get_signal_by_name(MAC_SIGNAL)
        except KeyError:
            mac = None
        if mac is not None and (mac.start, mac.length, mac.byte_order, mac.is_signed) != \
                (MAC_BYTE * 8, MAC_BYTES * 8, "little_endian", False):
            problems.append(f"{MAC_SIGNAL} must be the unsigned bytes {MAC_BYTE}..{MAC_BYTE + MAC_BYTES - 1}")
        if problems:
            raise DbcLayoutError(f"message {message.name}: " + "; ".join(problems))
        self.authenticated = mac is not None
        self.count_bits = joints[0].length
        self.count_max = (1 << (self.count_bits - 1)) - 1
        self.sentinel = -(1 << (self.count_bits - 1))
        self.names = tuple(sig.name for sig in joints)
        self.scales = tuple(float(sig.scale) for sig in joints)
        self.joints = len(joints)
        aligned = all(sig.start % 8 == 0 and sig.length % 8 == 0 for sig in joints)
        spans = sorted((sig.start // 8, sig.start // 8 + sig.length // 8) for sig in joints)
        fits = all(a[1] <= b[0] for a, b in zip(spans, spans[1:])) and spans[-1][1] <= self.length - 2 - (
            4 if mac is not None else 0)
        # precompiled layout: (first byte, byte count) per joint, from the cantools signals
        self.slots = tuple((sig.start // 8, sig.length // 8) for sig in joints) if aligned and fits else None

    # -- sending ------------------------------------------------------------
    def encode(self, counts: Sequence[int], seq: int, saturate: bool = True, authenticator=None,
               freshness: int = 0) -> tuple[bytes, int]:
        """Frame bytes for `counts` with counter `seq`; returns (data, number of saturated counts).

        A count outside +-count_max is sent as the sentinel when `saturate`, else raises.
        Authenticated layouts: `authenticator` (auth.FrameAuthenticator) writes the MAC over
        `freshness` (the full sample index, seq = freshness mod 256) before the CRC.
        """
        if len(counts) != self.joints:
            raise EncodeRangeError(f"{self.message.name}: {len(counts)} counts for {self.joints} joints")
        if self.authenticated and authenticator is None:
            raise EncodeRangeError(f"{self.message.name}: an authenticated frame needs the key")
        if self.slots is not None:                   # precompiled layout (no per-frame cantools)
            data = bytearray(self.length)
            saturated = 0
            limit, sentinel = self.count_max, self.sentinel
            for (first, width), count in zip(self.slots, counts):
                count = int(count)
                if count > limit or count < -limit:
                    if not saturate:
                        raise EncodeRangeError(f"{self.message.name}: {count} outside +-{limit}")
                    count = sentinel
                    saturated += 1
                data[first:first + width] = count.to_bytes(width, "little", signed=True)
            data[-2] = seq & 0xFF
            if authenticator is not None and self.authenticated:
                authenticator.seal(freshness, data)
            data[-1] = crc8_sae_j1850(data[:-1])
            return bytes(data), saturated
        values = {SEQ_SIGNAL: seq & 0xFF, CRC_SIGNAL: 0}
        if self.authenticated:
            if authenticator is None:
                raise EncodeRangeError(f"{self.message.name}: an authenticated frame needs the key")
            values[MAC_SIGNAL] = 0
        saturated = 0
        limit = self.count_max
        for name, count in zip(self.names, counts):
            count = int(count)
            if count > limit or count < -limit:
                if not saturate:
                    raise EncodeRangeError(f"{self.message.name}.{name}: {count} outside +-{limit}")
                count = self.sentinel
                saturated += 1
            values[name] = count
        data = bytearray(self.message.encode(values, scaling=False, padding=False, strict=False))
        if self.authenticated:
            authenticator.seal(freshness, data)
        data[-1] = crc8_sae_j1850(memoryview(data)[:-1])
        return bytes(data), saturated

    def quantize(self, values: Sequence[float]) -> list[int]:
        """Counts of real values (fixed-point routes, e.g. torque): round(value / scale)."""
        return [int(round(float(v) / s)) for v, s in zip(values, self.scales)]

    # -- receiving ----------------------------------------------------------
    def decode(self, data: bytes | bytearray) -> DecodedFrame:
        """Counts and counter of `data`; raises LengthError, CrcError or CountRangeError."""
        if len(data) != self.length:
            raise LengthError(f"{self.message.name}: {len(data)} bytes, expected {self.length}")
        if crc8_sae_j1850(data[:-1]) != data[-1]:
            raise CrcError(f"{self.message.name}: CRC mismatch")
        if self.slots is not None:
            counts = tuple(int.from_bytes(data[first:first + width], "little", signed=True)
                           for first, width in self.slots)
            seq = data[-2]
        else:
            raw = self.message.decode(bytes(data), decode_choices=False, scaling=False)
            counts = tuple(int(raw[name]) for name in self.names)
            seq = int(raw[SEQ_SIGNAL])
        if self.sentinel in counts:
            raise CountRangeError(f"{self.message.name}: a count is out of range (sentinel)")
        return DecodedFrame(counts, seq)

    def positions(self, counts: Sequence[int]) -> list[float]:
        """Physical values: (double) count * factor, as the FMUs compute q from count."""
        return [float(c) * s for c, s in zip(counts, self.scales)]


def codec_for(spec: MessageSpec) -> FrameCodec:
    """A codec for one message spec, going through its DBC text (so the factor is the DBC's)."""
    db = load_database(render_dbc([spec]))
    return FrameCodec(db.get_message_by_name(spec.name))
