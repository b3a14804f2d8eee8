"""The ground floor: our C library `build/native/libstepper.so` (`make native`) as ctypes sees it.

One place holds what Python knows of the library: where it is and how it is loaded, the layout of every C
structure it shares with Python (orchestrator/native/stepper.c, can_channel.h, can_node.h), checked against
the library's own `stepper_struct_size` when it is loaded, and the small C helpers other modules use: the FMI 2
log trampoline (printf arguments formatted in C), the CSV row formatter and the CRC-8 of the CAN frames.
It imports nothing of the orchestrator but `errors` and `resources`; the stepping loop that drives the
library is orchestrator/native.py (execution layer), the native CAN channel orchestrator/can/native_channel.py.
"""
from __future__ import annotations

import ctypes
import sys
import threading
from functools import lru_cache
from pathlib import Path
from typing import Callable

import numpy as np

from .errors import OrchestratorError
from .resources import data_root, native_library_path

ROOT = data_root()                    # the repository, or the installed package's data (resources.py)
LIBRARY = native_library_path()


class NativeError(OrchestratorError):
    """The native stepping library does not match this orchestrator (rebuild it with `make native`)."""


# ---------------------------------------------------------------- the stepping loop (stepper.c)

KINDS = {"real": 0, "int": 1, "bool": 2}                     # value kinds the C loop moves
FAILED_TRANSFER, FAILED_STEP, FAILED_CHANNEL, FAILED_CALLBACK, FAILED_NETWORK = 1, 2, 3, 4, 5   # .where
OPERATION_TRANSFER, OPERATION_CALLBACK, OPERATION_NETWORK = 0, 3, 4   # StepperOperation.kind (1, 2: CAN routes, flags)


class Block(ctypes.Structure):
    _fields_ = [("fmi_version", ctypes.c_int32), ("kind", ctypes.c_int32), ("is_input", ctypes.c_int32),
                ("instance", ctypes.c_int32), ("component", ctypes.c_void_p), ("function", ctypes.c_void_p),
                ("vrs", ctypes.POINTER(ctypes.c_uint32)), ("n_vrs", ctypes.c_size_t),
                ("values", ctypes.c_void_p), ("n_values", ctypes.c_size_t)]


class Copy(ctypes.Structure):
    _fields_ = [("source_block", ctypes.c_int32), ("source_offset", ctypes.c_int32),
                ("destination_block", ctypes.c_int32), ("destination_offset", ctypes.c_int32)]


class Operation(ctypes.Structure):
    _fields_ = [("instance", ctypes.c_int32), ("every", ctypes.c_int32), ("first_block", ctypes.c_int32),
                ("n_blocks", ctypes.c_int32), ("first_copy", ctypes.c_int32), ("n_copies", ctypes.c_int32),
                ("kind", ctypes.c_int32), ("channel", ctypes.c_int32)]


class Instance(ctypes.Structure):
    _fields_ = [("fmi_version", ctypes.c_int32), ("step_multiple", ctypes.c_int32),
                ("component", ctypes.c_void_p), ("do_step", ctypes.c_void_p),
                ("status", ctypes.c_int32), ("terminated", ctypes.c_int32),
                ("network", ctypes.c_int32), ("network_first", ctypes.c_int32)]


class Failure(ctypes.Structure):
    _fields_ = [("step", ctypes.c_int64), ("where", ctypes.c_int32), ("status", ctypes.c_int32),
                ("instance", ctypes.c_int32), ("block", ctypes.c_int32), ("terminated", ctypes.c_int32)]


class Probe(ctypes.Structure):
    _fields_ = [("block", ctypes.c_int32), ("offset", ctypes.c_int32)]


