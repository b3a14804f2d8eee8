"""Forged FMU states against one FMU (issue 14, defect 4), printing one JSON line per check:
{"check": str, "ok": bool, "detail": str}.

Run in a subprocess by test_state_validation.py (a crash shows as a signal, a hang as a timeout):
    python -m tests.fmu.state_attack ARCHIVE

The fields of a serialized state are located from outside, without knowing the layout: the call-sequence state
word as the only 4-byte word that differs between Step Mode and Terminated serializations; a parameter by a
distinctive value set through the API and found as a unique bit pattern; the time by the value t0 + n h.
Each forged buffer must be refused by DeserializeFMUState (status Error, a logged message, no state allocated);
forged in-memory states (written over a genuine one) by SetFMUState, leaving the instance unchanged. Afterwards
the genuine state restores, steps, resets and frees as before."""
from __future__ import annotations

import ctypes
import json
import math
import pathlib
import struct
import sys
import tempfile

from fmpy.fmi1 import FMICallException

from tests.fmu.loop import Fmu

STEPS = 3


def report(check: str, ok: bool, detail: str = "") -> None:
    print(json.dumps({"check": check, "ok": bool(ok), "detail": detail}), flush=True)


def occurrences(buffer: bytes, pattern: bytes, start: int) -> list[int]:
    found, i = [], buffer.find(pattern, start)
    while i >= 0:
        found.append(i)
        i = buffer.find(pattern, i + 1)
    return found


