"""FMI-LS-BUS CAN bus operations (FMI 3 Layered Standard for network communication).

Every operation: an 8-byte header, little-endian uint32 OP code and uint32 Total Length
(of the whole operation, header included), then the arguments, packed, little endian:

    0x10 CAN Transmit     ID u32, Ide u8, Rtr u8, DataLength u16, Data    Total = 16 + DL
    0x11 CAN FD Transmit  ID u32, Ide u8, Brs u8, Esi u8, DataLength u16, Data   17 + DL
    0x20 Confirm          ID u32                                               12
    0x30 Arbitration Lost ID u32                                               12
    0x31 Bus Error        ID u32, ErrorCode u8, ErrorFlag u8, IsSender u8      15
    0x40 Configuration    Kind u8, Baud Rate u32 (kinds 1..3)                 13
                          or Arbitration Lost Behavior u8 (kind 4)             10
    0x41 Status           Status u8                                            9

Booleans are 0x00 (FALSE) / 0x01 (TRUE). A Rx_Data/Tx_Data buffer holds operations back to
back; `decode_all` splits it. Malformed input raises LsBusError naming the offset.
"""
from __future__ import annotations

import dataclasses
import enum
import struct

import can

from .errors import LsBusError

HEADER = struct.Struct("<II")
_TRANSMIT = struct.Struct("<IBBH")
_FD_TRANSMIT = struct.Struct("<IBBBH")
_ID = struct.Struct("<I")
_BUS_ERROR = struct.Struct("<IBBB")
_STATUS = struct.Struct("<B")
FD_LENGTHS = frozenset((*range(9), 12, 16, 20, 24, 32, 48, 64))


class OpCode(enum.IntEnum):
    CAN_TRANSMIT = 0x10
    CAN_FD_TRANSMIT = 0x11
    CONFIRM = 0x20
    ARBITRATION_LOST = 0x30
    BUS_ERROR = 0x31
    CONFIGURATION = 0x40
    STATUS = 0x41


class ErrorCode(enum.IntEnum):
    BIT_ERROR = 0x01
    BIT_STUFFING_ERROR = 0x02
    FORM_ERROR = 0x03
    CRC_ERROR = 0x04
    ACK_ERROR = 0x05
    BROKEN_ERROR_FRAME = 0x06


class ErrorFlag(enum.IntEnum):
    PRIMARY_ERROR_FLAG = 0x01
    SECONDARY_ERROR_FLAG = 0x02


class StatusKind(enum.IntEnum):
    ERROR_ACTIVE = 0x01
    ERROR_PASSIVE = 0x02
    BUS_OFF = 0x03


@dataclasses.dataclass(frozen=True)
class CanTransmit:
    id: int
    data: bytes
    ide: bool = False
    rtr: bool = False


@dataclasses.dataclass(frozen=True)
class CanFdTransmit:
    id: int
    data: bytes
    ide: bool = False
    brs: bool = True
    esi: bool = False


@dataclasses.dataclass(frozen=True)
class Confirm:
    id: int


@dataclasses.dataclass(frozen=True)
class ArbitrationLost:
    id: int


@dataclasses.dataclass(frozen=True)
class Configuration:
    kind: int                 # 1 CAN baud rate, 2 CAN FD baud rate, 3 CAN XL baud rate, 4 arbitration-lost behaviour
    value: int                # bit/s (kinds 1..3), or 1 buffer and retransmit / 2 discard and notify (kind 4)


@dataclasses.dataclass(frozen=True)
class BusError:
    id: int
    error_code: ErrorCode
    error_flag: ErrorFlag
    is_sender: bool


@dataclasses.dataclass(frozen=True)
class Status:
    status: StatusKind


Operation = CanTransmit | CanFdTransmit | Confirm | ArbitrationLost | Configuration | BusError | Status


def _check_id(op_id: int, ide: bool) -> None:
    limit = 0x1FFFFFFF if ide else 0x7FF
    if not 0 <= op_id <= limit:
        raise LsBusError(f"CAN id 0x{op_id:X} out of range for {'extended' if ide else 'standard'} identifiers")


def encode(op: Operation) -> bytes:
    """Bytes of one operation."""
    if isinstance(op, CanTransmit):
        _check_id(op.id, op.ide)
        if len(op.data) > 8:
            raise LsBusError(f"CAN Transmit: {len(op.data)} data bytes, classic CAN carries at most 8")
        body = _TRANSMIT.pack(op.id, int(op.ide), int(op.rtr), len(op.data)) + bytes(op.data)
        code = OpCode.CAN_TRANSMIT
    elif isinstance(op, CanFdTransmit):
        _check_id(op.id, op.ide)
        if len(op.data) not in FD_LENGTHS:
            raise LsBusError(f"CAN FD Transmit: {len(op.data)} data bytes is not a CAN FD length")
        body = _FD_TRANSMIT.pack(op.id, int(op.ide), int(op.brs), int(op.esi), len(op.data)) + bytes(op.data)
        code = OpCode.CAN_FD_TRANSMIT
    elif isinstance(op, Confirm):
        body, code = _ID.pack(op.id), OpCode.CONFIRM
    elif isinstance(op, ArbitrationLost):
        body, code = _ID.pack(op.id), OpCode.ARBITRATION_LOST
    elif isinstance(op, Configuration):
        if op.kind not in (1, 2, 3, 4):
            raise LsBusError(f"Configuration kind {op.kind}: not 1..4")
        body = struct.pack("<BI" if op.kind < 4 else "<BB", op.kind, op.value)
        code = OpCode.CONFIGURATION
    elif isinstance(op, BusError):
        body = _BUS_ERROR.pack(op.id, ErrorCode(op.error_code), ErrorFlag(op.error_flag), int(op.is_sender))
        code = OpCode.BUS_ERROR
    elif isinstance(op, Status):
        body, code = _STATUS.pack(StatusKind(op.status)), OpCode.STATUS
    else:
        raise LsBusError(f"not an LS-BUS CAN operation: {type(op).__name__}")
    return HEADER.pack(code, HEADER.size + len(body)) + body


