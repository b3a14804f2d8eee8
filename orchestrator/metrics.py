"""Metrics of a run: per joint, max |e| (whole run, last half), RMS of e (last half), max |tau|."""
from __future__ import annotations

import re

import numpy as np

from .system import Problem


def metric_signals(scenario, system) -> tuple[dict[str, list[str]], list[Problem]]:
    """The scalar signals behind the metrics ({'error': [...], 'torque': [...]}) and any problems.

    A default signal that the system does not have is silently skipped; one the
    scenario names explicitly in [metrics] must exist.
    """
    from .scenario import expand_reference
    signals, problems = {}, []
    for role, reference in (("error", scenario.error_signal), ("torque", scenario.torque_signal)):
        names = expand_reference(system, reference)
        missing = [n for n in names if system.lookup(n) is None]
        if missing:
            if scenario.metrics_explicit:
                problems.append(Problem(f"{scenario.file}: metrics.{role}", f"unknown variable '{reference}'"))
            continue
        signals[role] = names
    return signals, problems


def joint_index(name: str) -> int:
    match = re.search(r"\[(\d+)\]$", name)
    return int(match.group(1)) if match else 1


def compute_metrics(scenario, system, memory) -> dict:
    """Metrics from the in-memory record (whatever part of the run was recorded)."""
    signals, _ = metric_signals(scenario, system)
    time = memory.time
    if len(time) == 0:
        return {"joints": []}
    half = time[0] + 0.5 * (time[-1] - time[0])
    last_half = time >= half
    joints: dict[int, dict] = {}
    for name in signals.get("error", []):
        if name in memory:
            e = memory[name]
            joints.setdefault(joint_index(name), {}).update(
                error=name, max_abs_error=_max_abs(e), max_abs_error_last_half=_max_abs(e[last_half]),
                rms_error_last_half=float(np.sqrt(np.mean(e[last_half] ** 2))))
    for name in signals.get("torque", []):
        if name in memory:
            joints.setdefault(joint_index(name), {}).update(torque=name, max_abs_torque=_max_abs(memory[name]))
    return {"last_half_from": float(half),
            "joints": [{"joint": j, **values} for j, values in sorted(joints.items())]}


def _max_abs(values: np.ndarray) -> float:
    return float(np.max(np.abs(values))) if len(values) else float("nan")