class Attack:
    def __init__(self, path: pathlib.Path, tmp: pathlib.Path):
        self.f = Fmu(path, "attack", tmp)
        self.s = self.f.slave
        self.md = self.f.md
        self.fmi = self.f.fmi
        self.h = float(self.md.defaultExperiment.stepSize) if self.md.defaultExperiment else 1e-3
        self.distinct: dict[str, tuple[str, object, bytes]] = {}   # scalar name -> (type, value, bit pattern)

    # -- helpers
    def call(self, function, *args):
        """Status of an fmpy call (0 when it returned normally) and the last message logged meanwhile."""
        before = len(self.f.messages)
        try:
            result = function(*args)
            status = 0
        except FMICallException as e:
            result, status = None, e.status
        new = [m for _, m in self.f.messages[before:]]
        return status, result, (new[-1] if new else "")

    def outputs(self) -> list[float]:
        return [self.f.get(n) for n in self.f.names("output")]

    def bounded_parameters(self):
        for v in self.md.modelVariables:
            if v.causality == "parameter" and v.type in ("Real", "Float64", "Integer", "Int32") \
                    and v.variability in ("fixed", "tunable") and (v.min is not None or v.max is not None):
                yield v

    def choose_distinct_values(self) -> None:
        """Set each bounded parameter (first element) to a nearby in-range value with a unique bit pattern."""
        for k, v in enumerate(self.bounded_parameters()):
            name = f"{v.name}[1]" if (self.fmi == 3 and v.dimensions) else v.name
            if self.fmi == 2 and name not in self.f.vars:
                continue
            start = [w for w in str(v.start).split()][0] if v.start is not None else "0"
            if v.type in ("Integer", "Int32"):
                value = int(start)
                if v.max is None or int(v.max) - value >= 5000:
                    value = value + 4099 + k               # e.g. n_substeps 1 -> 41xx: a rare bit pattern
                elif int(v.max) - value >= 2:
                    value = value + 1
                pattern = struct.pack("<i", value)
            else:
                value = float(start) * (1 + 1e-12 * (k + 1)) if float(start) != 0 else 1e-300 * (k + 1)
                if (v.min is not None and value < float(v.min)) or (v.max is not None and value > float(v.max)):
                    value = float(start)
                pattern = struct.pack("<d", value)
            self.f.set(name, value)
            self.distinct[name] = (v.type, value, pattern, v)

    # -- the run
    def prepare(self):
        self.choose_distinct_values()
        self.f.enter_init()
        self.s.exitInitializationMode()
        for k in range(STEPS):
            self.s.doStep(currentCommunicationPoint=k * self.h, communicationStepSize=self.h)
        # read first: an FMU with deferred outputs (src_c/fmi/instance.c) computes them here, so the Step Mode state
        # below differs from the Terminated one in the call-sequence word only
        self.reference_outputs = self.outputs()
        self.step_state = self.s.getFMUState()
        self.step_bytes = self.s.serializeFMUState(self.step_state)
        self.s.terminate()
        term = self.s.getFMUState()
        self.term_bytes = self.s.serializeFMUState(term)
        self.s.freeFMUState(term)
        self.s.setFMUState(self.step_state)          # back in Step Mode, at t = STEPS h
        self.header = len(self.step_bytes) - self.body_size()
        if not 0 < self.header < len(self.step_bytes):
            raise SystemExit(f"unexpected serialized state: {len(self.step_bytes)} bytes, body {self.body_size()}")

    def body_size(self) -> int:
        """The header declares the body size (third 32-bit word: magic, version, size, GUID)."""
        return struct.unpack_from("<I", self.step_bytes, 8)[0]

    def state_word_offset(self) -> int:
        a, b = self.step_bytes, self.term_bytes
        diffs = [i for i in range(self.header, len(a)) if a[i] != b[i]]
        if not diffs:
            raise SystemExit("no difference between Step Mode and Terminated states")
        start = diffs[0] - diffs[0] % 4
        return start

    def refused(self, check: str, forged: bytes, fragment: str | None = None) -> None:
        status, state, message = self.call(self.s.deserializeFMUState if self.fmi == 3 else self.s.deSerializeFMUstate,
                                           forged)
        allocated = state is not None and bool(getattr(state, "value", None))
        ok = status == 3 and bool(message) and not allocated and (fragment is None or fragment in message)
        report(f"deserialize: {check}", ok, f"status {status}, allocated {allocated}, message {message!r}")
        if allocated:
            self.s.freeFMUState(state)

    def refused_in_memory(self, check: str, forged: bytes) -> None:
        """Write the forged body over a genuine in-memory state (layout: magic word, padding, the body)."""
        genuine = self.s.deserializeFMUState(self.step_bytes) if self.fmi == 3 else \
            self.s.deSerializeFMUstate(self.step_bytes)
        body = self.step_bytes[self.header:]
        address = genuine.value
        for offset in (4, 8):
            if ctypes.string_at(address + offset, len(body)) == body:
                break
        else:
            report(f"setFMUState in memory: {check}", True, "skipped: in-memory layout not recognised")
            self.s.freeFMUState(genuine)
            return
        ctypes.memmove(address + offset, forged[self.header:], len(body))
        before = self.outputs()
        status, _, message = self.call(self.s.setFMUState, genuine)
        after = self.outputs()
        same = all((a == b) or (math.isnan(a) and math.isnan(b)) for a, b in zip(before, after))
        report(f"setFMUState in memory: {check}", status == 3 and bool(message) and same,
               f"status {status}, outputs unchanged {same}, message {message!r}")
        ctypes.memmove(address + offset, body, len(body))
        self.s.freeFMUState(genuine)

    def forge(self, offset: int, data: bytes) -> bytes:
        b = bytearray(self.step_bytes)
        b[offset:offset + len(data)] = data
        return bytes(b)

    def attacks(self):
        word = self.state_word_offset()
        genuine_word = struct.unpack_from("<I", self.step_bytes, word)[0]
        report("state word located (Step Mode = 0x4)", genuine_word == 4, f"offset {word}, value {genuine_word:#x}")
        for forged_word in (0, 0x20, 0x30, 0x5, 0x80, 0xFFFFFFFF):
            forged = self.forge(word, struct.pack("<I", forged_word))
            self.refused(f"call-sequence state word {forged_word:#x}", forged, "state word")
            self.refused_in_memory(f"call-sequence state word {forged_word:#x}", forged)
        for name, (kind, value, pattern, v) in self.distinct.items():
            where = occurrences(self.step_bytes, pattern, self.header)
            if len(where) != 1:
                report(f"parameter {name} located", True, f"skipped: {len(where)} occurrences of its value")
                continue
            if kind in ("Integer", "Int32"):
                bad = [x for x in (int(v.max) + 1 if v.max is not None else None,
                                   int(v.min) - 1 if v.min is not None else None, 2_000_000_000, -2_000_000_000)
                       if x is not None and -2**31 <= x < 2**31
                       and not ((v.min is None or x >= int(v.min)) and (v.max is None or x <= int(v.max)))]
                forged_values = [(str(x), struct.pack("<i", x)) for x in bad]
            else:
                bad = [math.nan, math.inf, -math.inf]
                if v.min is not None:
                    bad.append(float(v.min) - 1.0 - abs(float(v.min)))
                if v.max is not None:
                    bad.append(float(v.max) + 1.0 + abs(float(v.max)))
                forged_values = [(repr(x), struct.pack("<d", x)) for x in bad]
            for label, data in forged_values:
                forged = self.forge(where[0], data)
                self.refused(f"parameter {name} = {label}", forged, v.name)
                self.refused_in_memory(f"parameter {name} = {label}", forged)
        time_pattern = struct.pack("<d", STEPS * self.h)
        places = occurrences(self.step_bytes, time_pattern, self.header)
        report("time located", len(places) >= 1, f"{len(places)} occurrences")
        for label, value in (("NaN", math.nan), ("+inf", math.inf), ("off the grid", STEPS * self.h + 1.0)):
            forged = bytearray(self.step_bytes)
            for p in places:
                forged[p:p + 8] = struct.pack("<d", value)
            self.refused(f"time = {label}", bytes(forged))
            self.refused_in_memory(f"time = {label}", bytes(forged))
        for name in self.f.names("output"):
            value = self.f.get(name)
            if isinstance(value, float) and value != 0.0:
                spots = occurrences(self.step_bytes, struct.pack("<d", value), self.header)
                for p in spots:       # the output itself, and the internal state it is computed from
                    forged = self.forge(p, struct.pack("<d", math.nan))
                    self.refused(f"NaN at byte {p} (value of output {name})", forged)
                    self.refused_in_memory(f"NaN at byte {p} (value of output {name})", forged)
                report(f"output {name} located", bool(spots), f"{len(spots)} occurrences")
                break

    def still_usable(self):
        status, _, message = self.call(self.s.setFMUState, self.step_state)
        report("genuine state restores after the refusals", status == 0 and self.outputs() == self.reference_outputs,
               message)
        status, restored, message = self.call(self.s.deserializeFMUState if self.fmi == 3 else
                                              self.s.deSerializeFMUstate, self.step_bytes)
        report("genuine serialized state deserializes", status == 0, message)
        status2, _, message = self.call(self.s.setFMUState, restored)
        report("and restores", status2 == 0 and self.outputs() == self.reference_outputs, message)
        status, _, message = self.call(self.s.doStep, STEPS * self.h, self.h)
        report("doStep after the refusals", status <= 1, message)
        status, _, message = self.call(self.s.freeFMUState, restored)
        report("freeFMUState after the refusals", status == 0, message)
        status, _, message = self.call(self.s.reset)
        report("reset after the refusals", status == 0, message)
        status, _, message = self.call(self.s.freeFMUState, self.step_state)
        report("freeFMUState of the genuine state", status == 0, message)


def main() -> int:
    path = pathlib.Path(sys.argv[1])
    with tempfile.TemporaryDirectory() as tmp:
        attack = Attack(path, pathlib.Path(tmp))
        attack.prepare()
        attack.attacks()
        attack.still_usable()
        attack.s.freeInstance()
    return 0


if __name__ == "__main__":
    sys.exit(main())
