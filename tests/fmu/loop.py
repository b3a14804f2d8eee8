"""A minimal co-simulation loop over fmpy's low-level classes, independent of the orchestrator, for FMU tests.

Gauss-Seidel at each communication point: plants' outputs -> controller inputs -> controller torque -> slave
plant input, then every FMU steps by h. Time is t0 + n*h."""
from __future__ import annotations

import atexit
import pathlib
import shutil
import tempfile

import numpy as np
import fmpy
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, \
    fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.fmi3 import FMU3Slave

ROOT = pathlib.Path(__file__).resolve().parents[2]
DIST = ROOT / "fmus" / "dist"


def fmu_path(name: str, fmi: int = 2) -> pathlib.Path:
    return DIST / f"fmi{fmi}" / f"{name}.fmu"


# One extraction and one parsed model description per archive and process: every Fmu of an archive loads the
# same unzipped folder (FMI lets one FMU's instances share it; our FMUs keep no mutable static data,
# tests/fmu/test_fmu_static_state.py). Each Fmu took ~25 ms of CPU to unzip ~70 members and parse the XML, for
# thousands of instances in the suite. Keyed on the archive's path, size and modification time; the folders go
# with the process. Callers that need their own folder pass `unzipdir`.
_UNZIPPED: dict[tuple, tuple[str, object]] = {}
_UNZIP_ROOT: list[pathlib.Path] = []


def _unzipped(path: pathlib.Path):
    stat = path.stat()
    key = (str(path.resolve()), stat.st_size, stat.st_mtime_ns)
    if key not in _UNZIPPED:
        if not _UNZIP_ROOT:
            _UNZIP_ROOT.append(pathlib.Path(tempfile.mkdtemp(prefix="fmus-unzipped-")))
            atexit.register(shutil.rmtree, _UNZIP_ROOT[0], True)
        folder = extract(str(path), unzipdir=str(_UNZIP_ROOT[0] / f"{len(_UNZIPPED)}-{path.stem}"))
        _UNZIPPED[key] = (folder, read_model_description(folder))
    return _UNZIPPED[key]


class Fmu:
    """One instantiated FMU with scalar access by name (FMI 3 arrays as name[i])."""

    def __init__(self, path: pathlib.Path, instance: str, unzip_root: pathlib.Path, unzipdir: str | None = None):
        """`unzip_root`: kept for the callers (the archive is unzipped once per process, see _unzipped)."""
        if unzipdir is None:
            unzipdir, self.md = _unzipped(pathlib.Path(path))
        else:
            self.md = read_model_description(str(path))
        self.fmi = 3 if self.md.fmiVersion.startswith("3") else 2
        cls = FMU3Slave if self.fmi == 3 else FMU2Slave
        self.messages: list[tuple[int, str]] = []   # (status, message) from the FMU's logger
        self.slave = cls(guid=self.md.guid, unzipDirectory=unzipdir,
                         modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=instance)
        if self.fmi == 2:
            def log2(env, name, status, category, message):
                self.messages.append((status, message.decode()))
            self._callbacks = fmi2CallbackFunctions()
            self._callbacks.logger = fmi2CallbackLoggerTYPE(log2)
            self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
            self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
            self.slave.instantiate(callbacks=self._callbacks)
        else:
            def log3(env, status, category, message):
                self.messages.append((status, message.decode()))
            self.slave.instantiate(logMessage=log3)
        self.vars = {v.name: v for v in self.md.modelVariables}
        self._arrays: dict[str, list] = {}

    def names(self, causality: str) -> list[str]:
        """Scalar names (q[1] style for both versions) of the variables with that causality."""
        out = []
        for v in self.md.modelVariables:
            if v.causality != causality:
                continue
            if self.fmi == 3 and v.dimensions:
                n = int(v.dimensions[0].start)
                out += [f"{v.name}[{i + 1}]" for i in range(n)]
            else:
                out.append(v.name)
        return out

    def _ref(self, name: str):
        if self.fmi == 2:
            return self.vars[name], 0
        base, _, idx = name.partition("[")
        return self.vars[base], (int(idx[:-1]) - 1 if idx else 0)

    def _count(self, v) -> int:
        return int(v.dimensions[0].start) if (self.fmi == 3 and v.dimensions) else 1

    def get(self, name: str) -> float:
        v, i = self._ref(name)
        n = self._count(v)
        if v.type in ("Real", "Float64"):
            return (self.slave.getReal([v.valueReference]) if self.fmi == 2
                    else self.slave.getFloat64([v.valueReference], n))[i]
        if v.type in ("Integer", "Int32"):
            return (self.slave.getInteger([v.valueReference]) if self.fmi == 2
                    else self.slave.getInt32([v.valueReference], n))[i]
        return self.slave.getBoolean([v.valueReference])[i]

    def _vector_refs(self, name: str, n: int):
        if self.fmi == 3:
            v = self.vars[name]
            assert self._count(v) == n, (name, n)
            return [v.valueReference], v
        elements = [self.vars[f"{name}[{j}]"] for j in range(1, n + 1)]
        return [v.valueReference for v in elements], elements[0]

    def get_vector(self, name: str, n: int) -> list[float]:
        """name[1] ... name[n] (Float64) by one get call: the values get() reads one by one."""
        vrs, v = self._vector_refs(name, n)
        assert v.type in ("Real", "Float64"), name
        return list(self.slave.getReal(vrs) if self.fmi == 2 else self.slave.getFloat64(vrs, n))

    def set_vector(self, name: str, values) -> None:
        """name[1] ... name[n] (Float64) by one set call: the state set() leaves after setting each element."""
        vrs, v = self._vector_refs(name, len(values))
        assert v.type in ("Real", "Float64"), name
        values = [float(x) for x in values]
        if self.fmi == 3:
            self._arrays[name] = list(values)
            self.slave.setFloat64(vrs, values)
        else:
            self.slave.setReal(vrs, values)

    def set(self, name: str, value) -> None:
        v, i = self._ref(name)
        if self.fmi == 3 and v.dimensions:   # arrays are set whole: keep the other elements' values
            if v.name not in self._arrays:
                cast = float if v.type == "Float64" else int
                self._arrays[v.name] = [cast(x) for x in str(v.start).split()]
            values = self._arrays[v.name]
            values[i] = value
        else:
            values = [value]
        if v.type in ("Real", "Float64"):
            (self.slave.setReal if self.fmi == 2 else self.slave.setFloat64)([v.valueReference], values)
        elif v.type in ("Integer", "Int32"):
            (self.slave.setInteger if self.fmi == 2 else self.slave.setInt32)([v.valueReference], [int(x) for x in values])
        else:
            self.slave.setBoolean([v.valueReference], [bool(x) for x in values])

    def enter_init(self, t0: float = 0.0):
        if self.fmi == 2:
            self.slave.setupExperiment(startTime=t0)
            self.slave.enterInitializationMode()
        else:
            self.slave.enterInitializationMode(startTime=t0)

    def free(self):
        self.slave.terminate()
        self.slave.freeInstance()


