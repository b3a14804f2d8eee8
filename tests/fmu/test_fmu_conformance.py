"""FMI conformance and robustness of every FMU archive, both FMI versions (parametrized over fmus/*/variables.toml)."""
import json
import math
import pathlib
import subprocess
import sys
import tempfile

import numpy as np
import pytest
from fmpy.validation import validate_fmu

from tests.fmu import fmus
from tests.fmu.loop import Fmu

ROOT = fmus.ROOT
H = 5e-4


@pytest.mark.parametrize("name,fmi", fmus.ARCHIVES, ids=fmus.ARCHIVE_IDS)
def test_fmpy_validate_reports_no_problem(name, fmi):
    path = fmus.archive(name, fmi)
    assert path.exists(), f"{path} missing: run `make fmus`"
    assert validate_fmu(str(path)) == []


@pytest.mark.parametrize("name,fmi", fmus.ARCHIVES, ids=fmus.ARCHIVE_IDS)
def test_every_physical_variable_has_unit_and_description(name, fmi):
    from fmpy import read_model_description
    md = read_model_description(str(fmus.archive(name, fmi)))
    for v in md.modelVariables:
        assert v.description, v.name
        if v.type in ("Real", "Float64"):
            # an FMI 3 array has one unit attribute: arrays over joints of different kinds (prismatic and
            # revolute) name their units per element in the description instead
            per_element = fmi == 3 and v.dimensions and "[units per element:" in v.description
            assert v.unit or (v.declaredType and v.declaredType.unit) or per_element, v.name
    assert float(md.defaultExperiment.stepSize) == pytest.approx(5e-4)


def bad_input_cases(name: str) -> list[list]:
    """Every bad-input case of one FMU (its table says which inputs and positive parameters it has)."""
    target = fmus.float_inputs(name)[0]
    cases = [["step_before_init"], ["set_after_terminate", target]]
    cases += [["set_input", target, v] for v in ("nan", "inf", "-inf")]
    cases += [["step_size", h] for h in (0.0, -1e-3, "nan")]
    for v in fmus.variables(name, "parameter"):
        if v.get("positive"):
            cases += [["set_parameter", fmus.scalar_names(name, v)[0], x] for x in (-1.0, 0.0)]
    if name == "Flex1SlaveController":
        cases += [["parameter_then_init", "k0", 1e6], ["parameter_then_init", "k0", 65.0]]
    return cases


_REPORTS: dict = {}


def bad_input(name: str, fmi: int, case: str, *args) -> dict:
    """The report of one case. All cases of an archive run in one subprocess (each on a fresh instance), so a
    crash anywhere shows as a non-zero exit of that subprocess."""
    if (name, fmi) not in _REPORTS:
        cases = bad_input_cases(name)
        result = subprocess.run([sys.executable, "-m", "tests.fmu.bad_input", str(fmus.archive(name, fmi)),
                                 json.dumps(cases)], cwd=ROOT, capture_output=True, text=True, timeout=600)
        lines = [json.loads(line) for line in result.stdout.splitlines() if line.startswith("{")]
        _REPORTS[(name, fmi)] = (result.returncode, result.stderr, {tuple(map(str, r["case"])): r for r in lines})
    returncode, stderr, reports = _REPORTS[(name, fmi)]
    assert returncode == 0, f"crashed (exit {returncode}): {stderr[-2000:]}"
    return reports[(case, *map(str, args))]


def assert_error_naming(report: dict, *words: str, status: int = 3):
    assert report["status"] == status, report
    text = " ".join(report["messages"])
    for word in words:
        assert word in text, (word, report["messages"])


@pytest.mark.parametrize("name,fmi", fmus.ARCHIVES, ids=fmus.ARCHIVE_IDS)
def test_do_step_before_initialization_is_an_error(name, fmi):
    assert_error_naming(bad_input(name, fmi, "step_before_init"), "DoStep", "Instantiated")


@pytest.mark.parametrize("name,fmi", fmus.ARCHIVES, ids=fmus.ARCHIVE_IDS)
def test_set_after_terminate_is_an_error(name, fmi):
    target = fmus.float_inputs(name)[0]
    assert_error_naming(bad_input(name, fmi, "set_after_terminate", target), target.split("[")[0], "Terminated")


@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
@pytest.mark.parametrize("name,fmi", fmus.ARCHIVES, ids=fmus.ARCHIVE_IDS)
def test_non_finite_input_is_rejected(name, fmi, value):
    target = fmus.float_inputs(name)[0]
    assert_error_naming(bad_input(name, fmi, "set_input", target, value), target, "finite")


