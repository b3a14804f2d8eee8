"""Any communication step, as declared (issue 21 item 4): every master and plant declares
canHandleVariableCommunicationStepSize = true, so it must take any h > 0.

Every FMU with an internal rate (masters: servo_period, plants and the Flex1 master: max_step, P = 0.5 ms;
hand-written FMI 2 and FMI 3 archives, and the generated robots of `make robots` when built) runs alone with its
default inputs for STOP seconds, stepped by a small loop over fmpy's FMU2Slave / FMU3Slave:

- h = 0.5 ms with currentCommunicationPoint accumulated as t += h and a last step min(h, stop - t), as OMSimulator
  3.0 does (its accumulated t falls short of the stop time and its last step is a few 1e-14 s; the old masters
  refused it): no error and, at every point, within 1e-9 of the run on the exact grid t = n h (measured: 0, the
  FMUs' own time is t0 + n h and the servo's ticks are counted as integers, whatever the importer's drift).
- h = 0.3, 0.7 and 1.234 ms, no whole multiple of P: no error, finite outputs. The servo samples at the same ticks
  t0 + k P for every h, so these runs differ from the 0.5 ms run only in how the integration between ticks is cut
  (a held head up to the next tick, whole periods, a tail; max_step: ceil(h / P) equal steps), each internal step
  no longer than P. The reference is the 0.5 ms run; its own integration error is measured against the same run
  with n_substeps = 8 (RK4 error 8^4 times smaller): E = max |x_ref - x_fine| per output. Every internal step of
  the other runs is at most P, so their truncation error is of E's size or below, and the difference of two runs
  would be at most 2 E; where E is rounding noise rather than truncation (a feedback-linearized elastic chain: E of
  PandaFlexMasterRobot is 6e-10) two runs differ by a few times the noise. The bound asserted at the common points
  is, per output, max |x_h - x_ref| <= 4 E + 1e-12 max(1, |x|); measured max |x_h - x_ref| / E: 3.4 on
  PandaFlexMasterRobot at 0.3 ms, 1.4 on Cft4MasterRobot at 0.3 ms, below 1 on every other FMU and step.
  Encoder quantization is switched off for this comparison (encoder_resolution = 0): a difference of 1e-12 in the
  true position can flip a count, and the PID turns the count into a torque step, which is not an integration
  error. Measured (hand-written, FMI 2, max over outputs of max |x_h - x_ref| / max(1, |x|), h = 0.3 / 0.7 / 1.234
  ms): masters Arm2 3e-12 / 2e-13 / 6e-14, Flex1 7e-13 / 4e-13 / 3e-13, Flex2 1e-12 / 9e-13 / 2e-12, Cft4Flex
  4e-11 / 5e-11 / 1e-11, Cft4 7e-5 / 2e-7 / 9e-9 (its reference's own RK4 error is 6e-4, in the torque transient of
  the first steps under its high gains); plants up to 6e-7 (Flex2SlavePlant, reference error 6e-7); the generated
  robots up to 2e-6 (Panda), 2e-3 (PandaFlexSlavePlant, reference error 2e-3). FMI 3 gives the same figures.
- A rigid master's torque output between ticks is the torque of its last tick (zero-order hold on its own clock).
- The servo's phase is part of the FMU state: a state saved between ticks and restored replays the same outputs."""
from __future__ import annotations

import math
import pathlib

import numpy as np
import pytest

from .fmus import GENERATED_NAMES, NAMES, ROOT, archive
from .loop import Fmu

RATED = sorted(name for name in set(NAMES) | GENERATED_NAMES if name.endswith(("MasterRobot", "SlavePlant")))
CASES = [(name, fmi) for name in RATED for fmi in (2, 3) if archive(name, fmi).exists()]
IDS = [f"{name}-fmi{fmi}" for name, fmi in CASES]
P = 5e-4
STOP = 1.25          # two common points of the 1.234 ms run with the 0.5 ms grid (0.617 s apart) besides t = 0
ODD_STEPS = (3e-4, 7e-4, 1.234e-3)
FINE_SUBSTEPS = 8
ROUNDING = 1e-12
ERROR_FACTOR = 4     # times the reference's measured integration error E (module docstring)


def _parameters_of(path: pathlib.Path) -> set[str]:
    from fmpy import read_model_description
    """Parameter names without the FMI 2 element index (q0[1] -> q0)."""
    return {v.name.partition("[")[0] for v in read_model_description(str(path)).modelVariables
            if v.causality == "parameter"}


