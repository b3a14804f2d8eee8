"""The stable communication-step range each slave controller documents (stable_step_max) is honest.

- Flexible families (Flex2, Cft4Flex; Flex1 in tests/fmu/test_internal_rate.py): tune has no model of the flexible
  loop, so the limit is measured on the family's loop with the master moving. At the documented step the loop stays
  bounded (max |e| over the last 10 of 30 s below 0.02, against 0.006 / 0.0015 at 0.5 ms); at twice that step it
  diverges (the run stops with the plant's error, or |e| > 1).
- Rigid families, hand-written (Arm2, Cft4: tune's crossing, tests/fmu/test_internal_rate.py) and generated
  (Panda: computed by `orchestrator robot build` from tune's sampled model): checked against an independent
  computation, the spectral radius of the sampled loop linearized numerically on the FMUs themselves
  (orchestrator.stepsize: each Jacobian column from fresh instances started at a perturbed state), whose first
  crossing of 1 must lie within 8 % above the documented limit (the limit is rounded down; measured: Arm2 3.411 ms
  against 3.42, Panda 1.544 ms against 1.5); and by the generated loop itself: bounded at the largest step the
  master's servo period allows inside the range, diverging at the first one beyond twice the limit.
- The generated controller warns through the logger above its range, like the hand-written ones.
"""
from __future__ import annotations

import math

import fmpy
import numpy as np
import pytest

from ..fmpy_logger import collected_messages
from ..fmu.fmus import ROOT, archive, fmubuild

SERVO = 5e-4


def _table(name: str, folder=None):
    return fmubuild().load_table(folder or ROOT / "fmus" / name)


def _panda_table():
    folder = ROOT / "build" / "robots" / "Panda" / "PandaSlaveController"
    if not (folder / "variables.toml").is_file():
        pytest.fail(f"{folder} is missing: run `make robots`")
    return _table("PandaSlaveController", folder)


def _late_error(scenario_name: str, h: float, stop: float, tmp_path) -> float:
    """max |e| over the last third of the run (inf when the run stopped on an error)."""
    from orchestrator.execution import run_scenario
    from orchestrator.scenario import load_scenario
    scenario = load_scenario(ROOT / "scenarios" / f"{scenario_name}.toml")
    scenario.write_csv = scenario.write_plots = False
    scenario.step, scenario.stop_time, scenario.record_interval = h, stop, None
    result, memory, _ = run_scenario(scenario, tmp_path / f"{scenario_name}-{h}", [])
    if not result.completed:
        return math.inf
    late = memory.time > stop * 2 / 3
    columns = [c for c in memory.as_dict() if c.startswith("controller.e[")]
    return float(max(np.max(np.abs(memory[c][late])) for c in columns))


@pytest.mark.parametrize("family, scenario", [("Flex2", "flex2"), ("Cft4Flex", "cft4_flex")])
def test_flexible_limit_is_bounded_and_twice_it_diverges(family, scenario, tmp_path):
    limit = _table(f"{family}SlaveController").stable_step_max
    assert limit > 0
    inside = _late_error(scenario, limit, 30.0, tmp_path)
    outside = _late_error(scenario, 2 * limit, 30.0, tmp_path)
    assert inside < 0.02 and not outside < 1.0, (inside, outside)


@pytest.mark.parametrize("name", ["Arm2", "Panda"])
def test_rigid_limit_agrees_with_the_fmus_own_sampled_loop(name):
    from orchestrator.stepsize import SlaveLoop, largest_stable_step
    table = _panda_table() if name == "Panda" else _table(f"{name}SlaveController")
    limit = table.stable_step_max
    with SlaveLoop(archive(f"{name}SlavePlant", 2), archive(f"{name}SlaveController", 2)) as loop:
        assert loop.drift(SERVO) < 1e-12          # linearized at an equilibrium
        crossing = largest_stable_step(loop.spectral_radius, SERVO)
        assert loop.spectral_radius(2 * limit) > 1.0
    assert limit <= crossing * 1.003 and crossing <= 1.08 * limit, (limit, crossing)


