"""Metrics of a run: per joint, max |e| (whole run, last half), RMS of e (last half), max |tau|."""
from __future__ import annotations

import re

import numpy as np

from .fleet import metric_groups
from .scenario import expand_reference
from .system import Problem


def metric_signals(scenario, system) -> tuple[dict[str, list[str]], list[Problem]]:
    """The scalar signals behind the metrics ({'error': [...], 'torque': [...]}) and any problems.

    A default signal that the system does not have is silently skipped; one the
    scenario names explicitly in [metrics] must exist.
    """
    signals: dict[str, list[str]] = {}
    problems: list[Problem] = []
    for _, error, torque in metric_groups(scenario):
        group, group_problems = _group_signals(scenario, system, error, torque)
        for role, names in group.items():
            signals.setdefault(role, []).extend(names)
        problems += [p for p in group_problems if p not in problems]
    return signals, problems


def _group_signals(scenario, system, error: str, torque: str) -> tuple[dict[str, list[str]], list[Problem]]:
    signals, problems = {}, []
    for role, reference in (("error", error), ("torque", torque)):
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
    """Metrics from the in-memory record (whatever part of the run was recorded).

    With a fleet (one master, N slaves): `slaves` holds the metrics of each slave and
    `joints` the worst over the slaves, joint by joint."""
    time = memory.time
    if len(time) == 0:
        return {"joints": []}
    half = time[0] + 0.5 * (time[-1] - time[0])
    groups = metric_groups(scenario)
    if groups[0][0] is None:
        signals, _ = _group_signals(scenario, system, groups[0][1], groups[0][2])
        return {"last_half_from": float(half), "joints": _joint_metrics(signals, memory, time >= half)}
    slaves = []
    for label, error, torque in groups:
        signals, _ = _group_signals(scenario, system, error, torque)
        slaves.append({"slave": label, "joints": _joint_metrics(signals, memory, time >= half)})
    return {"last_half_from": float(half), "joints": worst_over_slaves(slaves), "slaves": slaves}


def worst_over_slaves(slaves: list[dict]) -> list[dict]:
    """Joint by joint, the largest value of every metric over the slaves (and which slave)."""
    worst: dict[int, dict] = {}
    for slave in slaves:
        for joint in slave["joints"]:
            entry = worst.setdefault(joint["joint"], {"joint": joint["joint"], "over_slaves": len(slaves)})
            for key in ("max_abs_error", "max_abs_error_last_half", "rms_error_last_half", "max_abs_torque"):
                if key in joint and _worse(joint[key], entry.get(key)):
                    entry[key] = joint[key]
                    entry[f"{key}_slave"] = slave["slave"]
    return [worst[j] for j in sorted(worst)]


def _worse(value: float, current: float | None) -> bool:
    """A non-finite value is the worst; otherwise the larger."""
    if current is None:
        return True
    if not np.isfinite(current):
        return False
    return not np.isfinite(value) or value > current


def _joint_metrics(signals: dict[str, list[str]], memory, last_half: np.ndarray) -> list[dict]:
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
    return [{"joint": j, **values} for j, values in sorted(joints.items())]


def _max_abs(values: np.ndarray) -> float:
    return float(np.max(np.abs(values))) if len(values) else float("nan")
