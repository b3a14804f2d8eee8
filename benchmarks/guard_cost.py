"""Cost per communication step of the slave controllers' torque limit and stuck-measurement monitor
(fmus/shared/torque_guard.h): doStep of each controller FMU (fmus/dist/fmi2) with the defaults vs. with the limit
and monitor off (tau_max = 0, stuck_timeout = 0), the same moving measurements (no saturation), alternating runs.

    .venv/bin/python benchmarks/guard_cost.py      # prints one JSON line per controller; not a test
"""
import json
import math
import pathlib
import statistics
import sys
import tempfile
import time

import fmpy
from fmpy.fmi2 import FMU2Slave

ROOT = pathlib.Path(__file__).resolve().parents[1]
H = 5e-4
STEPS = 20000
RUNS = 5


def per_step(path: pathlib.Path, unzip: str, n: int, off: bool) -> float:
    md = fmpy.read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="bench")
    fmu.instantiate()
    if off:
        fmu.setReal([vr["stuck_timeout"]] + [vr[f"tau_max[{j + 1}]"] for j in range(n)], [0.0] * (n + 1))
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    refs = [vr[f"q_m[{j + 1}]"] for j in range(n)] + [vr[f"q_s[{j + 1}]"] for j in range(n)]
    start = time.perf_counter()
    for k in range(STEPS):
        t = k * H
        x = 0.01 * math.sin(t)
        fmu.setReal(refs, [x] * (2 * n))
        fmu.doStep(currentCommunicationPoint=t, communicationStepSize=H)
    elapsed = time.perf_counter() - start
    fmu.terminate()
    fmu.freeInstance()
    return elapsed / STEPS


def main() -> int:
    for name, n in (("Arm2SlaveController", 2), ("Cft4SlaveController", 4), ("Flex1SlaveController", 1),
                    ("Flex2SlaveController", 2), ("Cft4FlexSlaveController", 4)):
        path = ROOT / "fmus" / "dist" / "fmi2" / f"{name}.fmu"
        with tempfile.TemporaryDirectory() as tmp:
            unzip = fmpy.extract(str(path), unzipdir=tmp)
            on, off = [], []
            for _ in range(RUNS):
                on.append(per_step(path, unzip, n, False))
                off.append(per_step(path, unzip, n, True))
        print(json.dumps({"fmu": name, "us_per_step_on": round(statistics.median(on) * 1e6, 3),
                          "us_per_step_off": round(statistics.median(off) * 1e6, 3),
                          "monitor_us_per_step": round((statistics.median(on) - statistics.median(off)) * 1e6, 3)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