@pytest.mark.parametrize("name", ["Flex2", "PandaFlex"])
def test_flexible_loop_at_rest_decays_at_the_slowest_root_of_lambda(name):
    """At rest (the master still at the slave's start) a flexible slave loop is linear in its errors: the
    observer errors of (23)-(24) are autonomous and (with the slave's own model) decay faster (PandaFlex:
    >= 0.39 1/s), the synchronization error follows lambda(s) of (39). So the spectral radius of the loop
    linearized on the FMUs over h = 0.5 ms is exp(h max Re(root of lambda)) (slowest root -0.262 1/s with the
    §8 gains), computed here from the gains alone; to 1e-9 (measured 8.9e-13 Flex2, 8.5e-11 PandaFlex)."""
    from orchestrator.stepsize import SlaveLoop
    from orchestrator.tuning import FlexGains, flex_lambda
    slowest = max(np.roots(flex_lambda(FlexGains.from_parameters({}))).real)
    with SlaveLoop(archive(f"{name}SlavePlant", 2), archive(f"{name}SlaveController", 2)) as loop:
        assert loop.drift(SERVO) < 1e-12
        radius = loop.spectral_radius(SERVO)
    assert abs(radius - math.exp(SERVO * slowest)) < 1e-9, (radius, math.exp(SERVO * slowest))


def test_generated_rigid_limit_on_the_loop(tmp_path):
    limit = _panda_table().stable_step_max
    assert 0 < limit
    inside = math.floor(limit / SERVO + 1e-9) * SERVO          # the master's servo period divides h
    outside = math.ceil(2 * limit / SERVO - 1e-9) * SERVO
    assert inside >= SERVO
    bounded = _late_error("panda", inside, 3.0, tmp_path)
    diverged = _late_error("panda", outside, 3.0, tmp_path)
    assert bounded < 0.05 and not diverged < 1.0, (bounded, diverged)


def _log_of_run(path: str, h: float) -> str:
    """The FMU's log messages of a run of three steps of h (through fmpy's logger callback)."""
    with collected_messages() as (logger, messages):
        fmpy.simulate_fmu(path, stop_time=3 * h, output_interval=h, logger=logger)
    return "\n".join(messages)


@pytest.mark.parametrize("fmi", [2, 3])
def test_generated_controller_warns_above_its_range(fmi):
    limit = _panda_table().stable_step_max
    assert f"up to {limit} s" in fmubuild().documentation_html(_panda_table(), fmi)
    path = str(archive("PandaSlaveController", fmi))
    assert "largest step at which the default gains" not in _log_of_run(path, limit)
    assert f"is above {limit:g} s, the largest step at which the default gains" in _log_of_run(path, 1.5 * limit)


def test_largest_stable_step_finds_the_first_crossing():
    """Against known radius functions: a crossing at 3.7 ms (tolerance 1e-5 s), the first of two crossings, and a
    loop unstable from the start, which is an error."""
    from orchestrator.errors import StepSizeError
    from orchestrator.stepsize import largest_stable_step
    assert abs(largest_stable_step(lambda h: h / 3.7e-3) - 3.7e-3) <= 1e-5
    assert abs(largest_stable_step(lambda h: 0.5 if h < 2e-3 or h > 8e-3 else 1.5) - 2e-3) <= 1e-5
    assert largest_stable_step(lambda h: 0.9, h_max=0.05) == 0.05
    with pytest.raises(StepSizeError, match="not stable at h = 0.0005 s"):
        largest_stable_step(lambda h: 1.01)


def test_two_plants_are_not_a_slave_loop():
    from orchestrator.errors import StepSizeError
    from orchestrator.stepsize import SlaveLoop
    with pytest.raises(StepSizeError, match="not a slave plant and its controller"):
        SlaveLoop(archive("Arm2SlavePlant", 2), archive("Arm2SlavePlant", 2))
