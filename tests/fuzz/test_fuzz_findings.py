"""Regression tests of what the fuzz harnesses found (each input is also in the seed corpus)."""
from __future__ import annotations

from pathlib import Path

import pytest

from orchestrator.can import lsbus

CORPUS = Path(__file__).resolve().parents[2] / "fuzz" / "corpus"


def test_lsbus_decoder_refuses_an_identifier_the_encoder_refuses():
    """fuzz/can_fuzz.py: a CAN Transmit operation with Ide = 0 and id 0xF61A2BDE was decoded, then refused by
    encode. The decoder now checks the identifier range (11 bits standard, 29 bits extended)."""
    frame = (CORPUS / "can" / "finding_lsbus_standard_id_out_of_range").read_bytes()[1:]
    with pytest.raises(lsbus.LsBusError, match="out of range for standard identifiers"):
        lsbus.decode_all(frame)
    ok = lsbus.encode(lsbus.CanTransmit(0x7FF, b"\x01", False, False))
    assert lsbus.decode_all(ok)[0].id == 0x7FF
