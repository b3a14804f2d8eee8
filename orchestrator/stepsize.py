"""The largest stable communication step of a slave loop, measured on the FMUs themselves.

The slave loop (slave plant + slave controller, the master held at rest at the plant's start q0) is a sampled
system x_{k+1} = F(x_k) over one communication step h: the controller reads q_m and q_s(t_k) (direct feedthrough to
tau), the plant steps with tau held, the controller's observers step with the measurements held (as in
orchestrator.tuning.rigid_sampled_map). Its state is every Float64 output of the two FMUs that has a start
parameter of the same name (q <- q0, theta <- theta0, e_hat <- e_hat0, w1 <- w1_0, ...), so each column of the
Jacobian of F comes from one pair of fresh instances started at the perturbed state and stepped once: no model
equation is restated here. The linearization point is the plant's start (at rest; the tables' theta0 holds the
links against gravity) with the controller's observers on it (q_hat = q, theta_hat = theta, estimated errors and
velocities 0): an equilibrium of the loop when the controller's model is the plant's (drift reported).
The spectral radius of that Jacobian against h gives the stable range at rest. For the rigid family it is an
independent check of tune's linear model (tests/platforms/test_stable_step.py: Arm2 3.411 ms against tune's 3.42,
Panda 1.544 ms against the design's 1.58, documented 1.5 rounded down). For the flexible family it is not the limit in
operation: Flex2 gives 89 ms at rest while its loop with the master moving diverges at 30 ms, so the flexible
controllers' limits are measured on their loops."""
from __future__ import annotations

import dataclasses
import pathlib
import tempfile
from typing import Callable

import numpy as np

from .errors import StepSizeError

# fmpy is imported in the functions that drive an FMU (start-up time of the modules importing this one)


@dataclasses.dataclass(frozen=True)
class _State:
    output: object        # fmpy ScalarVariable (FMI 2)
    start: object         # its start parameter


class _Instance:
    def __init__(self, path: pathlib.Path, unzip: pathlib.Path, name: str):
        import fmpy
        from fmpy.fmi2 import FMU2Slave
        self.md = fmpy.read_model_description(str(path))
        if not self.md.fmiVersion.startswith("2"):
            raise StepSizeError(f"{path}: an FMI 2 archive is needed")
        directory = fmpy.extract(str(path), unzipdir=str(unzip / name))
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=directory,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(callbacks=_quiet_callbacks())
        self.by_name = {v.name: v for v in self.md.modelVariables}
        params = {v.name for v in self.md.modelVariables if v.causality == "parameter" and v.type == "Real"}
        self.states = []
        for v in self.md.modelVariables:
            if v.causality != "output" or v.type != "Real":
                continue
            base, _, index = v.name.partition("[")
            for start in (f"{base}0", f"{base}_0"):
                key = start + (f"[{index}" if index else "")
                if key in params:
                    self.states.append(_State(v, self.by_name[key]))
                    break

    def start_values(self) -> np.ndarray:
        return np.array([float(s.start.start) for s in self.states])

    def vr(self, name: str) -> int:
        return self.by_name[name].valueReference


# controller observer state -> the plant state it estimates (the others, estimated errors, start at 0)
OBSERVED = {"q_hat": "q", "qd_hat": "qd", "theta_hat": "theta", "thetad_hat": "thetad", "qs_hat": "q",
            "qsd_hat": "qd"}
_CALLBACKS = []


def _quiet_callbacks():
    """FMI 2 callbacks without a logger output (the FMUs warn at every step above their documented range)."""
    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2CallbackAllocateMemoryTYPE, \
        fmi2CallbackFreeMemoryTYPE
    from fmpy import calloc, free
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(lambda *args: None)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    _CALLBACKS.append(callbacks)   # kept alive as long as the process (ctypes callbacks)
    return callbacks