class System(ctypes.Structure):
    _fields_ = [("t0", ctypes.c_double), ("h", ctypes.c_double), ("total_steps", ctypes.c_int64),
                ("record_every", ctypes.c_int64), ("probes", ctypes.POINTER(Probe)), ("n_probes", ctypes.c_int32),
                ("rows", ctypes.POINTER(ctypes.c_double)), ("row_capacity", ctypes.c_int64),
                ("n_rows", ctypes.c_int64),
                ("instances", ctypes.POINTER(Instance)), ("n_instances", ctypes.c_int32),
                ("blocks", ctypes.POINTER(Block)), ("n_blocks", ctypes.c_int32),
                ("operations", ctypes.POINTER(Operation)), ("n_operations", ctypes.c_int32),
                ("operation_blocks", ctypes.POINTER(ctypes.c_int32)), ("copies", ctypes.POINTER(Copy)),
                ("failure", Failure), ("routes", ctypes.c_void_p), ("n_routes", ctypes.c_int32),
                ("n_flags", ctypes.c_int32), ("flags", ctypes.c_void_p),
                ("fault_columns", ctypes.POINTER(ctypes.c_int32)), ("n_fault_columns", ctypes.c_int32),
                ("callback", ctypes.c_void_p), ("fault_values", ctypes.POINTER(ctypes.c_double)),
                ("node", ctypes.c_void_p), ("parallel", ctypes.c_void_p),
                ("networks", ctypes.c_void_p), ("n_networks", ctypes.c_int32)]


CALLBACK = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_int32, ctypes.c_int64)   # (callback index, step) -> 0 / 1


# ---------------------------------------------------------------- the native CAN channel (can_channel.h, can_node.h)

MAX_SIGNALS = 15
MAX_BYTES = 64
SEQ_MODULO = 256
FLAG_MAX_ROUTES = 16
NODE_MAX_KEYS, NODE_INBOX = 32, 256
TX_COUNT = 9      # sender counters: route.SENDER_COUNTS + faults.INJECTED (can_channel.h TX_COUNT)
RX_COUNT = 13     # receiver counters: route.RouteReceiver.COUNTERS (can_channel.h RX_COUNT)


class Queued(ctypes.Structure):
    _fields_ = [("due", ctypes.c_double), ("order", ctypes.c_int64), ("data", ctypes.c_uint8 * MAX_BYTES)]


class Route(ctypes.Structure):
    _fields_ = [("n_signals", ctypes.c_int32), ("length", ctypes.c_int32), ("count_bits", ctypes.c_int32),
                ("encoding_fixed", ctypes.c_int32), ("period_steps", ctypes.c_int32),
                ("slack_periods", ctypes.c_int32), ("recovery_frames", ctypes.c_int32),
                ("n_silent", ctypes.c_int32), ("n_rates", ctypes.c_int32), ("queue_capacity", ctypes.c_int32),
                ("start_time", ctypes.c_double), ("period", ctypes.c_double), ("timeout", ctypes.c_double),
                ("max_age", ctypes.c_double), ("latency", ctypes.c_double), ("jitter", ctypes.c_double),
                ("drop", ctypes.c_double), ("duplicate", ctypes.c_double), ("reorder", ctypes.c_double),
                ("corrupt", ctypes.c_double), ("scales", ctypes.c_double * MAX_SIGNALS),
                ("count_rates", ctypes.c_double * MAX_SIGNALS), ("silent", ctypes.POINTER(ctypes.c_double)),
                ("source_block", ctypes.c_int32 * MAX_SIGNALS), ("source_offset", ctypes.c_int32 * MAX_SIGNALS),
                ("destination_block", ctypes.c_int32 * MAX_SIGNALS),
                ("destination_offset", ctypes.c_int32 * MAX_SIGNALS),
                ("draws", ctypes.POINTER(ctypes.c_double)), ("n_draws", ctypes.c_int64), ("next_draw", ctypes.c_int64),
                ("queue", ctypes.POINTER(Queued)), ("queue_length", ctypes.c_int32), ("held", ctypes.c_int32),
                ("order", ctypes.c_int64), ("held_frame", Queued),
                ("last_n", ctypes.c_int64), ("last_delivered", ctypes.c_int64), ("last_fresh", ctypes.c_double),
                ("fault_time", ctypes.c_double), ("prev_now", ctypes.c_double), ("fault", ctypes.c_int32),
                ("valid_run", ctypes.c_int32), ("has_prev", ctypes.c_int32), ("has_last_counts", ctypes.c_int32),
                ("last_counts", ctypes.c_int32 * MAX_SIGNALS), ("seen", ctypes.c_int64 * SEQ_MODULO),
                ("gaps", ctypes.c_int64 * SEQ_MODULO), ("ages", ctypes.POINTER(ctypes.c_double)),
                ("ages_capacity", ctypes.c_int64), ("n_ages", ctypes.c_int64),
                ("sender", ctypes.c_int64 * TX_COUNT),
                ("receiver", ctypes.c_int64 * RX_COUNT), ("bus_frames", ctypes.c_int64),
                ("sends", ctypes.c_int32), ("receives", ctypes.c_int32), ("frame_fd", ctypes.c_int32),
                ("extended", ctypes.c_int32), ("frame_id", ctypes.c_uint32), ("node_slot", ctypes.c_int32),
                ("sender_phase", ctypes.c_double), ("early", ctypes.c_int64), ("early_kept", ctypes.c_int32)]


