"""CAN bus adapter: encoder frames over python-can between the FMUs (optional).

A scenario without a `[can]` section does not touch this package. Modules:
config (the [can] schema), dbc/codec (frame layout, cantools), crc (CRC-8 SAE J1850),
faults (seeded fault injection), bus (python-can buses, transports, logs),
route (CanChannel: the Channel of one route), lsbus (FMI-LS-BUS CAN operations),
integration (the [can] section hook: routes as channels of a system, fault flags, bus logs),
realtime (wall-clock pacing and start handshake), hil + merge (`orchestrator hil`).
"""
from .config import CanConfig, Problem, RouteConfig, parse, validate
from .errors import (BarrierTimeoutError, BusOpenError, CanAdapterError, CanConfigError, CountRangeError,
                     CrcError, DbcLayoutError, EncodeRangeError, FrameError, LengthError, LsBusError)
from .route import CanChannel, build_channels, finish_step, routes_dbc
from .integration import register as _register_section_hook

_register_section_hook()   # the orchestrator hands every [can] section to integration.section_hook

__all__ = ["CanConfig", "Problem", "RouteConfig", "parse", "validate", "BarrierTimeoutError", "BusOpenError",
           "CanAdapterError", "CanConfigError", "CountRangeError", "CrcError", "DbcLayoutError",
           "EncodeRangeError", "FrameError", "LengthError", "LsBusError", "CanChannel", "build_channels",
           "routes_dbc", "finish_step"]
