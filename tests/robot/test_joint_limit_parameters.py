"""URDF position limits become per-joint bounds of the generated robots' q0: FMI 2 declares them per scalar
q0[j], FMI 3 the envelope on the array (min of the lower, max of the upper limits), and the FMU checks each
element against its own joint's limits. Limits taken from pinocchio's reading of the URDF (independent parser):
a q0[j] just outside joint j's range - also one inside the FMI 3 envelope - is refused with fmi2Error/fmi3Error
(status 3) and a logged message naming q0[j]; the range's midpoint is accepted."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from orchestrator.robot.examples import example_urdf
from orchestrator.robot.urdf import load_chain
from tests.robot.conftest import pinocchio_model

ROOT = Path(__file__).resolve().parents[2]
ARCHIVES = [("PandaSlavePlant", 2), ("PandaMasterRobot", 3), ("PandaFlexSlavePlant", 3), ("PandaFlexMasterRobot", 2)]


def panda_limits() -> tuple[np.ndarray, np.ndarray]:
    chain = load_chain(example_urdf("panda"), tip="panda_link8")     # only for the locked finger joints
    model = pinocchio_model(example_urdf("panda"), chain.locked)
    return np.asarray(model.lowerPositionLimit), np.asarray(model.upperPositionLimit)


def reports(archive: Path, cases: list[list]) -> list[dict]:
    """tests/fmu/bad_input.py in a subprocess (a crash shows as a non-zero exit), one fresh instance per case."""
    result = subprocess.run([sys.executable, "-m", "tests.fmu.bad_input", str(archive), json.dumps(cases)],
                            cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-2000:]
    return [json.loads(line) for line in result.stdout.splitlines() if line.startswith("{")]


@pytest.mark.parametrize("name,fmi", ARCHIVES, ids=[f"{n}-fmi{f}" for n, f in ARCHIVES])
def test_q0_outside_its_joint_limits_is_refused(name, fmi):
    archive = ROOT / "fmus" / "dist" / f"fmi{fmi}" / f"{name}.fmu"
    if not archive.is_file():
        pytest.fail(f"{archive.relative_to(ROOT)} is missing: run `make robots`")
    lower, upper = panda_limits()
    declared = {v.name: v for v in read_model_description(str(archive)).modelVariables if v.name.startswith("q0")}
    if fmi == 2:
        for j in range(7):
            v = declared[f"q0[{j + 1}]"]
            assert (float(v.min), float(v.max)) == (lower[j], upper[j]), j + 1
    else:
        assert (float(declared["q0"].min), float(declared["q0"].max)) == (lower.min(), upper.max())
    cases = []
    for j in range(7):
        cases += [["set_parameter", f"q0[{j + 1}]", x] for x in (lower[j] - 0.01, upper[j] + 0.01,
                                                                  0.5 * (lower[j] + upper[j]))]
    # joint 4's range [-3.07, -0.07] lies inside the envelope: 0.0 only its own limit refuses
    cases.append(["set_parameter", "q0[4]", 0.0])
    results = reports(archive, cases)
    assert len(results) == len(cases)
    for (_, target, value), report in zip(cases, results):
        j = int(target[3:-1]) - 1
        if lower[j] <= value <= upper[j]:
            assert report["status"] == 0, report
        else:
            assert report["status"] == 3, report
            assert any(target in m and "rejected" in m for m in report["messages"]), report


TABLE = """[fmu]
name = "Bounds"
description = "per-element bounds"
joints = 2
default_step = 0.001
stop_time = 1.0

[[variable]]
name = "q0"
causality = "parameter"
vector = {vector}
unit = "rad"
start = {start}
min = {lo}
max = [1.0, 2.0]
description = "Initial joint position"
"""


@pytest.mark.parametrize("vector,start,lo,reason", [
    ("true", "[0.0, -1.5]", "[-1.0, -2.0]", None),
    ("true", "[0.0, -2.5]", "[-1.0, -2.0]", "start value -2.5 of element 2 is outside its bounds"),
    ("true", "[0.0, 0.0]", "[-1.0]", "one bound per joint"),
    ("false", "0.0", "[-1.0, -2.0]", "one bound per joint"),
])
def test_fmubuild_per_element_bounds(tmp_path, vector, start, lo, reason):
    """fmubuild takes a list min/max as one bound per element (start checked against it, the envelope as the
    variable's min/max) and names the variable and the reason for a malformed list."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("fmubuild", ROOT / "fmus" / "fmubuild.py")
    fmubuild = importlib.util.module_from_spec(spec)
    sys.modules["fmubuild"] = fmubuild
    spec.loader.exec_module(fmubuild)
    (tmp_path / "variables.toml").write_text(TABLE.format(vector=vector, start=start, lo=lo))
    if reason is None:
        q0 = next(v for v in fmubuild.load_table(tmp_path).variables if v.name == "q0")
        assert (q0.element_min, q0.element_max, q0.min, q0.max) == ((-1.0, -2.0), (1.0, 2.0), -2.0, 2.0)
        assert 'min="-2.0" max="2.0"' in fmubuild._range_attrs(q0, 1)
        assert 'min="-2.0" max="2.0"' in fmubuild._range_attrs(q0) and 'min="-1.0"' in fmubuild._range_attrs(q0, 0)
    else:
        with pytest.raises(fmubuild.TableError, match=reason) as raised:
            fmubuild.load_table(tmp_path)
        assert "q0" in str(raised.value)
