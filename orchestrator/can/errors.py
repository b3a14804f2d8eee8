"""Typed exceptions of the CAN adapter (one tree, under the orchestrator's OrchestratorError)."""
from __future__ import annotations

from orchestrator.errors import OrchestratorError


class CanAdapterError(OrchestratorError):
    """Base of every error the CAN adapter raises."""


class CanConfigError(CanAdapterError):
    """A `[can]` scenario section is invalid; `problems` lists (key, reason) pairs."""

    def __init__(self, problems: list[tuple[str, str]], source: str = "") -> None:
        self.problems = list(problems)
        self.source = source
        where = f"{source}: " if source else ""
        text = "; ".join(f"{key}: {reason}" for key, reason in self.problems)
        super().__init__(f"{where}invalid [can] section: {text}")


class DbcLayoutError(CanAdapterError):
    """A DBC message does not have the layout the codec needs."""


class BusOpenError(CanAdapterError):
    """The python-can interface could not be opened (missing driver, hardware, ...)."""


class BarrierTimeoutError(CanAdapterError):
    """A cross-process lockstep step marker did not arrive in time."""


class FrameError(CanAdapterError):
    """A received frame is invalid and must not be delivered."""

    counter = "invalid"  # statistics key the receiver increments


class LengthError(FrameError):
    """The frame has the wrong data length for its message."""

    counter = "length_errors"


class CrcError(FrameError):
    """The CRC-8 byte does not match the payload."""

    counter = "crc_errors"


class CountRangeError(FrameError):
    """A count carries the out-of-range sentinel (the sender saturated)."""

    counter = "saturated"


class EncodeRangeError(CanAdapterError):
    """A value does not fit the signal (raised only when not saturating)."""


class LsBusError(CanAdapterError):
    """An FMI-LS-BUS operation buffer is malformed."""


class HilError(CanAdapterError):
    """`orchestrator hil` cannot run or a node process failed (which node, why)."""