class Flag(ctypes.Structure):
    _fields_ = [("n_routes", ctypes.c_int32), ("routes", ctypes.c_int32 * FLAG_MAX_ROUTES),
                ("block", ctypes.c_int32), ("offset", ctypes.c_int32)]


class Frame(ctypes.Structure):
    _fields_ = [("length", ctypes.c_int32), ("fd", ctypes.c_int32), ("data", ctypes.c_uint8 * MAX_BYTES)]


class LogEntry(ctypes.Structure):
    _fields_ = [("time", ctypes.c_double), ("frame_id", ctypes.c_uint32), ("extended", ctypes.c_int32),
                ("fd", ctypes.c_int32), ("is_rx", ctypes.c_int32), ("length", ctypes.c_int32),
                ("data", ctypes.c_uint8 * MAX_BYTES)]


class Node(ctypes.Structure):
    """can_node.h NativeNode: one hil node's bus socket, frame keys, pacing and log buffer."""
    _fields_ = [("socket_fd", ctypes.c_int32), ("connected", ctypes.c_int32), ("paced", ctypes.c_int32),
                ("bus_fd", ctypes.c_int32), ("n_keys", ctypes.c_int32),
                ("key_id", ctypes.c_uint32 * NODE_MAX_KEYS), ("key_extended", ctypes.c_int32 * NODE_MAX_KEYS),
                ("key_own", ctypes.c_int32 * NODE_MAX_KEYS), ("key_receives", ctypes.c_int32 * NODE_MAX_KEYS),
                ("group_address", ctypes.c_uint32), ("port", ctypes.c_int32),
                ("origin_ns", ctypes.c_int64), ("phase_ns", ctypes.c_int64), ("step_ns", ctypes.c_int64),
                ("wake_margin_ns", ctypes.c_int64),
                ("start_time", ctypes.c_double), ("total_steps", ctypes.c_int64),
                ("wake", ctypes.POINTER(ctypes.c_double)), ("work", ctypes.POINTER(ctypes.c_double)),
                ("log", ctypes.POINTER(LogEntry)), ("log_capacity", ctypes.c_int64),
                ("started", ctypes.c_int32), ("n_log", ctypes.c_int64), ("log_lost", ctypes.c_int64),
                ("misses", ctypes.c_int64), ("sent", ctypes.c_int64), ("received", ctypes.c_int64),
                ("foreign", ctypes.c_int64), ("send_errors", ctypes.c_int64), ("inbox_lost", ctypes.c_int64),
                ("inbox_length", ctypes.c_int32 * NODE_MAX_KEYS),
                ("inbox", (Frame * NODE_INBOX) * NODE_MAX_KEYS)]


class WireMessage(ctypes.Structure):
    _fields_ = [("frame_id", ctypes.c_uint32), ("extended", ctypes.c_int32), ("remote", ctypes.c_int32),
                ("error", ctypes.c_int32), ("fd", ctypes.c_int32), ("length", ctypes.c_int32),
                ("data", ctypes.c_uint8 * MAX_BYTES)]


# ---------------------------------------------------------------- an LS-BUS network in C (lsbus_network.h)

NET_MAX_TERMINALS, NET_MAX_MEMBERS, NET_INBOX_BYTES = 32, 32, 4096
NET_FUNCTIONS = ("fmi3EnterEventMode", "fmi3EnterStepMode", "fmi3UpdateDiscreteStates", "fmi3GetClock",
                 "fmi3SetClock", "fmi3GetBinary", "fmi3SetBinary", "fmi3GetIntervalDecimal", "fmi3DoStep")  # NET_F_*


class NetMember(ctypes.Structure):
    _fields_ = [("component", ctypes.c_void_p), *((f"f{k}", ctypes.c_void_p) for k in range(len(NET_FUNCTIONS))),
                ("flags", ctypes.c_bool * 8), ("time_value", ctypes.c_double)]


