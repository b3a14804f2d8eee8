"""A restored FMU state never supplies the rigid FMUs' caches (MODEL_STATE_RESTORED, fmus/shared/rigid_*_state.h).

The caches live in the model state and so in every serialized state: the controller's frame (kinematics, M_s and
its factor of the last q_s, reused while q_s is byte for byte the same and no parameter was set; with it the
outputs' Coriolis product C_s(q_s, q^sd) e^d for the next step's first observer evaluation, which a rebuilt frame
drops), the masters' desired motion of the last t, and the model of the parameters with its attachment to the generated chain code (an
index; only the generated URDF FMUs have code). A forged state keeps the cache key valid (its valid flag set, the state's own q_s) and changes what it
maps to; deserialized
into a fresh instance, its next steps must give bit for bit what the genuine state's restore gives. That holds
only when the restore drops the caches: the trial evaluation that validates a state (a NaN frame would be refused)
and the instance it is set into (a wrong frame or code would be used).

The layout comes from the archive itself: tests/fmu/state_layout.c, compiled against its sources/, prints the
offsets (offsetof) of the cache fields in the serialized body, so a changed layout moves the forgery with it."""
from __future__ import annotations

import pathlib
import shutil
import struct
import subprocess
import zipfile

import fmpy
import pytest

from tests.fmu import fmus
from tests.fmu.loop import Fmu

STEPS = 3
PROBE = pathlib.Path(__file__).with_name("state_layout.c")
FOLDERS = {p.parent.name: p.parent for p in fmus.TABLE_FILES}   # hand-written and the suite's generated tables


def includes(name: str, header: str) -> bool:
    return any(f'#include "{header}"' in p.read_text() for p in FOLDERS[name].glob("binding.[ch]"))


# the frame: every rigid controller (hand-written Arm2, Cft4; generated); the code attachment: the FMUs over the
# generic-chain adapter (the hand-written families attach without the cache)
FRAME_FMUS = [n for n in fmus.NAMES if includes(n, "rigid_controller_state.h")]
CODE_FMUS = [n for n in fmus.NAMES if includes(n, "chain_family.h")
             and (includes(n, "rigid_controller_state.h") or includes(n, "rigid_plant_state.h"))]
# the desired motion: the rigid masters (hand-written and generated)
MASTER_FMUS = [n for n in fmus.NAMES if n.endswith("MasterRobot") and includes(n, "rigid_plant_state.h")]


def archive_of(name: str, fmi: int) -> pathlib.Path:
    path = fmus.archive(name, fmi)
    if not path.exists():
        pytest.fail(f"{path.relative_to(fmus.ROOT)} is missing: run `make fmus robots`")
    return path


def layout(path: pathlib.Path, tmp: pathlib.Path) -> dict[str, tuple[int, int]]:
    """field -> (offset in the serialized body, size), from the archive's own headers."""
    with zipfile.ZipFile(path) as z:
        z.extractall(tmp / "archive", [n for n in z.namelist() if n.startswith("sources/")])
    cc = shutil.which("gcc") or shutil.which("cc")
    assert cc, "no C compiler"
    binary = tmp / "state_layout"
    subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", f"-I{tmp / 'archive' / 'sources'}",
                    "-o", str(binary), str(PROBE)], check=True, capture_output=True, text=True)
    out = subprocess.run([str(binary)], check=True, capture_output=True, text=True).stdout
    return {f: (int(o), int(s)) for f, o, s in (line.split() for line in out.splitlines())}


