"""Independent references of the LS-BUS tests: the bit length of a classic CAN data frame from the ISO 11898-1
layout (CRC-15, dynamic stuff bits), the error draws of the integrated bus (splitmix64 of the seed, the top
53 bits), a candump log (.log) read back."""
from __future__ import annotations

import re


def crc15(bits: list[int]) -> list[int]:
    crc = 0
    for bit in bits:
        feedback = bit ^ (crc >> 14 & 1)
        crc = (crc << 1) & 0x7FFF
        if feedback:
            crc ^= 0x4599
    return [crc >> (14 - i) & 1 for i in range(15)]


def classic_frame_bits(frame_id: int, data: bytes) -> int:
    """Bits of a classic base data frame, SOF to the end of the intermission (ISO 11898-1)."""
    bits = [0] + [frame_id >> (10 - i) & 1 for i in range(11)] + [0, 0, 0]        # SOF, id, RTR, IDE, r0
    bits += [len(data) >> (3 - i) & 1 for i in range(4)]
    bits += [byte >> (7 - i) & 1 for byte in data for i in range(8)]
    bits += crc15(bits)
    stuffed, run, last = 0, 0, None
    for bit in bits:                 # a complement bit after 5 equal bits; it counts in the next run
        run = run + 1 if bit == last else 1
        last = bit
        if run == 5:
            stuffed += 1
            last, run = 1 - bit, 1
    return len(bits) + stuffed + 1 + 2 + 7 + 3       # CRC delimiter, ACK slot + delimiter, EOF, intermission


def splitmix_draws(seed: int):
    state, mask = seed, (1 << 64) - 1
    while True:
        state = (state + 0x9E3779B97F4A7C15) & mask
        z = state
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & mask
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & mask
        z ^= z >> 31
        yield (z >> 11) / 2.0 ** 53


LINE = re.compile(r"^\((\d+\.\d+)\) \S+ ([0-9A-F]+)#([0-9A-F]*) ([TR])$")


def read_candump(path) -> list[tuple[float, int, bytes, str]]:
    """(time, id, data, "T" or "R") of every line of a candump log."""
    rows = []
    for line in open(path, encoding="ascii"):
        m = LINE.match(line.strip())
        assert m, line
        rows.append((float(m.group(1)), int(m.group(2), 16), bytes.fromhex(m.group(3)), m.group(4)))
    return rows