class NetTerminal(ctypes.Structure):
    _fields_ = [("member", ctypes.c_int32), ("countdown", ctypes.c_int32), ("partner", ctypes.c_int32),
                ("tx_data", ctypes.c_uint32), ("tx_clock", ctypes.c_uint32), ("rx_data", ctypes.c_uint32),
                ("rx_clock", ctypes.c_uint32)]


class NativeNetwork(ctypes.Structure):
    """lsbus_network.h NativeNetwork: one LS-BUS network's members, terminals, bus and event state."""
    _fields_ = [("composition", ctypes.c_int32), ("n_nodes", ctypes.c_int32), ("n_terminals", ctypes.c_int32),
                ("n_members", ctypes.c_int32), ("terminals", NetTerminal * NET_MAX_TERMINALS),
                ("members", NetMember * NET_MAX_MEMBERS), ("bus", ctypes.c_void_p),
                ("ticked", ctypes.POINTER(ctypes.c_double)), ("in_event", ctypes.c_int32),
                ("has_tick", ctypes.c_int32 * NET_MAX_TERMINALS), ("next_tick", ctypes.c_double * NET_MAX_TERMINALS),
                ("tick_order", ctypes.c_uint64 * NET_MAX_TERMINALS), ("ticks_set", ctypes.c_uint64),
                ("time", ctypes.c_double), ("frames", ctypes.c_int64), ("delivered", ctypes.c_int64),
                ("error", ctypes.c_int32), ("error_member", ctypes.c_int32), ("error_terminal", ctypes.c_int32),
                ("error_function", ctypes.c_int32), ("error_status", ctypes.c_int32), ("error_code", ctypes.c_int32),
                ("error_time", ctypes.c_double), ("error_value", ctypes.c_double), ("n_inbox", ctypes.c_int32),
                ("inbox_order", ctypes.c_int32 * NET_MAX_TERMINALS),
                ("inbox_length", ctypes.c_int32 * NET_MAX_TERMINALS),
                ("inbox", (ctypes.c_uint8 * NET_INBOX_BYTES) * NET_MAX_TERMINALS)]


# in the order of stepper_struct_size(0) .. (13)
STRUCTS = (System, Instance, Block, Operation, Copy, Probe, Failure, Route, Flag, Queued, Node, LogEntry, WireMessage,
           NativeNetwork)


# ---------------------------------------------------------------- loading

@lru_cache(maxsize=1)
def load_library(path: Path = LIBRARY) -> ctypes.CDLL | None:
    """The stepping library, or None (with a one-line notice on stderr) if it is not built."""
    if not path.is_file():
        sys.stderr.write(f"orchestrator: note: {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path} "
                         f"not built (`make native`): stepping in Python\n")
        return None
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as e:
        raise NativeError(f"cannot load the native stepping library {path}: {e}") from e
    lib.stepper_struct_size.restype = ctypes.c_size_t
    lib.stepper_struct_size.argtypes = [ctypes.c_int32]
    for which, struct in enumerate(STRUCTS):
        if lib.stepper_struct_size(which) != ctypes.sizeof(struct):
            raise NativeError(f"{path}: {struct.__name__} is {lib.stepper_struct_size(which)} bytes in C, "
                              f"{ctypes.sizeof(struct)} in Python: rebuild it with `make native`")
    for name, extra in (("stepper_transfer", [ctypes.c_int64]),
                        ("stepper_advance", [ctypes.c_int64, ctypes.c_int64])):
        function = getattr(lib, name)
        function.restype = ctypes.c_int
        function.argtypes = [ctypes.POINTER(System), *extra]
    lib.stepper_pool_start.restype = ctypes.c_int32
    lib.stepper_pool_start.argtypes = [ctypes.POINTER(System), ctypes.c_int32, ctypes.c_int64, ctypes.c_int32,
                                       ctypes.c_int32]
    lib.stepper_pool_stop.restype = ctypes.c_int64
    lib.stepper_pool_stop.argtypes = [ctypes.POINTER(System)]
    lib.stepper_stepped_all.restype = ctypes.c_int32
    lib.stepper_stepped_all.argtypes = [ctypes.POINTER(System)]
    lib.stepper_reset_routes.restype = None
    lib.stepper_reset_routes.argtypes = [ctypes.POINTER(System)]
    lib.stepper_wire_pack.restype = ctypes.c_int32       # can_node.c, also driven by the tests
    lib.stepper_wire_pack.argtypes = [ctypes.POINTER(WireMessage), ctypes.c_double, ctypes.c_char_p, ctypes.c_int32]
    lib.stepper_wire_unpack.restype = ctypes.c_int
    lib.stepper_wire_unpack.argtypes = [ctypes.c_char_p, ctypes.c_int32, ctypes.POINTER(WireMessage)]
    lib.stepper_node_route.restype = ctypes.c_int
    lib.stepper_node_route.argtypes = [ctypes.POINTER(Node), ctypes.POINTER(Route), ctypes.c_int64, ctypes.c_double,
                                       ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_double),
                                       ctypes.POINTER(ctypes.c_int)]
    return lib