class Run:
    """One FMU: a state after STEPS steps (inputs set to distinct in-range values), serialized."""

    def __init__(self, path: pathlib.Path, tmp: pathlib.Path, parameters: dict | None = None):
        self.path, self.tmp, self.count = path, tmp, 0
        self.unzipped = tmp / "unzipped"   # one copy of the binary for every instance (no static data)
        if not self.unzipped.exists():
            fmpy.extract(str(path), unzipdir=str(self.unzipped))
        self.f = self.instance()
        self.h = float(self.f.md.defaultExperiment.stepSize)
        for k, n in enumerate(n for n in self.f.names("input") if self.start(n) is not None):
            self.f.set(n, self.start(n) + 0.01 * (k + 1))
        for n, x in (parameters or {}).items():
            self.f.set(n, x)
        self.f.enter_init()
        self.f.slave.exitInitializationMode()
        for k in range(STEPS):
            self.f.slave.doStep(currentCommunicationPoint=k * self.h, communicationStepSize=self.h)
        self.outputs()   # the outputs at this q_s: the frame of the next step cached
        self.state = self.serialize()

    def start(self, scalar: str) -> float | None:
        """The start value of a Float64 scalar (q[2] style names), from the model description."""
        v, i = self.f._ref(scalar)
        return float(str(v.start).split()[i]) if v.type in ("Real", "Float64") and v.start is not None else None

    def instance(self) -> Fmu:
        self.count += 1
        return Fmu(self.path, f"i{self.count}", self.tmp, str(self.unzipped))

    def serialize(self) -> bytes:
        state = self.f.slave.getFMUState()
        data = self.f.slave.serializeFMUState(state)
        self.f.slave.freeFMUState(state)
        return data

    def outputs(self) -> list[float]:
        return [self.f.get(n) for n in self.f.names("output")]

    def body(self, lay: dict[str, tuple[int, int]]) -> int:
        """The header's length; checks that the probe's snapshot is the binary's (the header declares its size)."""
        size = lay["snapshot"][1]
        assert struct.unpack_from("<I", self.state, 8)[0] == size, "state_layout.c disagrees with the binary"
        return len(self.state) - size

    def restored_steps(self, state: bytes) -> list[bytes]:
        """A fresh instance given the state: its outputs (as bit patterns) after each of two further steps."""
        f = self.instance()
        saved = f.slave.deserializeFMUState(state)
        f.slave.setFMUState(saved)
        f.slave.freeFMUState(saved)
        seen = []
        for k in range(STEPS, STEPS + 2):
            f.slave.doStep(currentCommunicationPoint=k * self.h, communicationStepSize=self.h)
            seen.append(struct.pack(f"<{len(f.names('output'))}d", *[f.get(n) for n in f.names("output")]))
        f.free()
        return seen


def field(state: bytes, at: int, lay, name: str) -> bytes:
    offset, size = lay[name]
    return state[at + offset:at + offset + size]


def replaced(state: bytes, at: int, lay, name: str, value: bytes) -> bytes:
    offset, size = lay[name]
    assert len(value) == size
    return state[:at + offset] + value + state[at + offset + size:]


def test_the_rigid_fmus_are_found():
    assert {"Arm2SlaveController", "Cft4SlaveController"} <= set(FRAME_FMUS)
    assert {"Arm2MasterRobot", "Cft4MasterRobot"} <= set(MASTER_FMUS)
    if "PandaSlaveController" in fmus.NAMES:   # `make robots`
        assert {"PandaSlaveController", "PandaSlavePlant", "PandaMasterRobot"} <= set(CODE_FMUS)


