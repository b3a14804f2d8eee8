"""Frame layouts of the adapter and their DBC text.

Every adapter frame has the same shape (Intel byte order, signed counts):

    bytes 0 ..          joint counts, little-endian two's complement
    byte  L-2           Seq: 8-bit rolling sequence counter
    byte  L-1           Crc: CRC-8 SAE J1850 over bytes 0 .. L-2
    (bytes between the last count and Seq are reserved, sent as 0)

classic CAN, L = 8:  two joints as *24-bit* signed counts (bytes 0-2, 3-5).
    Two 32-bit counts would already fill the 8 bytes, leaving no room for the counter
    and the CRC, so classic frames carry 24 bits: +-8 388 607 counts (more than 4000
    revolutions of a 2000-pulse encoder). A count outside that range is sent as the
    sentinel -8 388 608 (0x800000); the receiver counts it as `saturated` and never
    delivers it.
CAN FD, L = 64: up to 15 joints as 32-bit signed counts (bytes 0-59), bytes 60-61
    reserved; the sentinel is -2**31.
CAN FD authenticated (SecOC style, orchestrator/can/auth.py), L = 64: up to 14 joints as
    32-bit counts (bytes 0-55), `Mac` = the truncated 32-bit MAC in bytes 56-59, bytes
    60-61 reserved; the CRC covers the MAC too.

The DBC factor of each joint signal is the route's scale (counts -> rad or m), so a
logged trace opens in the usual CAN tools with physical values. `python -m
orchestrator.can.dbc` regenerates the shipped `encoders.dbc`.
"""
from __future__ import annotations

import dataclasses
import importlib.resources
import sys
from collections.abc import Sequence

import cantools

from .errors import DbcLayoutError

SEQ_SIGNAL = "Seq"
CRC_SIGNAL = "Crc"
MAC_SIGNAL = "Mac"
MAC_BYTE, MAC_BYTES = 56, 4   # authenticated frames: truncated MAC in bytes 56..59
EXTENDED_FLAG = 0x80000000  # DBC marks 29-bit identifiers with bit 31


@dataclasses.dataclass(frozen=True)
class FrameLayout:
    """Byte layout of one frame kind."""

    name: str
    length: int       # bytes
    count_bits: int   # width of each joint count
    capacity: int     # joints per frame
    authenticated: bool = False   # carries the 32-bit MAC at MAC_BYTE

    @property
    def count_max(self) -> int:
        return (1 << (self.count_bits - 1)) - 1

    @property
    def sentinel(self) -> int:
        return -(1 << (self.count_bits - 1))


CLASSIC = FrameLayout("classic", length=8, count_bits=24, capacity=2)
FD = FrameLayout("fd", length=64, count_bits=32, capacity=15)
FD_AUTH = FrameLayout("fd_auth", length=64, count_bits=32, capacity=14, authenticated=True)


def layout_for(fd: bool, authenticated: bool = False) -> FrameLayout:
    if authenticated:
        return FD_AUTH
    return FD if fd else CLASSIC


@dataclasses.dataclass(frozen=True)
class MessageSpec:
    """One message to write into a DBC: a route, or a template of the shipped file."""

    name: str
    frame_id: int
    fd: bool
    scales: tuple[float, ...]          # one factor per joint signal
    units: tuple[str, ...] = ()
    comments: tuple[str, ...] = ()     # per joint signal (e.g. the source variable)
    comment: str = ""
    cycle_time_ms: int = 0
    sender: str = "SENDER"
    receiver: str = "RECEIVER"
    extended: bool | None = None       # 29-bit identifier; None: frame_id > 0x7FF
    authenticated: bool = False        # SecOC-style MAC (CAN FD only)

    @property
    def layout(self) -> FrameLayout:
        return layout_for(self.fd, self.authenticated)

    @property
    def is_extended(self) -> bool:
        return self.frame_id > 0x7FF if self.extended is None else self.extended

    @property
    def dbc_id(self) -> int:
        return self.frame_id | EXTENDED_FLAG if self.is_extended else self.frame_id


def _quote(text: str) -> str:
    return text.replace('"', "'")


