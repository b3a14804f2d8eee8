"""The integrated bus (composition 3): the C CAN bus timing model of src_c/lsbus/can_bus.c (the one of
CanBusSimulation.fmu), reached through orchestrator/_clib.py. Frames go in as LS-BUS Transmit operations
(orchestrator/can/lsbus.py), events come out as (kind, node, operation, error code)."""
from __future__ import annotations

import ctypes

from orchestrator import _clib
from orchestrator.errors import ChannelError

from orchestrator.can import lsbus as ops

EVENTS = 64
REASONS = {-20: "a frame the bus model does not have", -21: "node index out of range",
           -22: "64 frames wait already: the bus is overloaded (lower the frame rate or raise baud_rate)",
           -23: "the node is bus off", -24: "time going backwards"}     # can_bus.h enum can_bus_result


class CBus:
    def __init__(self, nodes: int, baud_rate: int, data_baud_rate: int, error_probability: float, seed: int):
        lib = _clib.lsbus_library()
        if lib is None:
            raise ChannelError("the integrated LS-BUS bus needs the native library (`make native`)")
        self.lib = lib
        self.bus = _clib.CanBus()
        self.events = (_clib.CanBusEvent * EVENTS)()
        self.frame = _clib.CanFrame()
        self._check(lib.can_bus_init(ctypes.byref(self.bus), nodes, baud_rate, data_baud_rate, error_probability,
                                     seed), "can_bus_init")

    def _check(self, result: int, function: str) -> int:
        if result < 0:
            reason = REASONS.get(result, "")
            raise ChannelError(f"integrated LS-BUS bus: {function} returned {result}" + (f" ({reason})" if reason else ""))
        return result

    def submit(self, t: float, node: int, op) -> None:
        f = self.frame
        f.id, f.ide, f.length = op.id, int(op.ide), len(op.data)
        f.fd = int(isinstance(op, ops.CanFdTransmit))
        f.rtr = int(getattr(op, "rtr", False))
        f.brs, f.esi = int(getattr(op, "brs", False)), int(getattr(op, "esi", False))
        ctypes.memmove(f.data, op.data, len(op.data))
        self._check(self.lib.can_bus_submit(ctypes.byref(self.bus), t, node, ctypes.byref(f)), "can_bus_submit")

    def set_arbitration_lost_behavior(self, node: int, behavior: int) -> None:
        self._check(self.lib.can_bus_set_arbitration_lost_behavior(ctypes.byref(self.bus), node, behavior),
                    "can_bus_set_arbitration_lost_behavior")

    def advance(self, t: float) -> list:
        """Every event of the bus up to time t: (kind, node, Transmit operation, error code)."""
        out = []
        while True:
            count = self._check(self.lib.can_bus_advance(ctypes.byref(self.bus), t, self.events, EVENTS),
                                "can_bus_advance")
            for e in self.events[:count]:
                f = e.frame
                data = bytes(f.data[:f.length])
                op = ops.CanFdTransmit(f.id, data, bool(f.ide), bool(f.brs), bool(f.esi)) if f.fd else \
                    ops.CanTransmit(f.id, data, bool(f.ide), bool(f.rtr))
                out.append((e.kind, e.node, op, e.error_code))
            if count < EVENTS:
                return out

    def next_event_time(self) -> float:
        return self.lib.can_bus_next_event_time(ctypes.byref(self.bus))

    def statistics(self, t: float) -> dict:
        b = self.bus
        return {"frames": int(b.delivered), "bus_load": self.lib.can_bus_load(ctypes.byref(b), t),
                "bits": int(b.bits), "bus_errors": int(b.bus_errors), "arbitration_lost": int(b.arbitration_lost),
                "dropped": int(b.dropped)}
