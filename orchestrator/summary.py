"""summary.json: what ran, with which FMUs, how long, how it ended, the metrics."""
from __future__ import annotations

import math
from pathlib import Path


def build_summary(scenario, system, settings, result, metrics: dict, csv_path: Path | None) -> dict:
    steps = max(result.steps_done, 1)
    summary = {
        "scenario": {"name": scenario.name, "file": str(scenario.file), "description": scenario.description},
        "status": "failed" if not result.completed else "terminated" if result.terminated else "completed",
        "fmus": [{"instance": inst.name, "name": inst.description.model_identifier,
                  "fmi_version": inst.description.fmi_version_text, "guid": inst.description.guid,
                  "file": inst.fmu_reference or inst.description.path.name,
                  "step_multiple": inst.step_multiple}
                 for inst in system.instances.values()],
        "algorithm": settings.algorithm,
        "stepping": result.stepping,
        "threads": result.threads,
        "steps_on_threads": result.steps_on_threads,
        "step": settings.step,
        "start_time": settings.start_time,
        "stop_time": settings.stop_time,
        "steps": result.total_steps,
        "steps_done": result.steps_done,
        "wall_time": result.wall_time,
        "wall_time_per_step_us": 1e6 * result.wall_time / steps,
        "results_csv": csv_path.name if csv_path is not None else None,
        "metrics": _clean(metrics),
    }
    if not result.completed:
        summary["stopped_at"] = {"step": result.steps_done, "time": result.time_reached,
                                 "reason": str(result.error)}
    if result.terminated:
        summary["terminated"] = dict(result.terminated)
    if result.channel_statistics:
        summary["channels"] = result.channel_statistics
    return summary


def _clean(value):
    """JSON has no NaN: write null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_clean(v) for v in value]
    return value
