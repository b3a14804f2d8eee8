"""ModelStructure declared exactly: every declared `dependencies` list (Outputs and InitialUnknowns) agrees with a
numerical probe of the FMU, for every FMU by table discovery: FMI 3 (arrays) exactly; FMI 2 and the scalar FMI 3
build exactly per variable (the union over its elements) and, per element, with no dependency missing.

Probe (the standard's knowns): at a generic point - start time 0.3 s (sin(omega t) != 0), every Float64 input
and parameter whose start value is 0 moved to 0.0123 (1 + j / 10 + k) for element k of the j-th variable (initial
states, observer starts (distinct, so that no difference of two of them vanishes),
integral gain; the encoder resolution, 0 for an ideal sensor, to 1.23e-5 (k + 1); tau_max and integral_max set to
0, "no limit") so that no dependency hides
behind a product with zero - each input and parameter element in turn is perturbed in Initialization Mode and
the outputs read; an output depends on a known when any of its values changes by more than 1e-10 of
max(1, |value|) (Int32 and Boolean: any change). The threshold separates the dependencies (changes of order
1e-3) from round-off: M(q) M(q)^-1 Kp e is computed through a Cholesky solve, so Kp[1] moves tau[2] by 1e-16. In Step Mode,
after three steps, each input element is perturbed the same way (direct feedthrough at a communication point;
from the start values when the FMU refuses the generic point at exitInitializationMode).
Perturbation: + 1.234567e-3 max(1, |x|) for Float64 (the other side when that leaves the range; not a round
number, so that no encoder resolution divides a position), +-1 for Int32, negation for Boolean. Undeclared lists (no attribute,
"depends on every known") are not allowed: every FMU, hand-written or generated, declares every list."""
from __future__ import annotations

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from .fmus import ARCHIVE_IDS, ARCHIVES, GENERATED, NAMES, ROOT, archive

START = 0.3
H = 5e-4
NO_LIMIT_ZEROS = {"tau_max", "integral_max"}
# The generated chains' geometry: unit joint axes and rotation matrices (orchestrator/robot/tables.py). No element
# can move alone (the FMU refuses a non-unit axis), so they stay at their start values and are not probed: they are
# declared where the mass matrix enters (they change M(q)), and the comparison leaves them out.
CONSTRAINED = {f"axis_{c}" for c in "xyz"} | {f"rot_{r}{c}" for r in "123" for c in "123"}


def _base(name: str) -> str:
    return name.split("[")[0]


class Probe:
    """One instance, values read and written by variable (FMI 2: scalar variables; FMI 3: whole arrays)."""

    def __init__(self, path, tmp_path):
        self.md = read_model_description(str(path))
        self.fmi = int(self.md.fmiVersion[0])
        unzip = fmpy.extract(str(path), unzipdir=str(tmp_path / "unzip"))
        cls = FMU2Slave if self.fmi == 2 else FMU3Slave
        self.fmu = cls(guid=self.md.guid, unzipDirectory=unzip,
                       modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName="probe")
        self.fmu.instantiate()
        self.outputs = [v for v in self.md.modelVariables if v.causality == "output"]

    def size(self, v) -> int:
        return int(np.prod([int(d.start) for d in v.dimensions])) if self.fmi == 3 and v.dimensions else 1

    def get(self, v) -> list:
        kind = v.type
        n = self.size(v)
        if self.fmi == 2:
            f = {"Real": self.fmu.getReal, "Integer": self.fmu.getInteger, "Boolean": self.fmu.getBoolean}[kind]
        else:
            f = {"Float64": self.fmu.getFloat64, "Int32": self.fmu.getInt32, "Boolean": self.fmu.getBoolean}[kind]
        return list(f([v.valueReference], n) if self.fmi == 3 else f([v.valueReference]))

    def set(self, v, values: list) -> None:
        kind = v.type
        if self.fmi == 2:
            f = {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger, "Boolean": self.fmu.setBoolean}[kind]
        else:
            f = {"Float64": self.fmu.setFloat64, "Int32": self.fmu.setInt32, "Boolean": self.fmu.setBoolean}[kind]
        f([v.valueReference], values)

    def snapshot(self) -> dict:
        return {v.name: self.get(v) for v in self.outputs}

    def moved_by(self, known) -> dict[str, set[int]]:
        """For each element k of `known`: the outputs that change when it is perturbed."""
        original = self.get(known)
        base = self.snapshot()
        moved = {}
        for k in range(len(original)):
            values = list(original)
            values[k] = perturbed(known, values[k])
            self.set(known, values)
            now = self.snapshot()
            moved[k] = {name for name in base if changed(now[name], base[name])}
            self.set(known, original)
        assert self.snapshot() == base, f"{known.name}: outputs not restored"
        return moved

    def initialize(self, knowns):
        if self.fmi == 2:
            self.fmu.setupExperiment(startTime=START)
            self.fmu.enterInitializationMode()
        else:
            self.fmu.enterInitializationMode(startTime=START)
        for j, v in enumerate(knowns):     # the generic point
            if _base(v.name) in NO_LIMIT_ZEROS:   # no limit (the generated robots' URDF efforts would clamp the
                self.set(v, [0.0] * self.size(v))   # torques of the generic point and hide every dependency)
                continue
            if v.type in ("Real", "Float64") and _base(v.name) not in CONSTRAINED:
                element = int(v.name.split("[")[1].rstrip("]")) - 1 if self.fmi == 2 and "[" in v.name else 0
                values = self.get(v)
                scale = 1.23e-5 if v.name.startswith("encoder_resolution") else 0.0123
                self.set(v, [x if x != 0 else scale * (1 + j / 10 + element + k) for k, x in enumerate(values)])

    def to_step_mode(self):
        self.fmu.exitInitializationMode()
        for k in range(3):
            self.fmu.doStep(currentCommunicationPoint=START + k * H, communicationStepSize=H)

    def free(self):
        try:
            self.fmu.terminate()
        except FMICallException:
            pass                   # not in Step Mode (a refused initialization): only free
        self.fmu.freeInstance()