class Run:
    """One FMU alone, stepped as an importer would; the Float64 outputs recorded after every step."""

    def __init__(self, name: str, fmi: int, tmp: pathlib.Path, label: str, parameters: dict | None = None):
        self.f = Fmu(archive(name, fmi), label, tmp)
        md = self.f.md
        outputs = [v for v in md.modelVariables if v.causality == "output" and v.type in ("Real", "Float64")]
        self.vrs = [v.valueReference for v in outputs]
        self.count = sum(int(v.dimensions[0].start) if (self.f.fmi == 3 and v.dimensions) else 1 for v in outputs)
        self.names = [s for v in outputs for s in ([f"{v.name}[{i + 1}]" for i in range(int(v.dimensions[0].start))]
                                                    if self.f.fmi == 3 and v.dimensions else [v.name])]
        for key, value in (parameters or {}).items():
            self.f.set(key, value)
        self.f.enter_init(0.0)
        self.f.slave.exitInitializationMode()

    def outputs(self) -> list[float]:
        s = self.f.slave
        return list(s.getReal(self.vrs) if self.f.fmi == 2 else s.getFloat64(self.vrs, self.count))

    def step(self, t: float, h: float) -> None:
        self.f.slave.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def errors(self) -> list[str]:
        return [m for status, m in self.f.messages if status >= 2]

    def free(self) -> None:
        self.f.free()