def _bool(value: int, what: str, offset: int) -> bool:
    if value not in (0, 1):
        raise LsBusError(f"offset {offset}: {what} = 0x{value:02X}, not a boolean (0x00/0x01)")
    return bool(value)


def decode(buffer: bytes, offset: int = 0) -> tuple[Operation, int]:
    """The operation at `offset` and the offset after it."""
    if len(buffer) - offset < HEADER.size:
        raise LsBusError(f"offset {offset}: {len(buffer) - offset} bytes left, a header needs 8")
    code, total = HEADER.unpack_from(buffer, offset)
    if total < HEADER.size or offset + total > len(buffer):
        raise LsBusError(f"offset {offset}: Total Length {total} does not fit the {len(buffer) - offset} bytes left")
    body = bytes(buffer[offset + HEADER.size: offset + total])
    end = offset + total

    def fixed(layout: struct.Struct, name: str) -> tuple:
        if len(body) < layout.size:
            raise LsBusError(f"offset {offset}: {name} needs {HEADER.size + layout.size} bytes, Total Length is {total}")
        return layout.unpack_from(body)

    try:
        if code == OpCode.CAN_TRANSMIT:
            op_id, ide, rtr, length = fixed(_TRANSMIT, "CAN Transmit")
            data = body[_TRANSMIT.size:]
            if len(data) != length or length > 8:
                raise LsBusError(f"offset {offset}: CAN Transmit DataLength {length}, {len(data)} data bytes")
            _check_id(op_id, _bool(ide, "Ide", offset))   # found by fuzz/can_fuzz.py: decode what encode accepts
            return CanTransmit(op_id, data, _bool(ide, "Ide", offset), _bool(rtr, "Rtr", offset)), end
        if code == OpCode.CAN_FD_TRANSMIT:
            op_id, ide, brs, esi, length = fixed(_FD_TRANSMIT, "CAN FD Transmit")
            data = body[_FD_TRANSMIT.size:]
            if len(data) != length or length not in FD_LENGTHS:
                raise LsBusError(f"offset {offset}: CAN FD Transmit DataLength {length}, {len(data)} data bytes")
            _check_id(op_id, _bool(ide, "Ide", offset))
            return CanFdTransmit(op_id, data, _bool(ide, "Ide", offset), _bool(brs, "Brs", offset),
                                 _bool(esi, "Esi", offset)), end
        if code == OpCode.CONFIRM:
            if len(body) != _ID.size:
                raise LsBusError(f"offset {offset}: Confirm Total Length {total}, expected 12")
            return Confirm(_ID.unpack(body)[0]), end
        if code == OpCode.ARBITRATION_LOST:
            if len(body) != _ID.size:
                raise LsBusError(f"offset {offset}: Arbitration Lost Total Length {total}, expected 12")
            return ArbitrationLost(_ID.unpack(body)[0]), end
        if code == OpCode.CONFIGURATION:
            if len(body) not in (2, 5) or body[0] not in (1, 2, 3, 4) or (len(body) == 5) != (body[0] < 4):
                raise LsBusError(f"offset {offset}: Configuration Total Length {total} for kind {body[:1].hex()}")
            return Configuration(body[0], struct.unpack_from("<I" if body[0] < 4 else "<B", body, 1)[0]), end
        if code == OpCode.BUS_ERROR:
            if len(body) != _BUS_ERROR.size:
                raise LsBusError(f"offset {offset}: Bus Error Total Length {total}, expected 15")
            op_id, error_code, flag, sender = _BUS_ERROR.unpack(body)
            return BusError(op_id, ErrorCode(error_code), ErrorFlag(flag), _bool(sender, "Is Sender", offset)), end
        if code == OpCode.STATUS:
            if len(body) != _STATUS.size:
                raise LsBusError(f"offset {offset}: Status Total Length {total}, expected 9")
            return Status(StatusKind(body[0])), end
    except ValueError as exc:  # an enum value outside its table
        raise LsBusError(f"offset {offset}: {exc}") from exc
    raise LsBusError(f"offset {offset}: unsupported OP code 0x{code:X}")


def decode_all(buffer: bytes) -> list[Operation]:
    """Every operation of a Tx_Data/Rx_Data buffer."""
    ops, offset = [], 0
    while offset < len(buffer):
        op, offset = decode(buffer, offset)
        ops.append(op)
    return ops


def from_message(msg: can.Message) -> CanTransmit | CanFdTransmit:
    if msg.is_fd:
        return CanFdTransmit(msg.arbitration_id, bytes(msg.data), msg.is_extended_id, msg.bitrate_switch,
                             msg.error_state_indicator)
    return CanTransmit(msg.arbitration_id, bytes(msg.data), msg.is_extended_id, msg.is_remote_frame)


def to_message(op: CanTransmit | CanFdTransmit, timestamp: float = 0.0) -> can.Message:
    if isinstance(op, CanFdTransmit):
        return can.Message(arbitration_id=op.id, data=op.data, is_extended_id=op.ide, is_fd=True,
                           bitrate_switch=op.brs, error_state_indicator=op.esi, timestamp=timestamp)
    return can.Message(arbitration_id=op.id, data=op.data, is_extended_id=op.ide, is_remote_frame=op.rtr,
                       timestamp=timestamp)
