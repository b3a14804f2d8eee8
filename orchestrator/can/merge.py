"""Merging the node results of `orchestrator hil` into the usual layout (by step index)."""
from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np

from orchestrator.execution import RunResult
from orchestrator.metrics import compute_metrics
from orchestrator.outputs import STAGING_PREFIX
from orchestrator.plots import write_plots
from orchestrator.recorder import CSV_NAME, PARTIAL_CSV_NAME, SUMMARY_NAME, CsvRecorder, MemoryRecorder
from orchestrator.summary import build_summary

from .errors import HilError


def read_node_results(directory: Path) -> tuple[list[str], np.ndarray, bool]:
    """(column names without time, data with time first, completed) of one node's CSV; a node process that
    died left its rows in its staging directory (`results.csv.tmp`, flushed so far; a cut last line dropped)."""
    candidates = [(directory / CSV_NAME, True), (directory / PARTIAL_CSV_NAME, False)]
    candidates += [(p, False) for p in sorted(directory.glob(f"{STAGING_PREFIX}*/{CSV_NAME}.tmp"))]
    for path, completed in candidates:
        if path.is_file():
            with open(path, encoding="utf-8") as file:
                header = file.readline().strip().split(",")
                text = file.read()
            lines = text.split("\n")[:-1]          # a last line without its newline was cut by the death: dropped
            with warnings.catch_warnings():          # a node that failed at once wrote only the header
                warnings.simplefilter("ignore", UserWarning)
                data = np.loadtxt(lines, delimiter=",", ndmin=2) if lines else np.zeros((0, len(header)))
            return header[1:], data.reshape(-1, len(header)), completed
    raise HilError(f"{directory}: the node wrote no results ({CSV_NAME} or {PARTIAL_CSV_NAME})")


def last_point(directory: Path) -> float | None:
    """The time of the last row a node recorded (None: none)."""
    try:
        _, data, _ = read_node_results(directory)
    except HilError:
        return None
    return float(data[-1, 0]) if len(data) else None


def merge_columns(parts: list[tuple[list[str], np.ndarray]], order: list[str]) -> tuple[list[str], np.ndarray]:
    """One table from the nodes' tables: rows by step index (the common prefix), columns in `order`
    first, then the rest. The nodes' time columns must agree row by row."""
    rows = min(len(data) for _, data in parts)
    time = parts[0][1][:rows, 0]
    columns: dict[str, np.ndarray] = {}
    for names, data in parts:
        if not np.array_equal(data[:rows, 0], time):
            raise HilError("the nodes recorded different time points: cannot merge by step index")
        for i, name in enumerate(names):
            columns[name] = data[:rows, i + 1]
    names = [n for n in order if n in columns] + [n for n in columns if n not in order]
    return names, np.column_stack([time] + [columns[n] for n in names])


def _write(names: list[str], table: np.ndarray, directory: Path, csv: bool,
           completed: bool = True) -> tuple[MemoryRecorder, Path | None]:
    """The merged rows into memory and results.csv (results.partial.csv when a node did not complete)."""
    memory = MemoryRecorder()
    observers = [memory] + ([CsvRecorder(directory)] if csv else [])
    for observer in observers:
        observer.start(names, len(table))
    for k, row in enumerate(table):
        for observer in observers:
            observer.record(k, row[0], row[1:])
    for observer in observers:
        if completed:
            observer.finish()
        else:
            observer.fail(len(table), table[-1, 0] if len(table) else 0.0, "a node did not complete")
    return memory, (observers[1].path if csv else None)


def frame_latency(channel_statistics: list[dict]) -> dict:
    """Per route, the age of the delivered frames at the receiving communication point (s)."""
    out = {}
    for stats in channel_statistics:
        receiver = stats.get("receiver")
        if stats.get("kind") == "can" and receiver is not None:
            out[stats["route"]] = {"p50_us": _us(receiver.get("age_p50")), "p99_us": _us(receiver.get("age_p99")),
                                   "max_us": _us(receiver.get("age_max")), "delivered": receiver.get("delivered")}
    return out