def simulate(name: str, fmi: int, tmp: pathlib.Path, h: float, accumulate: bool = False,
             parameters: dict | None = None, label: str = "run") -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Times (the importer's) and outputs after each step. Exact grid: t = n h; accumulate: t += h with a last step
    min(h, stop - t) while t < stop, OMSimulator's loop."""
    run = Run(name, fmi, tmp, label, parameters)
    times, values = [0.0], [run.outputs()]
    t, n = 0.0, 0
    try:
        while True:
            if accumulate:
                if not t < STOP:
                    break
                step = min(h, STOP - t)
            else:
                if n * h > STOP * (1 + 1e-12):
                    break
                t, step = n * h, h
            run.step(t, step)
            n += 1
            t = t + step if accumulate else n * h
            times.append(t)
            values.append(run.outputs())
        assert not run.errors(), run.errors()
    finally:
        run.free()
    return np.asarray(times), np.asarray(values, dtype=float), run.names


def at_common_points(a: tuple, b: tuple, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """The rows of two runs at the times k * spacing both have (importer times within 1e-9)."""
    def rows(times):
        k = np.round(times / spacing)
        return {int(kk): i for i, kk in enumerate(k) if abs(times[i] - kk * spacing) < 1e-9}
    ra, rb = rows(a[0]), rows(b[0])
    common = sorted(set(ra) & set(rb))
    return a[1][[ra[k] for k in common]], b[1][[rb[k] for k in common]]


def common_spacing(h: float) -> float:
    """The least common multiple of h and P (steps given in whole microseconds)."""
    a, b = round(h * 1e6), round(P * 1e6)
    return a * b // math.gcd(a, b) * 1e-6


def _table(name: str) -> dict:
    import tomllib
    path = next(iter(sorted((ROOT / "fmus").glob(f"{name}/variables.toml"))
                     + sorted((ROOT / "build" / "robots").glob(f"*/{name}/variables.toml"))))
    return tomllib.loads(path.read_text())


def continuous(name: str, fmi: int) -> dict:
    """Parameters that make the outputs continuous in the state: no encoder quantization."""
    if "encoder_resolution" not in _parameters_of(archive(name, fmi)):
        return {}
    return {f"encoder_resolution[{j + 1}]": 0.0 for j in range(int(_table(name)["fmu"]["joints"]))}


def test_every_master_and_plant_declares_a_variable_step_and_is_covered():
    from fmpy import read_model_description
    assert {"Arm2MasterRobot", "Cft4MasterRobot", "Flex1MasterRobot", "Flex2MasterRobot", "Cft4FlexMasterRobot",
            "Arm2SlavePlant", "Flex2SlavePlant"} <= set(RATED)
    for name, fmi in CASES:
        cs = read_model_description(str(archive(name, fmi))).coSimulation
        assert cs.canHandleVariableCommunicationStepSize, (name, fmi)


@pytest.mark.parametrize("name,fmi", CASES, ids=IDS)
def test_the_drifting_time_of_an_importer_that_adds_h(name, fmi, tmp_path):
    exact = simulate(name, fmi, tmp_path, P, label="exact")
    drifting = simulate(name, fmi, tmp_path, P, accumulate=True, label="drift")
    last = drifting[0][-1] - drifting[0][-2]
    assert last < 1e-12   # the loop of OMSimulator: t += h falls short of STOP by 8.2e-14 s, its last step
    x, y = at_common_points(exact, drifting, P)
    assert len(x) == round(STOP / P) + 1
    assert np.all(np.isfinite(y))
    worst = float(np.max(np.abs(x - y) / np.maximum(1.0, np.abs(x))))
    assert worst <= 1e-9, f"{name} FMI {fmi}: {worst:g} (last step {last:g} s)"


@pytest.mark.parametrize("name,fmi", CASES, ids=IDS)
def test_any_step_runs_and_differs_only_by_the_integration_error(name, fmi, tmp_path):
    for h in ODD_STEPS:   # the defaults, encoder quantization included: no error, finite outputs
        _, values, _ = simulate(name, fmi, tmp_path, h, label=f"default{h:g}")
        assert np.all(np.isfinite(values)), (name, h)
    smooth = continuous(name, fmi)
    ref = simulate(name, fmi, tmp_path, P, parameters=smooth, label="ref")
    fine = simulate(name, fmi, tmp_path, P, parameters={**smooth, "n_substeps": FINE_SUBSTEPS}, label="fine")
    reference_error = np.max(np.abs(ref[1] - fine[1]), axis=0)
    for h in ODD_STEPS:
        run = simulate(name, fmi, tmp_path, h, parameters=smooth, label=f"h{h:g}")
        x, y = at_common_points(ref, run, common_spacing(h))
        assert len(x) >= 3, (name, h)
        difference = np.max(np.abs(y - x), axis=0)
        bound = ERROR_FACTOR * reference_error + ROUNDING * np.maximum(1.0, np.max(np.abs(x), axis=0))
        bad = [(n, float(d), float(b)) for n, d, b in zip(ref[2], difference, bound) if not d <= b]
        assert not bad, f"{name} FMI {fmi} h = {h}: (output, |x_h - x_ref|, bound) {bad}"


RIGID_MASTERS = [(n, fmi) for n, fmi in CASES if n.endswith("MasterRobot") and "Kp" in _parameters_of(archive(n, fmi))]


@pytest.mark.parametrize("name,fmi", RIGID_MASTERS, ids=[f"{n}-fmi{f}" for n, f in RIGID_MASTERS])
def test_between_ticks_a_rigid_master_holds_the_torque_of_its_last_tick(name, fmi, tmp_path):
    """Zero-order hold on the servo clock: at t = n 0.7 ms the torque output is the reference's torque at the last
    tick floor(t / P) P (the same sample, taken from a state that differs by the integration error: the bound of
    the test above), not the torque of the next tick (which the bound must be able to tell apart)."""
    smooth = continuous(name, fmi)
    ref = simulate(name, fmi, tmp_path, P, parameters=smooth, label="ref")
    fine = simulate(name, fmi, tmp_path, P, parameters={**smooth, "n_substeps": FINE_SUBSTEPS}, label="fine")
    run = simulate(name, fmi, tmp_path, 7e-4, parameters=smooth, label="h")
    taus = [i for i, n in enumerate(ref[2]) if n.startswith("tau[")]
    reference = ref[1][:, taus]
    bound = (ERROR_FACTOR * np.max(np.abs(reference - fine[1][:, taus]), axis=0)
             + ROUNDING * np.maximum(1.0, np.max(np.abs(reference), axis=0)))
    last_tick = np.floor(run[0] / P * (1 + 1e-12)).astype(int)
    between = np.abs(run[0] / P - np.round(run[0] / P)) > 1e-6
    held = np.abs(run[1][:, taus] - reference[last_tick])
    assert np.all(held <= bound), f"{name} FMI {fmi}: {np.max(held / bound):g} of the bound"
    next_tick = np.abs(run[1][between][:, taus] - reference[last_tick[between] + 1])
    assert np.any(next_tick > bound), "the torque must change from tick to tick for this test to mean anything"


@pytest.mark.parametrize("fmi", [2, 3])
def test_the_servo_phase_is_saved_with_the_fmu_state(fmi, tmp_path):
    name = "Arm2MasterRobot"
    run = Run(name, fmi, tmp_path, "state")
    try:
        h, t = 7e-4, 0.0
        for _ in range(3):
            run.step(t, h)
            t += h
        s = run.f.slave
        get, put, serialize, deserialize = ((s.getFMUstate, s.setFMUstate, s.serializeFMUstate, s.deSerializeFMUstate)
                                            if fmi == 2 else
                                            (s.getFMUState, s.setFMUState, s.serializeFMUState, s.deserializeFMUState))
        serialized = serialize(get())   # at t = 2.1 ms: 0.1 ms after tick 4, tick 5 due
        first = []
        for k in range(7):
            run.step(t + k * h, h)
            first.append(run.outputs())
        put(deserialize(serialized))
        second = []
        for k in range(7):
            run.step(t + k * h, h)
            second.append(run.outputs())
        assert first == second
        assert not run.errors(), run.errors()
    finally:
        run.free()