def run_flex1(stop: float = 30.0, h: float = 5e-4, fmi: int = 2, params: dict | None = None,
              record_every: int = 20) -> dict[str, np.ndarray]:
    """Runs master, slave plant and slave controller; returns recorded signals sampled every record_every steps."""
    params = params or {}
    tmp = pathlib.Path(tempfile.mkdtemp(prefix="flex1loop"))
    try:
        master = Fmu(fmu_path("Flex1MasterRobot", fmi), "master", tmp)
        slave = Fmu(fmu_path("Flex1SlavePlant", fmi), "slave", tmp)
        ctrl = Fmu(fmu_path("Flex1SlaveController", fmi), "controller", tmp)
        fmus = {"master": master, "slave": slave, "controller": ctrl}
        for key, value in params.items():
            inst, var = key.split(".", 1)
            fmus[inst].set(var, value)
        for f in fmus.values():
            f.enter_init()
        ctrl.set("q_m[1]", master.get("q[1]"))
        ctrl.set("q_s[1]", slave.get("q[1]"))
        slave.set("tau[1]", ctrl.get("tau[1]"))
        for f in fmus.values():
            f.slave.exitInitializationMode()
        n = int(round(stop / h))
        rec = {k: [] for k in ("time", "q_m", "q_s", "theta_s", "e", "tau", "q_hat", "theta_hat", "e_hat")}
        for k in range(n + 1):
            t = k * h
            q_m, q_s = master.get("q[1]"), slave.get("q[1]")
            ctrl.set("q_m[1]", q_m)
            ctrl.set("q_s[1]", q_s)
            tau = ctrl.get("tau[1]")
            slave.set("tau[1]", tau)
            if k % record_every == 0:
                for key, value in (("time", t), ("q_m", q_m), ("q_s", q_s), ("theta_s", slave.get("theta[1]")),
                                   ("e", ctrl.get("e[1]")), ("tau", tau), ("q_hat", ctrl.get("q_hat[1]")),
                                   ("theta_hat", ctrl.get("theta_hat[1]")), ("e_hat", ctrl.get("e_hat[1]"))):
                    rec[key].append(value)
            if k == n:
                break
            for f in fmus.values():
                f.slave.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        for f in fmus.values():
            f.free()
        return {k: np.asarray(v) for k, v in rec.items()}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