@pytest.mark.parametrize("forgery", ("another_q_s", "nan"))
@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("name", FRAME_FMUS)
def test_a_forged_controller_frame_is_not_used(tmp_path, name, fmi, forgery):
    """Under the key (valid, q_s) of the state's own, the frame of another q_s (a genuine frame, for the wrong
    configuration) or NaN (which the restore's trial evaluation would refuse): the restore recomputes it."""
    path = archive_of(name, fmi)
    lay = layout(path, tmp_path)
    run = Run(path, tmp_path)
    at = run.body(lay)
    genuine = run.state
    n = lay["data.q_s"][1] // 8
    q_s = field(genuine, at, lay, "data.q_s")
    assert field(genuine, at, lay, "data.internal.frame.q_s")[:8 * n] == q_s, "the frame is not cached at q_s"
    assert struct.unpack("<i", field(genuine, at, lay, "data.internal.frame.valid"))[0], "no frame cached"
    if forgery == "nan":
        wrong_frame = b"\xff" * lay["data.internal.frame.frame"][1]
    else:   # the same instance's frame at another q_s
        other = [x + 0.2 for x in struct.unpack(f"<{n}d", q_s)]
        for k, x in enumerate(other):
            run.f.set(f"q_s[{k + 1}]", x)
        run.outputs()
        moved = run.serialize()
        assert field(moved, at, lay, "data.internal.frame.q_s")[:8 * n] == struct.pack(f"<{n}d", *other)
        wrong_frame = field(moved, at, lay, "data.internal.frame.frame")
    assert wrong_frame != field(genuine, at, lay, "data.internal.frame.frame")
    forged = replaced(genuine, at, lay, "data.internal.frame.frame", wrong_frame)
    assert run.restored_steps(forged) == run.restored_steps(genuine)
    run.f.free()


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("name", MASTER_FMUS)
def test_a_forged_desired_motion_is_not_used(tmp_path, name, fmi):
    """The master's q_d of the last t (the outputs at a servo tick, read again by the tick's sample in the next
    doStep): another q_d under the state's own key would change the PID torque of that step. The restore drops it."""
    path = archive_of(name, fmi)
    lay = layout(path, tmp_path)
    run = Run(path, tmp_path)
    at = run.body(lay)
    genuine = run.state
    assert struct.unpack("<i", field(genuine, at, lay, "data.internal.desired.valid"))[0], "no desired motion kept"
    n = lay["data.internal.desired.q"][1] // 8
    wrong = struct.pack(f"<{n}d", *[x + 0.5 for x in struct.unpack(f"<{n}d", field(genuine, at, lay,
                                                                                     "data.internal.desired.q"))])
    forged = replaced(genuine, at, lay, "data.internal.desired.q", wrong)
    assert run.restored_steps(forged) == run.restored_steps(genuine)
    run.f.free()


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("name", CODE_FMUS)
def test_a_forged_code_attachment_is_not_used(tmp_path, name, fmi):
    """A changed link mass has no generated code; the state claims the robot's: the restore searches again."""
    path = archive_of(name, fmi)
    lay = layout(path, tmp_path)
    defaults = Run(path, tmp_path)
    at = defaults.body(lay)
    code = field(defaults.state, at, lay, "data.internal.chain_code.code")
    assert struct.unpack("<i", code)[0] >= 0, "the defaults do not attach the generated code"
    masses = [n for n in defaults.f.names("parameter") if n.startswith("mass[")]
    heavier = Run(path, tmp_path, {m: 1.25 * defaults.start(m) for m in masses})
    genuine = heavier.state
    assert struct.unpack("<i", field(genuine, at, lay, "data.internal.chain_code.code"))[0] == -1
    assert struct.unpack("<i", field(genuine, at, lay, "data.internal.chain_code.valid"))[0], "no model cached"
    assert field(genuine, at, lay, "data.internal.chain_code.model") != field(defaults.state, at, lay,
                                                                              "data.internal.chain_code.model")
    forged = replaced(genuine, at, lay, "data.internal.chain_code.code", code)
    assert heavier.restored_steps(forged) == heavier.restored_steps(genuine)
    defaults.f.free()
    heavier.f.free()


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("name", CODE_FMUS)
def test_a_serialized_state_carries_no_code_address(tmp_path, name, fmi):
    """The instance's model points at its generated code (model.code); the serialized bytes hold the index only
    (MODEL_STATE_SERIALIZED): no address of the binary leaves the process."""
    path = archive_of(name, fmi)
    lay = layout(path, tmp_path)
    run = Run(path, tmp_path)
    at = run.body(lay)
    assert struct.unpack("<i", field(run.state, at, lay, "data.internal.chain_code.code"))[0] >= 0, "no code attached"
    assert struct.unpack("<i", field(run.state, at, lay, "data.internal.chain_code.valid"))[0], "no model cached"
    pointer = "data.internal.chain_code.model.code"
    assert field(run.state, at, lay, pointer) == bytes(lay[pointer][1])
    run.f.free()