# ---------------------------------------------------------------- FMI 2 log messages

_LOG_TARGETS: dict[int, Callable[[int, bytes | None, bytes | None], None]] = {}
_LOG_SINK_TYPE = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                                  ctypes.c_char_p)


def _dispatch(environment, instance_name, status, category, message) -> None:
    target = _LOG_TARGETS.get(environment or 0)
    if target is not None:
        target(status, category, message)


_LOG_SINK = _LOG_SINK_TYPE(_dispatch)     # lives as long as the process (C keeps its address)


@lru_cache(maxsize=1)
def _fmi2_log_proxy() -> int | None:
    lib = load_library()
    if lib is None:
        return None
    lib.stepper_fmi2_log_proxy.restype = ctypes.c_void_p
    lib.stepper_fmi2_log_proxy.argtypes = [_LOG_SINK_TYPE]
    return lib.stepper_fmi2_log_proxy(_LOG_SINK)


def fmi2_formatting_logger(environment: int, target: Callable[[int, bytes | None, bytes | None], None]) -> int | None:
    """The address of a C logger that formats an FMI 2 message with its printf arguments and hands
    (status, category, message) to `target`; the instance passes `environment` as its componentEnvironment.
    None when the native library is not built (messages then arrive unformatted)."""
    proxy = _fmi2_log_proxy()
    if proxy is None:
        return None
    _LOG_TARGETS[environment] = target
    return proxy


def forget_logger(environment: int) -> None:
    _LOG_TARGETS.pop(environment, None)


# ---------------------------------------------------------------- CSV rows, CRC-8

@lru_cache(maxsize=1)
def csv_formatter():
    """format(rows: 2-D float64 array) -> bytes of CSV lines, each value as "%.17g" writes it (the native
    library's stepper_format_csv); None when the library is not built."""
    lib = load_library()
    if lib is None:
        return None
    function = lib.stepper_format_csv
    function.restype = ctypes.c_size_t
    function.argtypes = [ctypes.c_void_p, ctypes.c_int64, ctypes.c_int32, ctypes.c_void_p, ctypes.c_size_t]

    local = threading.local()   # a buffer per thread, reused: a recorder formats blocks of one size (no zeroing)

    def format_rows(rows: np.ndarray) -> bytes:
        rows = np.ascontiguousarray(rows, dtype=np.float64)
        buffer = getattr(local, "buffer", b"")
        if len(buffer) < 34 * rows.size + 64:
            buffer = local.buffer = bytearray(34 * rows.size + 64)
        with memoryview(buffer) as view:
            target = (ctypes.c_char * len(buffer)).from_buffer(buffer)
            written = function(rows.ctypes.data, rows.shape[0], rows.shape[1], target, len(buffer))
            del target
            return bytes(view[:written])
    return format_rows


def crc8_function():
    """stepper_crc8(data, length) -> CRC-8 SAE J1850 of the library (orchestrator/can/crc.py checks it), or None
    when the library is not built or cannot be loaded (no notice: the CRC has a Python fallback)."""
    if not LIBRARY.is_file():
        return None
    try:
        function = ctypes.CDLL(str(LIBRARY)).stepper_crc8
    except (OSError, AttributeError):
        return None
    function.restype = ctypes.c_int
    function.argtypes = [ctypes.c_char_p, ctypes.c_int32]
    return function


# ---------------------------------------------------------------- LS-BUS codec and CAN bus model (src_c/lsbus)

CAN_BUS_MAX_NODES, CAN_BUS_QUEUE_CAPACITY = 16, 64    # can_bus.h


