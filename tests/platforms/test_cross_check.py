"""`make cross-check` (fmus/crosscheck.py): the FMI Cross-Check layout
fmus/<2.0|3.0>/cs/<platform>/robosync/<version>/<Model>/ with <Model>.fmu, _ref.csv, _ref.opt, ReadMe.txt (and
_in.csv for the controllers), for the hand-written and the generated FMUs (`make robots`), and the references
reproduce:
  - master robots and slave plants alone: fmpy.simulate_fmu (another driver than the orchestrator that wrote
    them) at the _ref.opt step gives _ref.csv;
  - slave controllers: driven alone from _in.csv (inputs at t set, outputs at t read, then doStep: the
    cross-check rule for direct feedthrough) give _ref.csv.
Written here with a 0.5 s stop time. Tolerance 0: the CSV holds every double exactly (repr) and the FMU is
deterministic."""
from __future__ import annotations

import csv
import importlib.util
import pathlib
import sys

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from ..fmu.fmus import GENERATED, HANDWRITTEN, ROOT

NAMES = sorted(HANDWRITTEN + [p.parent.name for p in GENERATED])   # crosscheck.py writes every generated robot too

PLATFORMS = {"2.0": {"linux64", "win64", "aarch64-linux"},
             "3.0": {"x86_64-linux", "x86_64-windows", "aarch64-linux"}}
HOST = {"2.0": "linux64", "3.0": "x86_64-linux"}


def _crosscheck():
    spec = importlib.util.spec_from_file_location("crosscheck", ROOT / "fmus" / "crosscheck.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("crosscheck", module)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def layout(tmp_path_factory):
    out = tmp_path_factory.mktemp("crosscheck")
    module = _crosscheck()
    module.write_layout(out, 0.5)
    return out / "fmus", module.version()


def read_csv(path: pathlib.Path) -> tuple[list[str], np.ndarray]:
    with path.open() as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], dtype=float)


def read_opt(path: pathlib.Path) -> dict[str, float]:
    return {k.strip(): float(v) for k, v in (line.split(",") for line in path.read_text().splitlines() if line)}


def test_layout(layout):
    root, version = layout
    assert {p.name for p in root.iterdir()} == {"2.0", "3.0"}
    for fmi, platforms in PLATFORMS.items():
        assert {p.name for p in (root / fmi / "cs").iterdir()} == platforms
        for platform in platforms:
            models = root / fmi / "cs" / platform / "robosync" / version
            assert sorted(p.name for p in models.iterdir()) == NAMES
            for name in NAMES:
                files = {p.name for p in (models / name).iterdir()}
                expected = {f"{name}.fmu", f"{name}_ref.csv", f"{name}_ref.opt", "ReadMe.txt"}
                if name.endswith("SlaveController"):
                    expected.add(f"{name}_in.csv")
                assert files == expected, (fmi, platform, name)
                opt = read_opt(models / name / f"{name}_ref.opt")
                assert opt["StartTime"] == 0.0 and opt["StopTime"] == 0.5 and opt["StepSize"] == 5e-4
                assert name in (models / name / "ReadMe.txt").read_text()


def _alone_with_fmpy(fmu: pathlib.Path, opt: dict, names: list[str]) -> np.ndarray:
    result = fmpy.simulate_fmu(str(fmu), stop_time=opt["StopTime"], output_interval=opt["StepSize"])
    columns = []
    for name in names:
        if name in result.dtype.names:          # FMI 2: scalar names
            columns.append(np.asarray(result[name], dtype=float))
            continue
        base, _, index = name.partition("[")   # FMI 3: arrays
        columns.append(np.asarray(result[base], dtype=float).reshape(len(result), -1)[:, int(index[:-1]) - 1])
    return np.column_stack([result["time"], *columns])


def _driven(fmu: pathlib.Path, opt: dict, names: list[str], inputs: tuple[list[str], np.ndarray],
            tmp_path: pathlib.Path) -> np.ndarray:
    """The controller alone: at each communication point set the inputs of that row, read the outputs, step."""
    md = read_model_description(str(fmu))
    fmi3 = md.fmiVersion.startswith("3")
    unzip = fmpy.extract(str(fmu), unzipdir=str(tmp_path / fmu.stem))
    cls = FMU3Slave if fmi3 else FMU2Slave
    slave = cls(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName="controller")
    by_name = {v.name: v for v in md.modelVariables}

    def address(name):          # (value reference, element) of a scalar name q[1] in either version
        if fmi3:
            base, _, index = name.partition("[")
            return by_name[base].valueReference, (int(index[:-1]) - 1 if index else 0), by_name[base]
        return by_name[name].valueReference, 0, by_name[name]

    def get(name):
        vr, k, v = address(name)
        n = int(v.dimensions[0].start) if fmi3 and v.dimensions else 1
        return (slave.getFloat64([vr], n) if fmi3 else slave.getReal([vr]))[k]

    def set_row(row):
        columns, _ = inputs
        grouped: dict[int, list] = {}
        for name, x in zip(columns[1:], row[1:]):
            vr, k, v = address(name)
            grouped.setdefault(vr, {})[k] = float(x)
        for vr, values in grouped.items():
            ordered = [values[k] for k in sorted(values)]
            slave.setFloat64([vr], ordered) if fmi3 else slave.setReal([vr], ordered)

    h, rows_in = opt["StepSize"], inputs[1]
    slave.instantiate()
    if fmi3:
        slave.enterInitializationMode(startTime=0.0)
    else:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
    set_row(rows_in[0])
    slave.exitInitializationMode()
    out = []
    for n, row in enumerate(rows_in):
        set_row(row)
        out.append([n * h, *(get(name) for name in names)])
        if n + 1 < len(rows_in):
            slave.doStep(currentCommunicationPoint=n * h, communicationStepSize=h)
    slave.terminate()
    slave.freeInstance()
    return np.array(out)


@pytest.mark.parametrize("fmi", ["2.0", "3.0"])
@pytest.mark.parametrize("name", NAMES)
def test_references_reproduce(layout, name, fmi, tmp_path):
    root, version = layout
    folder = root / fmi / "cs" / HOST[fmi] / "robosync" / version / name
    fmu = folder / f"{name}.fmu"
    opt = read_opt(folder / f"{name}_ref.opt")
    columns, reference = read_csv(folder / f"{name}_ref.csv")
    assert columns[0] == "time" and len(reference) == 1001
    if name.endswith("SlaveController"):
        got = _driven(fmu, opt, columns[1:], read_csv(folder / f"{name}_in.csv"), tmp_path)
    else:
        got = _alone_with_fmpy(fmu, opt, columns[1:])
    assert got.shape == reference.shape
    np.testing.assert_allclose(got[:, 0], reference[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(got[:, 1:], reference[:, 1:])