def _us(value):
    return None if value is None or not np.isfinite(value) else float(value) * 1e6


def merge_nodes(scenario, system, recorded, settings, specs, directory: Path, wall: float, failures: list[str],
                plots: bool | None) -> dict:
    parts, channels, nodes, completed = [], [], [], True
    for spec in specs:
        node_dir = Path(spec["output"])
        names, data, done = read_node_results(node_dir)
        completed = completed and done
        parts.append((names, data))
        node_summary = _read_json(node_dir / SUMMARY_NAME)
        channels += node_summary.get("channels", [])
        timing = _read_json(node_dir / "timing.json")
        nodes.append({"node": spec["node"], "instances": spec["nodes"][str(spec["node"])],
                      "results": str(node_dir.relative_to(directory.resolve())) if node_dir.is_relative_to(directory.resolve()) else str(node_dir),
                      "status": node_summary.get("status"), "wall_time": node_summary.get("wall_time"),
                      "timing": {k: v for k, v in timing.items() if k not in ("node", "instances")}})
    order = list(recorded) + sorted({n for names, _ in parts for n in names if n.startswith("can.")})
    names, table = merge_columns(parts, order)
    memory, csv_path = _write(names, table, directory, scenario.write_csv, completed and not failures)
    steps_done = int(round((table[-1, 0] - settings.start_time) / settings.step)) if len(table) else 0
    total = int(round((settings.stop_time - settings.start_time) / settings.step))
    result = RunResult(completed and not failures, steps_done, total, table[-1, 0] if len(table) else settings.start_time,
                       wall, None, channels)
    metrics = compute_metrics(scenario, system, memory)
    summary = build_summary(scenario, system, settings, result, metrics, csv_path)
    if failures:
        summary["stopped_at"] = {"step": steps_done, "time": result.time_reached, "reason": "; ".join(failures)}
    summary["hil"] = {"nodes": nodes, "frame_latency": frame_latency(channels),
                      "definitions": {
                          "frame_latency": "age of each delivered frame at the receiving communication point: "
                                           "receive time - nominal sample time t0 + n*period (one clock)",
                          "period_jitter": "|interval between successive wake-ups - period|",
                          "wake_lateness": "wake-up time - deadline t0 + n*period",
                          "deadline_misses": "communication points whose work ended after the next deadline"}}
    if result.completed and (scenario.write_plots if plots is None else plots):
        summary["plots"] = [p.name for p in write_plots(scenario, memory, directory)]
    return summary


def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}


def write_timing_plot(node_dirs: list[Path], path: Path, step: float) -> Path | None:
    """Histograms of the wake-up period per node and of the frame latency per route (hil, real time)."""
    series = []
    for directory in node_dirs:
        try:
            with np.load(directory / "timing.npz") as data:
                series.append((directory.name, {k: data[k] for k in data.files}))
        except (OSError, ValueError):
            continue
    if not series:
        return None
    import matplotlib          # at the first plot (start-up time, as orchestrator/plots.py)
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (periods, latency) = plt.subplots(1, 2, figsize=(11, 4))
    for name, data in series:
        if len(data.get("period", ())):
            periods.hist(data["period"] * 1e6, bins=100, histtype="step", log=True, label=name)
        for key in data:
            if key.startswith("age:") and len(data[key]):
                latency.hist(data[key] * 1e6, bins=100, histtype="step", log=True, label=key[4:])
    periods.axvline(step * 1e6, color="black", linestyle="--", linewidth=1, label="period")
    latency.axvline(step * 1e6, color="black", linestyle="--", linewidth=1, label="one period")
    periods.set(xlabel="interval between wake-ups [us]", ylabel="points", title="period per node")
    latency.set(xlabel="frame age at the receiving point [us]", ylabel="frames", title="frame latency per route")
    periods.legend(fontsize=8)
    latency.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