POSITIVE = [(name, fmi, v["name"]) for name, fmi in fmus.ARCHIVES for v in fmus.variables(name, "parameter")
            if v.get("positive")]


@pytest.mark.parametrize("value", [-1.0, 0.0])
@pytest.mark.parametrize("name,fmi,param", POSITIVE, ids=[f"{n}-fmi{f}-{p}" for n, f, p in POSITIVE])
def test_non_positive_mass_stiffness_inertia_is_rejected(name, fmi, param, value):
    target = fmus.scalar_names(name, next(v for v in fmus.variables(name) if v["name"] == param))[0]
    assert_error_naming(bad_input(name, fmi, "set_parameter", target, value), target, "> 0")


@pytest.mark.parametrize("h", [0.0, -1e-3, "nan"])
@pytest.mark.parametrize("name,fmi", fmus.ARCHIVES, ids=fmus.ARCHIVE_IDS)
def test_non_positive_step_is_rejected(name, fmi, h):
    assert_error_naming(bad_input(name, fmi, "step_size", h), "communicationStepSize")


@pytest.mark.parametrize("fmi", [2, 3])
def test_non_hurwitz_gains_give_a_warning_not_a_refusal(fmi):
    report = bad_input("Flex1SlaveController", fmi, "parameter_then_init", "k0", 1e6)
    assert_error_naming(report, "lambda(s)", "not Hurwitz", "k0=1e+06", status=1)


@pytest.mark.parametrize("fmi", [2, 3])
def test_paper_gains_give_no_warning(fmi):
    report = bad_input("Flex1SlaveController", fmi, "parameter_then_init", "k0", 65.0)
    assert (report["status"], report["messages"]) == (0, [])


def drive(f: Fmu, steps: int, t0: float) -> list[list[float]]:
    """Every Float64 output element after each step, all read by one get call per step."""
    variables = [v for v in f.md.modelVariables if v.causality == "output" and v.type in ("Real", "Float64")]
    vrs = [v.valueReference for v in variables]
    count = sum(f._count(v) for v in variables)
    read = (lambda: f.slave.getReal(vrs)) if f.fmi == 2 else (lambda: f.slave.getFloat64(vrs, count))
    rows = []
    for k in range(steps):
        f.slave.doStep(currentCommunicationPoint=t0 + k * H, communicationStepSize=H)
        rows.append(list(read()))
    assert len(rows[-1]) == count
    return rows


def excite(f: Fmu, name: str) -> None:
    """Non-trivial inputs so that the state moves (fmus.open_loop_inputs)."""
    for key, value in fmus.open_loop_inputs(name).items():
        f.set(key, value)


@pytest.mark.parametrize("name,fmi", fmus.ARCHIVES, ids=fmus.ARCHIVE_IDS)
def test_fmu_state_restore_and_serialize_are_bit_identical(name, fmi):
    with tempfile.TemporaryDirectory() as tmp:
        f = Fmu(fmus.archive(name, fmi), "state", pathlib.Path(tmp))
        for key, value in fmus.open_loop_parameters(name).items():
            f.set(key, value)
        f.enter_init()
        f.slave.exitInitializationMode()
        excite(f, name)
        n = int(round(1.0 / H))
        drive(f, n, 0.0)                               # to t = 1 s
        state = f.slave.getFMUState()
        blob = f.slave.serializeFMUState(state)
        first = drive(f, n, 1.0)                       # to t = 2 s
        f.slave.setFMUState(state)
        second = drive(f, n, 1.0)
        restored = f.slave.deserializeFMUState(blob) if fmi == 3 else f.slave.deSerializeFMUstate(blob)
        f.slave.setFMUState(restored)
        third = drive(f, n, 1.0)
        assert np.array_equal(np.array(first), np.array(second))
        assert np.array_equal(np.array(first), np.array(third))
        assert not np.array_equal(np.array(first[0]), np.array(first[-1]))   # the state did move
        f.slave.freeFMUState(state)
        f.slave.freeFMUState(restored)
        f.free()


def test_deserializing_garbage_is_an_error_not_a_crash():
    code = ("import pathlib, tempfile, sys\n"
            "from fmpy.fmi1 import FMICallException\n"
            "from tests.fmu.loop import Fmu\n"
            "f = Fmu(pathlib.Path(sys.argv[1]), 'g', pathlib.Path(tempfile.mkdtemp()))\n"
            "try:\n    f.slave.deSerializeFMUstate(b'x' * 17)\nexcept FMICallException as e:\n    print(e.status)\n")
    result = subprocess.run([sys.executable, "-c", code, str(fmus.archive(fmus.NAMES[0], 2))], cwd=ROOT,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "3"
