"""Small fake slaves (pure Python) with the FmuSlave interface, for testing the layers above it."""
from __future__ import annotations

import ctypes
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from orchestrator.errors import FmuCallError
from orchestrator.fmu import BOOL, INT, REAL, FmuDescription, IoBlock, Variable

_CTYPES = {REAL: ctypes.c_double, INT: ctypes.c_int32, BOOL: ctypes.c_int}


def make_description(name: str, inputs=None, outputs=None, parameters=None, feedthrough=None,
                     kinds=None, units=None, default_step=None) -> FmuDescription:
    """inputs/parameters: {name: start or None}; outputs: [names]; feedthrough: {output: [inputs]}."""
    inputs, outputs, parameters = inputs or {}, outputs or [], parameters or {}
    kinds, units, feedthrough = kinds or {}, units or {}, feedthrough or {}
    variables = {}
    vr = 0
    for causality, names in (("input", inputs), ("output", {n: None for n in outputs}),
                             ("parameter", parameters)):
        for var_name, start in names.items():
            kind = kinds.get(var_name, REAL)
            variability = "continuous" if kind == REAL and causality != "parameter" else "fixed" \
                if causality == "parameter" else "discrete"
            variables[var_name] = Variable(var_name, kind, causality, variability, vr, unit=units.get(var_name),
                                           start=start)
            vr += 1
    flow = {o: frozenset(feedthrough.get(o, ())) for o in outputs}
    return FmuDescription(Path(f"{name}.fmu"), name, 2, f"{{fake-{name}}}", variables, flow, default_step,
                          name, "2.0")


@dataclass
class Model:
    """outputs(values, t) updates feedthrough outputs; step(values, t, h) advances the state."""
    outputs: Callable[[dict, float], None]
    step: Callable[[dict, float, float], None]


class FakeSlave:
    def __init__(self, description: FmuDescription, instance_name: str, model: Model,
                 fail_at_time: float | None = None):
        self.description, self.instance_name, self.model = description, instance_name, model
        self.values = {n: (v.start if v.start is not None else 0) for n, v in description.variables.items()}
        self.fail_at_time = fail_at_time
        self.time = 0.0
        self.log: list[str] = []
        self.closed = False
        self.step_calls: list[tuple[float, float]] = []

    def instantiate(self):
        self.log.append("instantiate")

    def setup(self, start, stop):
        self.time = start

    def set_values(self, values):
        self.values.update(values)

    def enter_initialization(self):
        self.log.append("enter")

    def exit_initialization(self):
        self.log.append("exit")
        self.model.outputs(self.values, self.time)

    def io_block(self, names, for_input):
        kind = self.description.variables[names[0]].kind
        array = (_CTYPES[kind] * len(names))(*[self.values[n] for n in names])

        def transfer():
            if for_input:
                for i, n in enumerate(names):
                    self.values[n] = array[i]
            self.model.outputs(self.values, self.time)
            if not for_input:
                for i, n in enumerate(names):
                    array[i] = self.values[n]
            return 0
        return IoBlock(tuple(names), kind, array, tuple(range(len(names))), transfer,
                       "fakeSet" if for_input else "fakeGet")

    def stepper(self):
        def step(t, h):
            self.step_calls.append((t, h))
            if self.fail_at_time is not None and t >= self.fail_at_time - 1e-12:
                self.log.append("failed")
                return 3
            self.model.step(self.values, t, h)
            self.time = t + h
            self.model.outputs(self.values, self.time)
            return 0
        return step

    step_function = "fakeDoStep"

    def error(self, function, status, time=None, step=None):
        return FmuCallError(self.instance_name, function, status, "fake failure", time, step)

    def get(self, name):
        return self.values[name]

    def terminate(self):
        self.log.append("terminate")

    def close(self):
        self.closed = True


# ---- two concrete fakes: an integrator plant and a proportional controller

def integrator_description(name="plant"):
    return make_description(name, inputs={"u": 0.0}, outputs=["y"], parameters={"x0": 1.0},
                            units={"u": "m/s", "y": "m"})


def integrator_model() -> Model:
    """x' = u, y = x, x(0) = x0; exact under a zero-order-held u."""
    def outputs(v, t):
        v.setdefault("x", v["x0"])
        v["y"] = v["x"]

    def step(v, t, h):
        v.setdefault("x", v["x0"])
        v["x"] = v["x"] + h * v["u"]
    return Model(outputs, step)


def gain_description(name="controller"):
    return make_description(name, inputs={"u": 0.0}, outputs=["y"], parameters={"k": 2.0},
                            feedthrough={"y": ["u"]}, units={"u": "m", "y": "m/s"})


def gain_model() -> Model:
    """y = -k u (direct feedthrough, no state)."""
    def outputs(v, t):
        v["y"] = -v["k"] * v["u"]
    return Model(outputs, lambda v, t, h: None)