class SlaveLoop:
    """A slave plant and a slave controller (FMI 2 archives) wired as in the shipped scenarios."""

    def __init__(self, plant: pathlib.Path, controller: pathlib.Path, parameters: dict[str, float] | None = None):
        self._tmp = tempfile.TemporaryDirectory()
        unzip = pathlib.Path(self._tmp.name)
        self.plant = _Instance(pathlib.Path(plant), unzip, "plant")
        self.controller = _Instance(pathlib.Path(controller), unzip, "controller")
        self.parameters = dict(parameters or {})   # controller parameters (e.g. other gains)
        n = sum(1 for v in self.controller.md.modelVariables if v.name.startswith("q_s["))
        if n == 0 or not self.plant.states or not self.controller.states:
            for inst in (self.plant, self.controller):
                inst.fmu.freeInstance()
            self._tmp.cleanup()
            raise StepSizeError(f"{plant}, {controller}: not a slave plant and its controller (q_s, tau, states)")
        self.n = n
        plant_x0 = self.plant.start_values()
        index = {s.output.name: i for i, s in enumerate(self.plant.states)}
        controller_x0 = []
        for s in self.controller.states:
            base, _, element = s.output.name.partition("[")
            source = OBSERVED.get(base)
            controller_x0.append(plant_x0[index[f"{source}[{element}"]] if source else 0.0)
        self.x0 = np.concatenate([plant_x0, controller_x0])
        self.q_m = [float(self.plant.by_name[f"q0[{j}]"].start) for j in range(1, n + 1)]   # the master at rest

    def drift(self, h: float) -> float:
        """max |F(x0) - x0|: 0 at an equilibrium."""
        return float(np.max(np.abs(self.step(self.x0, h) - self.x0)))

    def close(self) -> None:
        from fmpy.fmi1 import FMICallException
        for inst in (self.plant, self.controller):
            try:
                inst.fmu.terminate()
            except FMICallException:
                pass          # never stepped (terminate is then not allowed): only free
            inst.fmu.freeInstance()
        self._tmp.cleanup()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def step(self, x: np.ndarray, h: float) -> np.ndarray:
        """F(x): one communication step of h from the loop state x (plant states, then controller states)."""
        p, c = self.plant, self.controller
        split = len(p.states)
        for inst, values, extra in ((p, x[:split], {}), (c, x[split:], self.parameters)):
            inst.fmu.reset()
            inst.fmu.setupExperiment(startTime=0.0)
            inst.fmu.setReal([s.start.valueReference for s in inst.states], list(values))
            if extra:
                inst.fmu.setReal([inst.vr(k) for k in extra], list(extra.values()))
            inst.fmu.enterInitializationMode()
        n = self.n
        q_s = p.fmu.getReal([p.vr(f"q[{j}]") for j in range(1, n + 1)])
        c.fmu.setReal([c.vr(f"q_m[{j}]") for j in range(1, n + 1)] + [c.vr(f"q_s[{j}]") for j in range(1, n + 1)],
                      list(self.q_m) + list(q_s))
        tau = c.fmu.getReal([c.vr(f"tau[{j}]") for j in range(1, n + 1)])
        p.fmu.setReal([p.vr(f"tau[{j}]") for j in range(1, n + 1)], tau)
        for inst in (p, c):
            inst.fmu.exitInitializationMode()
            inst.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=h)
        return np.concatenate([p.fmu.getReal([s.output.valueReference for s in p.states]),
                               c.fmu.getReal([s.output.valueReference for s in c.states])])

    def jacobian(self, h: float) -> np.ndarray:
        """dF/dx at the start state, central differences of 1e-6 max(1, |x_j|). Not forward differences: the
        flexible loops' Jacobians are far from normal (PandaFlex: ||J^4000|| ~ 1e6 at 0.5 ms), so the O(eps)
        error of a forward difference moves their eigenvalues: it gave PandaFlex a spurious radius of 1.0079
        (growth 15.7 1/s at every h) where the central one gives exp(h * -0.262), the slowest root of lambda(s)."""
        columns = []
        for j in range(len(self.x0)):
            eps = 1e-6 * max(1.0, abs(self.x0[j]))
            up, down = self.x0.copy(), self.x0.copy()
            up[j] += eps
            down[j] -= eps
            columns.append((self.step(up, h) - self.step(down, h)) / (2.0 * eps))
        return np.array(columns).T

    def spectral_radius(self, h: float) -> float:
        return float(np.max(np.abs(np.linalg.eigvals(self.jacobian(h)))))


def largest_stable_step(radius: Callable[[float], float], h_min: float = 5e-4, h_max: float = 0.1,
                        growth: float = 1.25, tolerance: float = 1e-5) -> float:
    """The first h above h_min at which radius(h) reaches 1 (scanned by factors of `growth`, then bisected to
    `tolerance` seconds); radius(h_min) must be < 1. h_max when the loop is stable on the whole scan."""
    if not radius(h_min) < 1.0:
        raise StepSizeError(f"the sampled loop is not stable at h = {h_min:g} s")
    low = h_min
    while low < h_max:
        high = min(low * growth, h_max)
        if radius(high) >= 1.0:
            while high - low > tolerance:
                mid = 0.5 * (low + high)
                low, high = (mid, high) if radius(mid) < 1.0 else (low, mid)
            return low
        low = high
    return h_max