def changed(now: list, base: list) -> bool:
    a, b = np.asarray(now, dtype=float), np.asarray(base, dtype=float)
    return bool(np.any(np.abs(a - b) > 1e-10 * np.maximum(1.0, np.abs(b))))


def perturbed(v, x):
    if v.type == "Boolean":
        return not x
    if v.type in ("Integer", "Int32"):
        hi = float(v.max) if v.max is not None else np.inf
        return x + 1 if x + 1 <= hi else x - 1
    delta = 1.234567e-3 * max(1.0, abs(x))
    hi = float(v.max) if v.max is not None else np.inf
    return x + delta if x + delta <= hi else x - delta


def declared(md, unknowns, fmi: int) -> dict:
    """output name -> (FMI 2: set of scalar names; FMI 3: set of variable names), or None when undeclared."""
    return {u.variable.name: (None if u.dependencies is None else {d.name for d in u.dependencies})
            for u in unknowns}


def probed(probe: Probe, knowns) -> dict:
    """The same structure from the probe."""
    found = {v.name: set() for v in probe.outputs}
    for known in knowns:
        for k, outputs in probe.moved_by(known).items():
            for name in outputs:
                found[name].add(known.name)
    return found


# Besides the suite's FMUs: the generated flexible-joint family (PandaFlex, orchestrator/robot/flex.py) and the
# Cartesian master (PandaCart, orchestrator/robot/cartesian.py).
FLEX_GENERATED = sorted(p.parent.name for p in GENERATED if p.parent.parent.name == "PandaFlex"
                        or p.parent.name == "PandaCartMasterRobot")
CASES = [(name, fmi, archive(name, fmi)) for name, fmi in ARCHIVES] + \
        [(name, "3-scalar", ROOT / "fmus" / "dist" / "fmi3-scalar" / f"{name}.fmu") for name in NAMES] + \
        [(name, fmi, archive(name, fmi)) for name in FLEX_GENERATED for fmi in (2, 3)]
IDS = ARCHIVE_IDS + [f"{n}-fmi3-scalar" for n in NAMES] + [f"{n}-fmi{fmi}" for n in FLEX_GENERATED for fmi in (2, 3)]


@pytest.mark.parametrize("name, fmi, path", CASES, ids=IDS)
def test_declared_dependencies_equal_the_probe(name, fmi, path, tmp_path):
    if not path.is_file():
        pytest.fail(f"{path} is missing: run `make fmus fmus-scalar`")
    probe = Probe(path, tmp_path)
    md = probe.md
    inputs = [v for v in md.modelVariables if v.causality == "input"]
    knowns = inputs + [v for v in md.modelVariables if v.causality == "parameter" and _base(v.name) not in CONSTRAINED]
    try:
        probe.initialize(knowns)
        initial = probed(probe, knowns)
        try:
            probe.to_step_mode()
        except FMICallException:   # the generic point is refused by the FMU's checks (e.g. joint limits of the
            probe.free()           # URDF robots): the Step Mode probe then starts from the start values
            probe = Probe(path, tmp_path / "at-start")
            probe.initialize([])
            probe.to_step_mode()
        step = probed(probe, inputs)
    finally:
        probe.free()
    for title, unknowns, found in (("InitialUnknowns", md.initialUnknowns, initial), ("Outputs", md.outputs, step)):
        want = {o: (None if d is None else {x for x in d if _base(x) not in CONSTRAINED})
                for o, d in declared(md, unknowns, fmi).items()}
        assert set(want) == {v.name for v in probe.outputs}, f"{title}: not every output is listed"
        for output, deps in want.items():
            assert deps is not None, f"{name} {title} {output}: no dependencies attribute"
            assert found[output] <= deps, (f"{name} FMI {fmi} {title} {output}: missing {sorted(found[output] - deps)}"
                                           f" (declared {sorted(deps)})")
        by_variable = _group(want, found) if fmi != 3 else {o: (want[o], found[o]) for o in want}
        for output, (deps, seen) in by_variable.items():
            assert deps is None or deps == seen, (f"{name} FMI {fmi} {title} {output}: declared {sorted(deps)}, "
                                                  f"probe {sorted(seen)}")


def _group(want: dict, found: dict) -> dict:
    """FMI 2 element lists -> per variable (q[1], q[2] -> q): the union of the elements' dependencies, each known
    by its variable name. Exact at this level; per element only no missing dependency is required (an element of
    a coupled output may be declared with every element of a known, e.g. Cft4 tau[1] with I2)."""
    def base(n):
        return n.split("[")[0]
    out: dict[str, tuple] = {}
    for output, deps in want.items():
        d, s = out.get(base(output), (set(), set()))
        if deps is None:
            out[base(output)] = (None, s)
            continue
        out[base(output)] = (None if d is None else d | {base(x) for x in deps}, s | {base(x) for x in found[output]})
    return out
