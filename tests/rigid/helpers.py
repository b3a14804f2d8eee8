"""Shared helpers of the rigid-robot (issue 4) tests: FMU paths, fresh scenarios, runs, error windows."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]

FAMILIES = {"arm2": 2, "cft4": 4}          # joints per family


def require_fmus(family: str) -> None:
    for role in ("MasterRobot", "SlavePlant", "SlaveController"):
        path = ROOT / "fmus" / "dist" / "fmi2" / f"{family.capitalize()}{role}.fmu"
        if not path.is_file():
            pytest.fail(f"{path.relative_to(ROOT)} is missing: run `make fmus` first")


def load(name: str):
    """A fresh scenario from scenarios/<name>.toml, no CSV, no plots, every step recorded."""
    from orchestrator.scenario import load_scenario
    require_fmus(name.split("_")[0])
    scenario = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    scenario.write_csv = False
    scenario.write_plots = False
    scenario.record_interval = None
    return scenario


def run(name: str, out: Path, overrides=(), stop_time: float | None = None):
    """Runs a scenario; returns (memory record, summary)."""
    from orchestrator.execution import run_scenario
    scenario = load(name)
    if stop_time is not None:
        scenario.stop_time = stop_time
    result, memory, summary = run_scenario(scenario, out, list(overrides))
    assert result.completed, result.error
    return memory, summary


def window_max(memory, name: str, start: float, stop: float) -> float:
    t = memory.time
    return float(np.max(np.abs(memory[name][(t >= start) & (t <= stop)])))


def ultimate(summary) -> tuple[list[float], list[float]]:
    """Per joint: max |e| and RMS of e over the last half (summary.json metrics)."""
    joints = summary["metrics"]["joints"]
    return [j["max_abs_error_last_half"] for j in joints], [j["rms_error_last_half"] for j in joints]