class LsbusOp(ctypes.Structure):
    """lsbus_ops.h lsbus_op: one FMI-LS-BUS CAN operation (decode: `data` points into the caller's buffer)."""
    _fields_ = [("op", ctypes.c_uint32), ("id", ctypes.c_uint32), ("ide", ctypes.c_uint8), ("rtr", ctypes.c_uint8),
                ("brs", ctypes.c_uint8), ("esi", ctypes.c_uint8), ("sec", ctypes.c_uint8), ("sdt", ctypes.c_uint8),
                ("vcid", ctypes.c_uint8), ("af", ctypes.c_uint32), ("data_length", ctypes.c_uint16),
                ("data_offset", ctypes.c_uint32), ("data", ctypes.c_void_p), ("error_code", ctypes.c_uint8),
                ("error_flag", ctypes.c_uint8), ("is_sender", ctypes.c_uint8), ("config_kind", ctypes.c_uint8),
                ("baud_rate", ctypes.c_uint32), ("arbitration_lost_behavior", ctypes.c_uint8),
                ("status", ctypes.c_uint8)]


class CanFrame(ctypes.Structure):
    """can_bus.h can_frame."""
    _fields_ = [("id", ctypes.c_uint32), ("ide", ctypes.c_uint8), ("rtr", ctypes.c_uint8), ("fd", ctypes.c_uint8),
                ("brs", ctypes.c_uint8), ("esi", ctypes.c_uint8), ("length", ctypes.c_uint16),
                ("data", ctypes.c_uint8 * MAX_BYTES)]


class CanFrameBits(ctypes.Structure):
    """can_bus.h can_frame_bits: SOF to the end of the intermission, stuff bits included."""
    _fields_ = [("total", ctypes.c_uint32), ("nominal", ctypes.c_uint32), ("data", ctypes.c_uint32),
                ("stuff", ctypes.c_uint32), ("crc", ctypes.c_uint32)]


class CanBusEvent(ctypes.Structure):
    """can_bus.h can_bus_event (kind: 1 delivered, 2 bus error, 3 arbitration lost, 4 dropped)."""
    _fields_ = [("kind", ctypes.c_int32), ("node", ctypes.c_int32), ("error_code", ctypes.c_uint8),
                ("pad", ctypes.c_uint8 * 3), ("attempt", ctypes.c_uint32), ("time", ctypes.c_double),
                ("start", ctypes.c_double), ("frame", CanFrame)]


class CanBusPending(ctypes.Structure):
    _fields_ = [("frame", CanFrame), ("queued", ctypes.c_double), ("order", ctypes.c_uint64),
                ("attempt", ctypes.c_uint32), ("node", ctypes.c_int32)]


class CanBus(ctypes.Structure):
    """can_bus.h can_bus: configuration, state and accounting of one simulated CAN bus."""
    _fields_ = [("baud_rate", ctypes.c_uint32), ("data_baud_rate", ctypes.c_uint32),
                ("error_probability", ctypes.c_double), ("max_attempts", ctypes.c_uint32), ("nodes", ctypes.c_int32),
                ("arbitration_lost_behavior", ctypes.c_uint8 * CAN_BUS_MAX_NODES),
                ("status", ctypes.c_uint8 * CAN_BUS_MAX_NODES), ("rng", ctypes.c_uint64), ("now", ctypes.c_double),
                ("free_at", ctypes.c_double), ("busy", ctypes.c_int32), ("current", CanBusPending),
                ("current_start", ctypes.c_double), ("current_end", ctypes.c_double),
                ("current_error", ctypes.c_int32), ("current_bits", ctypes.c_uint32), ("waiting", ctypes.c_uint32),
                ("queue", CanBusPending * CAN_BUS_QUEUE_CAPACITY), ("submitted", ctypes.c_uint64),
                ("busy_time", ctypes.c_double), ("bits", ctypes.c_uint64), ("delivered", ctypes.c_uint64),
                ("bus_errors", ctypes.c_uint64), ("arbitration_lost", ctypes.c_uint64), ("dropped", ctypes.c_uint64)]