def render_dbc(specs: Sequence[MessageSpec], header_comment: str = "") -> str:
    """DBC text for `specs`."""
    nodes = sorted({s.sender for s in specs} | {s.receiver for s in specs})
    out = ['VERSION ""', "", "NS_ :", "    CM_", "    BA_DEF_", "    BA_", "    BA_DEF_DEF_", "",
           "BS_:", "", "BU_: " + " ".join(nodes), ""]
    comments = []
    if header_comment:
        comments.append(f'CM_ "{_quote(header_comment)}";')
    for spec in specs:
        lay = spec.layout
        if not 1 <= len(spec.scales) <= lay.capacity:
            raise DbcLayoutError(f"{spec.name}: {len(spec.scales)} joints, a {lay.name} frame holds 1..{lay.capacity}")
        out.append(f"BO_ {spec.dbc_id} {spec.name}: {lay.length} {spec.sender}")
        for j, scale in enumerate(spec.scales):
            unit = spec.units[j] if j < len(spec.units) else ""
            out.append(f" SG_ Joint{j + 1} : {j * lay.count_bits}|{lay.count_bits}@1- ({scale!r},0) "
                       f"[{-lay.count_max * scale!r}|{lay.count_max * scale!r}] \"{_quote(unit)}\" {spec.receiver}")
        if lay.authenticated:
            out.append(f" SG_ {MAC_SIGNAL} : {MAC_BYTE * 8}|{MAC_BYTES * 8}@1+ (1,0) [0|{(1 << 8 * MAC_BYTES) - 1}] "
                       f"\"\" {spec.receiver}")
        out.append(f" SG_ {SEQ_SIGNAL} : {(lay.length - 2) * 8}|8@1+ (1,0) [0|255] \"\" {spec.receiver}")
        out.append(f" SG_ {CRC_SIGNAL} : {(lay.length - 1) * 8}|8@1+ (1,0) [0|255] \"\" {spec.receiver}")
        out.append("")
        if spec.comment:
            comments.append(f'CM_ BO_ {spec.dbc_id} "{_quote(spec.comment)}";')
        for j, text in enumerate(spec.comments):
            comments.append(f'CM_ SG_ {spec.dbc_id} Joint{j + 1} "{_quote(text)}";')
        if lay.authenticated:
            comments.append(f'CM_ SG_ {spec.dbc_id} {MAC_SIGNAL} "truncated MAC (SecOC style): first 4 bytes of '
                            f'HMAC-SHA256 over identifier, full freshness counter and bytes 0..{MAC_BYTE - 1} '
                            f'(orchestrator/can/auth.py)";')
        comments.append(f'CM_ SG_ {spec.dbc_id} {SEQ_SIGNAL} "rolling sequence counter, +1 per sample";')
        comments.append(f'CM_ SG_ {spec.dbc_id} {CRC_SIGNAL} "CRC-8 SAE J1850 (poly 0x1D, init 0xFF, '
                        f'xorout 0xFF) over bytes 0..{lay.length - 2}";')
    out += comments
    out += ['BA_DEF_ BO_ "VFrameFormat" ENUM "StandardCAN","ExtendedCAN",'
            + ",".join(['"reserved"'] * 12) + ',"StandardCAN_FD","ExtendedCAN_FD";',
            'BA_DEF_ BO_ "GenMsgCycleTime" INT 0 65535;',
            'BA_DEF_DEF_ "VFrameFormat" "StandardCAN";',
            'BA_DEF_DEF_ "GenMsgCycleTime" 0;']
    for spec in specs:
        extended = spec.is_extended
        fmt = (15 if extended else 14) if spec.fd else (1 if extended else 0)
        out.append(f'BA_ "VFrameFormat" BO_ {spec.dbc_id} {fmt};')
        if spec.cycle_time_ms:
            out.append(f'BA_ "GenMsgCycleTime" BO_ {spec.dbc_id} {spec.cycle_time_ms};')
    return "\n".join(out) + "\n"


def load_database(text: str) -> cantools.database.can.Database:
    return cantools.database.load_string(text, database_format="dbc", strict=True)


def shipped_dbc_text() -> str:
    return importlib.resources.files(__package__).joinpath("encoders.dbc").read_text(encoding="utf-8")


# Templates in the shipped file: counts (factor 1); routes get their own factor.
SHIPPED_HEADER = ("Encoder frames of the robosync CAN adapter. classic CAN: 2 joints x 24-bit signed "
                  "counts (32-bit counts plus counter and CRC do not fit in 8 bytes), sentinel 0x800000 = "
                  "count out of range. CAN FD: 64 bytes, up to 15 joints x 32-bit signed counts, sentinel "
                  "0x80000000. Byte L-2 = sequence counter, byte L-1 = CRC-8 SAE J1850 over bytes 0..L-2. "
                  "Joint factor = encoder resolution of the route (counts to rad or m); templates here use 1.")
SHIPPED_SPECS = (
    MessageSpec("MasterEncodersClassic", 0x101, False, (1.0, 1.0), ("count", "count"),
                comment="master robot encoder counts, joints 1-2", sender="MASTER", receiver="CONTROLLER"),
    MessageSpec("SlaveEncodersClassic", 0x102, False, (1.0, 1.0), ("count", "count"),
                comment="slave plant encoder counts, joints 1-2", sender="SLAVE", receiver="CONTROLLER"),
    MessageSpec("MasterEncodersFD", 0x111, True, (1.0,) * 4, ("count",) * 4,
                comment="master robot encoder counts, joints 1-4 (up to 15)", sender="MASTER", receiver="CONTROLLER"),
    MessageSpec("SlaveEncodersFD", 0x112, True, (1.0,) * 4, ("count",) * 4,
                comment="slave plant encoder counts, joints 1-4 (up to 15)", sender="SLAVE", receiver="CONTROLLER"),
    MessageSpec("TorqueCommandClassic", 0x201, False, (1e-4, 1e-4), ("N.m", "N.m"),
                comment="slave controller torque command, fixed point 1e-4 N.m", sender="CONTROLLER", receiver="SLAVE"),
    MessageSpec("TorqueCommandFD", 0x211, True, (1e-4,) * 4, ("N.m",) * 4,
                comment="slave controller torque command, fixed point 1e-4 N.m", sender="CONTROLLER", receiver="SLAVE"),
)


def main(argv: Sequence[str] | None = None) -> int:
    """Write the shipped DBC text to stdout (redirect it into encoders.dbc)."""
    sys.stdout.write(render_dbc(SHIPPED_SPECS, SHIPPED_HEADER))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
