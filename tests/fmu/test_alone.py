"""Every archive runs alone, as an importer first tries it: fmpy.simulate_fmu with the modelDescription's default
experiment and default inputs (zero torques for masters and plants; still measurements for controllers).

fmpy steps a default experiment at its stepSize doubled until at most 1000 steps: the controllers' default
experiment (2 s) gives 2 ms steps, inside every controller's stable step. Checked at every output point (= every
communication point): no error, every Float64 output finite and below 1e7 in magnitude (a plant under gravity
falls and swings, bounded by its initial energy; |q'| of the Cft4 plant stays below 10 rad/s), and for every
slave controller:
- |tau[j]| <= tau_max[j] (fmus/shared/torque_guard.h);
- the monitor's rule recomputed from the outputs (the measurements stand still alone): the time joint j spent at
  its limit between consecutive points where it was at the limit at both ends; where it reaches stuck_timeout,
  safe_mode is true at the end and the log has the warning naming the joint and the signal."""
from __future__ import annotations

import numpy as np
import pytest

import fmpy
from fmpy import read_model_description

from tests.fmpy_logger import collected_messages
from tests.fmu import fmus

# every hand-written FMU and every generated robot of `make robots` (UR5, PandaFlex, PandaCart too)
NAMES = sorted(set(fmus.NAMES) | fmus.GENERATED_NAMES)
KINDS = [(name, kind) for name in NAMES for kind in ("fmi2", "fmi3", "fmi3-scalar")]


def _path(name: str, kind: str):
    return fmus.ROOT / "fmus" / "dist" / kind / f"{name}.fmu"


def _start(md, name: str) -> list[float]:
    """The start values of a (vector) parameter, FMI 2 / scalar FMI 3 elements or an FMI 3 array."""
    values = []
    for v in md.modelVariables:
        if v.name == name:
            values += [float(x) for x in str(v.start).split()]
        elif v.name.startswith(name + "["):
            values.append(float(v.start))
    return values


def _series(result, name: str, n: int) -> np.ndarray:
    names = result.dtype.names
    if f"{name}[1]" in names:
        return np.column_stack([result[f"{name}[{j + 1}]"] for j in range(n)]).astype(float)
    return np.asarray(result[name], dtype=float).reshape(len(result), -1)


@pytest.mark.parametrize("name,kind", KINDS, ids=[f"{n}-{k}" for n, k in KINDS])
def test_runs_alone_for_its_default_experiment(name, kind):
    path = _path(name, kind)
    if kind == "fmi3-scalar" and not path.exists():
        pytest.skip(f"{path} not built (`make fmus-scalar`)")
    assert path.exists(), f"{path} missing: run `make fmus`"
    md = read_model_description(str(path))
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    with collected_messages() as (logger, messages):
        result = fmpy.simulate_fmu(str(path), logger=logger, output=outputs)
    assert result["time"][-1] == pytest.approx(float(md.defaultExperiment.stopTime))
    floats = [v.name for v in md.modelVariables if v.causality == "output" and v.type in ("Real", "Float64")]
    for column in result.dtype.names:
        if column == "time" or column.split("[")[0] not in floats:
            continue
        x = np.asarray(result[column], dtype=float)
        assert np.all(np.isfinite(x)), column
        assert np.abs(x).max() < 1e7, (column, np.abs(x).max())
    if not name.endswith("SlaveController"):   # their default torque inputs are zero
        torques = [v for v in md.modelVariables if v.causality == "input" and v.name.split("[")[0] in ("tau", "tau_ext")]
        assert torques and all(float(x) == 0.0 for v in torques for x in str(v.start).split())
        return
    tau_max = np.array(_start(md, "tau_max"))
    n = len(tau_max)
    tau = _series(result, "tau", n)
    stuck_timeout = _start(md, "stuck_timeout")[0]
    assert tau.shape[1] == n and np.all(tau_max > 0) and stuck_timeout > 0
    assert np.all(np.abs(tau) <= tau_max), np.abs(tau).max(axis=0)
    at_limit = np.abs(tau) == tau_max
    dt = np.diff(result["time"])[:, None]
    time_at_limit = (dt * (at_limit[1:] & at_limit[:-1])).sum(axis=0)
    stuck = time_at_limit >= stuck_timeout - 1e-9
    safe = np.asarray(result["safe_mode"], dtype=bool)
    text = "\n".join(messages)
    if stuck.any():
        assert safe[-1], time_at_limit
        assert "measurement stuck, entering safe mode" in text, text[-2000:]
        assert any(f"joint {j + 1} at its torque limit" in text for j in np.flatnonzero(stuck)), text[-2000:]
    else:
        assert not safe.any()