_LSBUS_SIGNATURES = {
    "lsbus_encoded_size": (ctypes.c_uint32, [ctypes.POINTER(LsbusOp)]),
    "lsbus_encode": (ctypes.c_int, [ctypes.POINTER(LsbusOp), ctypes.c_void_p, ctypes.c_size_t,
                                    ctypes.POINTER(ctypes.c_size_t)]),
    "lsbus_decode": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_size_t, ctypes.POINTER(LsbusOp),
                                    ctypes.POINTER(ctypes.c_size_t)]),
    "lsbus_encode_format_error": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p, ctypes.c_size_t,
                                                 ctypes.POINTER(ctypes.c_size_t)]),
    "lsbus_is_fd_length": (ctypes.c_int, [ctypes.c_uint32]),
    "lsbus_strerror": (ctypes.c_char_p, [ctypes.c_int]),
    "can_frame_bit_length": (ctypes.c_int, [ctypes.POINTER(CanFrame), ctypes.POINTER(CanFrameBits)]),
    "can_frame_duration": (ctypes.c_double, [ctypes.POINTER(CanFrameBits), ctypes.c_uint32, ctypes.c_uint32]),
    "can_crc_bits": (ctypes.c_uint32, [ctypes.c_char_p, ctypes.c_size_t, ctypes.c_int, ctypes.c_uint32]),
    "can_bus_init": (ctypes.c_int, [ctypes.POINTER(CanBus), ctypes.c_int32, ctypes.c_uint32, ctypes.c_uint32,
                                    ctypes.c_double, ctypes.c_uint64]),
    "can_bus_submit": (ctypes.c_int, [ctypes.POINTER(CanBus), ctypes.c_double, ctypes.c_int32,
                                      ctypes.POINTER(CanFrame)]),
    "can_bus_set_arbitration_lost_behavior": (ctypes.c_int, [ctypes.POINTER(CanBus), ctypes.c_int32, ctypes.c_uint8]),
    "can_bus_set_status": (ctypes.c_int, [ctypes.POINTER(CanBus), ctypes.c_int32, ctypes.c_uint8]),
    "can_bus_advance": (ctypes.c_int, [ctypes.POINTER(CanBus), ctypes.c_double, ctypes.POINTER(CanBusEvent),
                                       ctypes.c_int]),
    "can_bus_next_event_time": (ctypes.c_double, [ctypes.POINTER(CanBus)]),
    "can_bus_load": (ctypes.c_double, [ctypes.POINTER(CanBus), ctypes.c_double]),
    "can_bus_draw": (ctypes.c_double, [ctypes.POINTER(ctypes.c_uint64)]),
    "enc_frame_encode": (ctypes.c_int, [ctypes.POINTER(ctypes.c_int32), ctypes.c_int, ctypes.c_int, ctypes.c_uint64,
                                        ctypes.c_char_p, ctypes.c_size_t, ctypes.c_uint32, ctypes.c_char_p]),
    "enc_frame_decode": (ctypes.c_int, [ctypes.c_char_p, ctypes.c_size_t, ctypes.c_int, ctypes.c_int,
                                        ctypes.POINTER(ctypes.c_int32), ctypes.POINTER(ctypes.c_uint8)]),
    "enc_frame_verify": (ctypes.c_int, [ctypes.c_char_p, ctypes.c_size_t, ctypes.c_char_p, ctypes.c_size_t,
                                        ctypes.c_uint32, ctypes.c_uint64]),
    "enc_crc8": (ctypes.c_uint8, [ctypes.c_char_p, ctypes.c_size_t]),
}
_LSBUS_SIZES = {"lsbus_op_sizeof": LsbusOp, "can_frame_sizeof": CanFrame, "can_bus_sizeof": CanBus,
                "can_bus_event_sizeof": CanBusEvent}


@lru_cache(maxsize=1)
def lsbus_library() -> ctypes.CDLL | None:
    """The native library with the src_c/lsbus functions typed (lsbus_ops.h, can_bus.h, encoder_frame.h; contract in
    src_c/lsbus/README.md), or None when it is not built. Raises NativeError if a structure's size differs."""
    lib = load_library()
    if lib is None:
        return None
    for name, struct in _LSBUS_SIZES.items():
        function = getattr(lib, name)
        function.restype, function.argtypes = ctypes.c_size_t, []
        if function() != ctypes.sizeof(struct):
            raise NativeError(f"{LIBRARY}: {struct.__name__} is {function()} bytes in C, {ctypes.sizeof(struct)} "
                              f"in Python: rebuild it with `make native`")
    for name, (restype, argtypes) in _LSBUS_SIGNATURES.items():
        function = getattr(lib, name)
        function.restype, function.argtypes = restype, argtypes
    return lib
