"""Parameter sweeps on Dask: every combination of a grid, one full scenario run per combination.

    orchestrator sweep scenarios/flex1.toml --grid controller.k0=20:110:10 --grid controller.mu2=5,50

`a:b:n` is n values from a to b inclusive, `x,y,z` a list. A reference `can.route.<route>.<key>` sets a key of
a `[[can.route]]` of the scenario (fault studies: drop, latency, jitter, duplicate, corrupt, ...; also
`can.route.<route>.slave.<K>.<key>` in a fleet), e.g.

    orchestrator sweep scenarios/flex1_can.toml --grid can.route.master_encoders.drop=0,0.1,0.3 \
        --grid can.route.master_encoders.latency=0:0.004:5      # heat map: drop x latency

 Each run is `run_one` (an importable function:
Dask worker processes are spawned) writing into its own directory `run-0000/`... under the sweep's output
directory (default `results/<scenario>-sweep/`). The embedded cluster is a `LocalCluster` on 127.0.0.1
(processes, `workers` of them, one thread each); `scheduler=ADDRESS` uses an existing cluster instead.

Results: `sweep.csv`, one row per run: `run`, the swept parameters, `status`, `error`, then the metrics of
summary.json per joint (`max_abs_error[1]`, ..., with a fleet also per slave), `growth[j]`, `wall_time`,
`output`. Status: `ok`; `diverged` when the FMU reported a non-finite value, a metric is not finite, or
the coordination error grows (max |e| over the last quarter of the run > GROWTH_LIMIT x max |e| over the
second quarter); `failed` with the error message for any other error (recorded, not fatal).
`heatmap.png`: the ultimate error (max |e| over the last half, worst joint and slave) over the first two
swept parameters (the worst over any further ones), diverged and failed cells marked; when a Flex1
controller's k0 is on the x axis, a dashed line at the stability limit in k0 that `tune` predicts.
"""
from __future__ import annotations

import csv
import dataclasses
import itertools
import math
import os
import re
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from .errors import OrchestratorError, ScenarioError
from .execution import prepare, run_scenario
from .metrics import joint_index
from .scenario import Override, load_scenario, parse_value
from .tuning import FlexReport, tune_scenario

GROWTH_LIMIT = 1.5
ULTIMATE = "max_abs_error_last_half"
JOINT_METRICS = ("max_abs_error", "max_abs_error_last_half", "rms_error_last_half", "max_abs_torque")
SWEEP_CSV = "sweep.csv"
HEATMAP_PNG = "heatmap.png"
OK, DIVERGED, FAILED = "ok", "diverged", "failed"


# ---------------------------------------------------------------- the grid

@dataclasses.dataclass(frozen=True)
class GridAxis:
    reference: str                 # "controller.k0"
    values: tuple[float | int | bool, ...]


def parse_grid(text: str) -> GridAxis:
    """'controller.k0=40:80:9' (9 values, ends included) or 'controller.mu2=5,50'."""
    reference, eq, values_text = text.partition("=")
    reference = reference.strip()
    instance, dot, variable = reference.partition(".")
    if not eq or not dot or not instance or not variable:
        raise ScenarioError("--grid", text, "expected instance.variable=a:b:n or instance.variable=x,y,z")
    values_text = values_text.strip()
    if re.fullmatch(r"[^,:]+:[^,:]+:[^,:]+", values_text):
        return GridAxis(reference, _range_values(text, values_text))
    values = tuple(parse_value(v.strip(), f"--grid {text}") for v in values_text.split(",") if v.strip())
    if not values:
        raise ScenarioError("--grid", text, "no values given")
    if len(set(values)) != len(values):
        raise ScenarioError("--grid", text, "a value is listed twice")
    return GridAxis(reference, values)


def _range_values(text: str, values_text: str) -> tuple[float, ...]:
    start_text, stop_text, count_text = values_text.split(":")
    start, stop = (float(parse_value(v.strip(), f"--grid {text}")) for v in (start_text, stop_text))
    count = parse_value(count_text.strip(), f"--grid {text}")
    if not isinstance(count, int) or isinstance(count, bool) or count < 1:
        raise ScenarioError("--grid", text, f"the count n of a:b:n must be an integer >= 1, got {count_text!r}")
    if count == 1 and start != stop:
        raise ScenarioError("--grid", text, "a:b:1 needs a == b")
    return tuple(float(v) for v in np.linspace(start, stop, count))


def check_axes(axes: Sequence[GridAxis]) -> list[str]:
    """Problems of a set of axes (empty: fine)."""
    problems = []
    if not axes:
        problems.append("no --grid given")
    seen = set()
    for axis in axes:
        if axis.reference in seen:
            problems.append(f"'{axis.reference}' is swept twice")
        seen.add(axis.reference)
    return problems


def combinations(axes: Sequence[GridAxis]) -> list[dict[str, object]]:
    """Every combination, the last axis varying fastest."""
    names = [a.reference for a in axes]
    return [dict(zip(names, values)) for values in itertools.product(*(a.values for a in axes))]


SECTION_PREFIX = "can."


def overrides_of(parameters: dict[str, object]) -> list[str]:
    """The `--set` overrides of the parameters that name instance variables (not `can.` section keys)."""
    return [f"{reference}={_value_text(value)}" for reference, value in parameters.items()
            if not reference.startswith(SECTION_PREFIX)]


def section_parameters(parameters: dict[str, object], overrides: Sequence[str] = ()) -> dict[str, object]:
    """The swept (and fixed --set) values that name `[can]` keys."""
    out = {}
    for text in overrides:
        reference, eq, value = text.partition("=")
        if eq and reference.strip().startswith(SECTION_PREFIX):
            out[reference.strip()] = parse_value(value.strip(), f"--set {text}")
    out.update({k: v for k, v in parameters.items() if k.startswith(SECTION_PREFIX)})
    return out


def _value_text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value)


# ---------------------------------------------------------------- one run (in a worker)

@dataclasses.dataclass(frozen=True)
class RunRequest:
    """Everything a worker needs; plain data (pickled to the worker)."""
    index: int
    scenario_file: str
    parameters: dict
    overrides: tuple[str, ...]           # the sweep's fixed --set values (before the swept ones)
    output_dir: str
    stop_time: float | None = None
    step: float | None = None
    slaves: int | None = None
    write_csv: bool = True
    plots: bool = False
    growth_limit: float = GROWTH_LIMIT


def load_for_run(request: RunRequest):
    """The scenario as the request wants it (stop time, step, fleet size, outputs)."""
    swept = set(request.parameters)
    section = [Override(reference, value, f"--{'grid' if reference in swept else 'set'} {reference}={_value_text(value)}")
               for reference, value in section_parameters(request.parameters, request.overrides).items()]
    scenario = load_scenario(request.scenario_file, section)     # [can] keys by dotted path, validated as --set
    if request.stop_time is not None:
        scenario.stop_time = request.stop_time
    if request.step is not None:
        scenario.step = request.step
    if request.slaves is not None:
        scenario.fleet.slaves = request.slaves
    scenario.write_csv = request.write_csv
    scenario.write_plots = request.plots
    return scenario


def run_one(request: RunRequest) -> dict:
    """One run of the sweep; never raises for a failing run: the row says what happened."""
    row = {"run": request.index, **request.parameters, "output": request.output_dir}
    try:
        scenario = load_for_run(request)
        result, memory, summary = run_scenario(scenario, Path(request.output_dir),
                                               [*_instance_overrides(request.overrides),
                                                *overrides_of(request.parameters)],
                                               default_threads=1)      # the sweep's processes share the cores
    except OrchestratorError as e:
        return {**row, **_failure(str(e))}
    row.update(metric_columns(summary["metrics"]))
    row.update(growth_columns(summary["metrics"], memory))
    row["wall_time"] = summary["wall_time"]
    if not result.completed:
        return {**row, **_failure(str(result.error))}
    row.update(classify(row, request.growth_limit))
    return row


def _instance_overrides(overrides: Sequence[str]) -> list[str]:
    return [o for o in overrides if not o.strip().startswith(SECTION_PREFIX)]


def _failure(message: str) -> dict:
    diverged = "diverged" in message or "not finite" in message
    return {"status": DIVERGED if diverged else FAILED, "error": message}


def classify(row: dict, growth_limit: float) -> dict:
    """Status of a completed run from its metrics and growth columns."""
    for key, value in row.items():
        if _is_metric_column(key) and isinstance(value, float) and not math.isfinite(value):
            return {"status": DIVERGED, "error": f"{key} is not finite"}
        if value is None and _is_metric_column(key):
            return {"status": DIVERGED, "error": f"{key} is not finite"}
    growth = {k: v for k, v in row.items() if k.startswith("growth[") and v is not None}
    worst = max(growth, key=lambda k: growth[k], default=None)
    if worst is not None and growth[worst] > growth_limit:
        return {"status": DIVERGED, "error": f"the coordination error grows: {worst} = {growth[worst]:.4g} > "
                                             f"{growth_limit:g} (max |e| last quarter / second quarter)"}
    return {"status": OK, "error": ""}


def _is_metric_column(key: str) -> bool:
    return any(key.startswith(m + "[") or f".{m}[" in key for m in JOINT_METRICS)


def metric_columns(metrics: dict) -> dict:
    """summary.json metrics -> flat columns: 'max_abs_error[1]', ...; with a fleet also 'slave3.max_abs_error[1]'."""
    columns = {}
    for joint in metrics.get("joints", []):
        for key in JOINT_METRICS:
            if key in joint:
                columns[f"{key}[{joint['joint']}]"] = _number(joint[key])
    for slave in metrics.get("slaves", []):
        for joint in slave["joints"]:
            for key in JOINT_METRICS:
                if key in joint:
                    columns[f"{slave['slave']}.{key}[{joint['joint']}]"] = _number(joint[key])
    return columns


def _number(value) -> float:
    return float("nan") if value is None else float(value)


def growth_columns(metrics: dict, memory) -> dict:
    """growth[j]: max |e| over the last quarter / over the second quarter, worst over the slaves."""
    names = [j["error"] for j in metrics.get("joints", []) if "error" in j]
    names += [j["error"] for s in metrics.get("slaves", []) for j in s["joints"] if "error" in j]
    time = memory.time
    if len(time) < 4:
        return {}
    span = time[-1] - time[0]
    second = (time >= time[0] + 0.25 * span) & (time < time[0] + 0.5 * span)
    last = time >= time[0] + 0.75 * span
    growth: dict[str, float] = {}
    for name in names:
        if name not in memory:
            continue
        e = np.abs(memory[name])
        ratio = float(np.max(e[last]) / np.max(e[second])) if np.max(e[second]) > 0 else float("nan")
        key = f"growth[{_joint_of(name)}]"
        growth[key] = ratio if key not in growth or not ratio <= growth[key] else growth[key]
    return growth


def _joint_of(name: str) -> int:
    return joint_index(name)


# ---------------------------------------------------------------- the sweep

@dataclasses.dataclass
class SweepResult:
    rows: list[dict]
    axes: list[GridAxis]
    csv_path: Path
    heatmap_path: Path | None
    reused: int = 0            # --resume: rows taken from the previous sweep.csv (their runs were complete)
    ran: int = 0               # runs done by this sweep


def plan_requests(scenario_file: Path, axes: Sequence[GridAxis], output_dir: Path, overrides: Sequence[str] = (),
                  **options) -> list[RunRequest]:
    width = max(4, len(str(max(0, math.prod(len(a.values) for a in axes) - 1))))
    return [RunRequest(i, str(scenario_file), parameters, tuple(overrides),
                       str(Path(output_dir) / f"run-{i:0{width}d}"), **options)
            for i, parameters in enumerate(combinations(axes))]


def check_requests(requests: Sequence[RunRequest]) -> None:
    """Every combination validated before any run starts (unknown instance or variable, bad value type...)."""
    for request in requests:
        prepare(load_for_run(request), [*_instance_overrides(request.overrides), *overrides_of(request.parameters)])


def run_sweep(scenario_file: Path, axes: Sequence[GridAxis], output_dir: Path | None = None,
              overrides: Sequence[str] = (), workers: int = 2, scheduler: str | None = None,
              progress: Callable[[int, int], None] | None = None, heatmap: Sequence[str] | None = None,
              resume: bool = False, retries: int = 2, **options) -> SweepResult:
    """Run every combination on Dask; write sweep.csv and heatmap.png; return the rows (run order).

    sweep.csv is rewritten (atomically) after every finished run, the runs not finished yet as `pending`.
    resume=True: the runs the previous sweep.csv of the directory has complete (status ok or diverged, its
    summary.json there), identified by their parameter values, are not run again (a changed grid reuses what
    matches); the sweep's other options (scenario, --set, stop time, step, slaves, outputs) must be the same.
    retries: a run whose worker process died is run again on another worker this many times (the embedded
    cluster's allowed-failures; Dask's task retries for an exception), then it is `failed` with the reason.
    """
    problems = check_axes(axes)
    if problems:
        raise ScenarioError("--grid", None, "; ".join(problems))
    if retries < 0:
        raise ScenarioError("--retries", None, f"must be >= 0, got {retries}")
    scenario = load_scenario(scenario_file)
    directory = Path(output_dir) if output_dir is not None else Path("results") / f"{scenario.name}-sweep"
    requests = plan_requests(scenario_file, axes, directory, overrides, **options)
    check_requests(requests)
    context = sweep_context(scenario_file, overrides, options)
    rows: dict[int, dict] = reusable_rows(directory, requests, axes, context) if resume else {}
    requests = _fresh_outputs(requests, rows)
    directory.mkdir(parents=True, exist_ok=True)
    _write_json_atomically(directory / SWEEP_JSON, context)
    pending = [r for r in requests if r.index not in rows]
    reused = len(rows)

    def table() -> list[dict]:
        return [rows.get(r.index) or _pending(r) for r in requests]
    write_table(directory / SWEEP_CSV, table(), axes)
    try:
        for row in _execute(pending, workers, scheduler, retries):
            rows[row["run"]] = row
            write_table(directory / SWEEP_CSV, table(), axes)
            if progress is not None:
                progress(len(rows), len(requests))
    finally:
        ordered = [rows.get(r.index) or _cancelled(r) for r in requests]
        csv_path = write_table(directory / SWEEP_CSV, ordered, axes)
    limits = predicted_k0_limits(scenario_file, axes, overrides, options.get("slaves"))
    heatmap_path = write_heatmap(directory / HEATMAP_PNG, ordered, axes, heatmap, limits)
    return SweepResult(ordered, list(axes), csv_path, heatmap_path, reused, len(pending))


SWEEP_JSON = "sweep.json"          # the options of the sweep (what --resume compares)
REUSABLE = (OK, DIVERGED)          # rows whose runs completed


def sweep_context(scenario_file: Path, overrides: Sequence[str], options: dict) -> dict:
    """What, besides the grid, decides a run's results (a resumed sweep must have the same)."""
    import hashlib
    keys = ("stop_time", "step", "slaves", "write_csv", "plots", "growth_limit")
    return {"scenario": str(Path(scenario_file).resolve()),
            "scenario_sha256": hashlib.sha256(Path(scenario_file).read_bytes()).hexdigest(),
            "overrides": list(overrides), **{k: options.get(k) for k in keys if k in options}}


def reusable_rows(directory: Path, requests: Sequence[RunRequest], axes: Sequence[GridAxis],
                  context: dict) -> dict[int, dict]:
    """The complete rows of the previous sweep.csv in DIR, by the index of the request with the same parameter
    values (compared as written in the table)."""
    path = directory / SWEEP_CSV
    if not path.is_file():
        return {}
    previous = _read_json(directory / SWEEP_JSON)
    if previous is not None:
        changed = [k for k in sorted(set(previous) | set(context)) if previous.get(k) != context.get(k)]
        if changed:
            raise ScenarioError("--resume", None, f"the sweep in {directory} was run with other options "
                                                  f"({', '.join(changed)} changed): run it without --resume")
    with open(path, encoding="utf-8", newline="") as f:
        reader = csv.reader(f)
        header = next(reader, [])
        raw = [dict(zip(header, line)) for line in reader]
    parsed = read_table(path)
    if "status" not in header:
        return {}
    swept = header[1:header.index("status")]
    by_key = {r.index: tuple(sorted((k, _key_text(_cell(v))) for k, v in r.parameters.items())) for r in requests}
    found: dict[tuple, dict] = {}
    for text, row in zip(raw, parsed):
        key = tuple(sorted((k, _key_text(text[k])) for k in swept))
        output = Path(text.get("output") or "")
        if row["status"] in REUSABLE and (output / "summary.json").is_file():
            found[key] = row
    reused = {}
    for request in requests:
        row = found.get(by_key[request.index])
        if row is not None:
            reused[request.index] = {**row, "run": request.index, **request.parameters,
                                     "error": row.get("error") or ""}
    return reused


def _key_text(text: str) -> str:
    """A parameter value as compared between two grids: numbers by value (55 = 55.0), the rest as written."""
    if text in ("True", "False"):
        return text
    try:
        return repr(float(text))
    except ValueError:
        return text


def _fresh_outputs(requests: Sequence[RunRequest], reused: dict[int, dict]) -> list[RunRequest]:
    """The runs to do get a directory no reused row has (a changed grid numbers the runs anew)."""
    taken = {str(Path(row["output"])) for row in reused.values()}
    out = []
    for request in requests:
        if request.index not in reused and str(Path(request.output_dir)) in taken:
            k = 2
            while f"{request.output_dir}-{k}" in taken:
                k += 1
            request = dataclasses.replace(request, output_dir=f"{request.output_dir}-{k}")
            taken.add(request.output_dir)
        out.append(request)
    return out


def _read_json(path: Path):
    import json
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _write_json_atomically(path: Path, data: dict) -> None:
    import json
    temporary = path.with_name(path.name + ".tmp")
    temporary.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    os.replace(temporary, path)


def predicted_k0_limits(scenario_file: Path, axes: Sequence[GridAxis], overrides: Sequence[str] = (),
                        slaves: int | None = None) -> dict[str, float]:
    """For a swept `<instance>.k0` of a Flex1 slave controller: the §7 stability limit in k0 that `tune`
    predicts with the scenario's other gains (drawn on the heat map). Empty when nothing applies."""
    swept_k0 = [a.reference for a in axes if a.reference.endswith(".k0")]
    if not swept_k0:
        return {}
    scenario = load_scenario(scenario_file)
    if slaves is not None:
        scenario.fleet.slaves = slaves
    try:
        tuned_instances = tune_scenario(scenario, overrides)
    except OrchestratorError:            # nothing to tune in this scenario: no line on the map
        return {}
    limits = {}
    for tuned in tuned_instances:
        if not isinstance(tuned.report, FlexReport) or tuned.report.k0_limit is None:
            continue
        for reference in swept_k0:
            base = reference.partition(".")[0]
            if tuned.instance == base or tuned.instance.rstrip("0123456789") == base:
                limits[reference] = min(limits.get(reference, math.inf), tuned.report.k0_limit)
    return limits


def _cancelled(request: RunRequest) -> dict:
    return {"run": request.index, **request.parameters, "status": "cancelled", "error": "not run",
            "output": request.output_dir}


def _pending(request: RunRequest) -> dict:
    return {"run": request.index, **request.parameters, "status": "pending", "error": "not finished yet",
            "output": request.output_dir}


def _execute(requests: Sequence[RunRequest], workers: int, scheduler: str | None, retries: int = 2):
    """Yield the rows as the runs finish (any order)."""
    if not requests:
        return
    import dask                                                      # dask on first use (start-up time)
    from distributed import Client, LocalCluster, as_completed
    if scheduler is None and workers < 1:
        raise ScenarioError("--workers", None, f"must be >= 1, got {workers}")
    cluster = None
    if scheduler is None:      # a worker dying while running a task: the task goes to another one, `retries` times
        with dask.config.set({"distributed.scheduler.allowed-failures": retries}):
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                                   dashboard_address=None, silence_logs=40)
    try:
        with Client(cluster if cluster is not None else scheduler) as client:
            futures = {client.submit(run_one, request, pure=False, retries=retries,
                                     key=f"sweep-run-{request.index}-{os.getpid()}"):
                       request for request in requests}
            for future in as_completed(futures):
                yield _row_of(future, futures[future])
    finally:
        if cluster is not None:
            cluster.close()


def _row_of(future, request: RunRequest) -> dict:
    """The worker's row, or a failed row when the task itself raised (a bug, a killed worker)."""
    if future.status == "finished":
        return future.result()
    error = future.exception()
    reason = f"{type(error).__name__}: {error}"
    if type(error).__name__ == "KilledWorker":
        reason = f"the run's worker process died every time it ran it (after the retries): {reason}"
    return {"run": request.index, **request.parameters, "status": FAILED, "error": " ".join(reason.split()),
            "output": request.output_dir}


# ---------------------------------------------------------------- outputs

def table_columns(rows: Sequence[dict], axes: Sequence[GridAxis]) -> list[str]:
    first = ["run", *(a.reference for a in axes), "status", "error"]
    metrics = sorted({k for row in rows for k in row if k not in first and k not in ("wall_time", "output")},
                     key=_column_order)
    return [*first, *metrics, "wall_time", "output"]


def _column_order(key: str):
    slave, _, rest = key.rpartition(".") if "." in key else ("", "", key)
    match = re.fullmatch(r"(\w+)\[(\d+)\]", rest)
    metric, joint = (match.group(1), int(match.group(2))) if match else (rest, 0)
    slave_number = int(re.sub(r"\D", "", slave) or 0)
    order = JOINT_METRICS.index(metric) if metric in JOINT_METRICS else len(JOINT_METRICS)
    return (slave_number, joint, order, key)


def write_table(path: Path, rows: Sequence[dict], axes: Sequence[GridAxis]) -> Path:
    """sweep.csv (written to a temporary name, then renamed); floats with repr (exact round trip)."""
    columns = table_columns(rows, axes)
    temporary = path.with_name(path.name + ".tmp")
    with open(temporary, "w", encoding="utf-8", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(columns)
        for row in rows:
            writer.writerow([_cell(row.get(c)) for c in columns])
    os.replace(temporary, path)
    return path


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def read_table(path: Path) -> list[dict]:
    """sweep.csv back as rows (numbers as floats, empty cells as None)."""
    with open(path, encoding="utf-8", newline="") as f:
        return [{k: _parse_cell(k, v) for k, v in row.items()} for row in csv.DictReader(f)]


def _parse_cell(key: str, text: str):
    if text == "":
        return None
    if key in ("status", "error", "output"):
        return text
    try:
        return int(text) if key == "run" else float(text)
    except ValueError:
        return text


def ultimate_error(row: dict) -> float | None:
    """Max |e| over the last half, worst joint (and slave): the value the heat map shows."""
    values = [v for k, v in row.items() if (k.startswith(ULTIMATE + "[")) and v is not None]
    return max(values) if values else None


def write_heatmap(path: Path, rows: Sequence[dict], axes: Sequence[GridAxis],
                  chosen: Sequence[str] | None = None, limits: dict[str, float] | None = None) -> Path | None:
    """Heat map of the ultimate error over two swept parameters (rows = second, columns = first)."""
    if chosen:
        by_name = {a.reference: a for a in axes}
        missing = [c for c in chosen if c not in by_name]
        if missing:
            raise ScenarioError("--heatmap", missing[0], f"not a swept parameter ({', '.join(by_name)})")
        x_axis, y_axis = by_name[chosen[0]], by_name[chosen[1]] if len(chosen) > 1 else None
    else:
        x_axis, y_axis = axes[0], axes[1] if len(axes) > 1 else None
    return draw_heatmap(path, rows, x_axis, y_axis, (limits or {}).get(x_axis.reference))


def heatmap_cells(rows: Sequence[dict], x_axis: GridAxis, y_axis: GridAxis | None):
    """(values, states): values[i, j] the worst ultimate error of the runs with y = y_i, x = x_j (over the
    other axes), states[i][j] 'ok', 'diverged' (any run of the cell diverged) or 'failed'/'cancelled'."""
    y_values = y_axis.values if y_axis is not None else (None,)
    values = np.full((len(y_values), len(x_axis.values)), np.nan)
    states = [[OK] * len(x_axis.values) for _ in y_values]
    for i, y in enumerate(y_values):
        for j, x in enumerate(x_axis.values):
            cell = [r for r in rows if r.get(x_axis.reference) == x and (y_axis is None or r.get(y_axis.reference) == y)]
            statuses = {r.get("status") for r in cell}
            if DIVERGED in statuses:
                states[i][j] = DIVERGED
            elif statuses - {OK}:
                states[i][j] = FAILED
            else:
                errors = [ultimate_error(r) for r in cell]
                values[i, j] = max((e for e in errors if e is not None), default=np.nan)
    return values, states


def _tick_position(values: Sequence[float], x: float) -> float | None:
    """Where x falls on the axis of ticks 0..len-1 (linear between neighbouring values), None outside."""
    for j in range(len(values) - 1):
        a, b = float(values[j]), float(values[j + 1])
        if min(a, b) <= x <= max(a, b) and a != b:
            return j + (x - a) / (b - a)
    return None


def draw_heatmap(path: Path, rows: Sequence[dict], x_axis: GridAxis, y_axis: GridAxis | None,
                 x_limit: float | None = None) -> Path:
    import matplotlib          # at the first plot (start-up time, as orchestrator/plots.py)
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm
    from matplotlib.patches import Patch
    values, states = heatmap_cells(rows, x_axis, y_axis)
    finite = values[np.isfinite(values) & (values > 0)]
    fig, ax = plt.subplots(figsize=(max(7.5, 0.7 * len(x_axis.values) + 2.5), max(3.0, 0.6 * len(values) + 2.0)))
    norm = LogNorm(vmin=finite.min(), vmax=max(finite.max(), finite.min() * 1.0001)) if finite.size else None
    image = ax.imshow(np.where(np.isfinite(values) & (values > 0), values, np.nan), origin="lower", aspect="auto",
                      cmap="viridis", norm=norm)
    if finite.size:
        fig.colorbar(image, ax=ax, label="max |e|, last half")
    for i, row_states in enumerate(states):
        for j, state in enumerate(row_states):
            if state == DIVERGED:
                ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, facecolor="#d62728", edgecolor="white",
                                           hatch="xx", linewidth=0.5))
            elif state == FAILED:
                ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, facecolor="#7f7f7f", edgecolor="white",
                                           hatch="..", linewidth=0.5))
            elif np.isfinite(values[i, j]):
                light = norm is not None and norm(values[i, j]) > 0.6
                ax.text(j, i, f"{values[i, j]:.3g}", ha="center", va="center", fontsize=7,
                        color="black" if light else "white")
    ax.set_xticks(range(len(x_axis.values)), [f"{v:g}" if not isinstance(v, bool) else str(v) for v in x_axis.values],
                  rotation=45 if len(x_axis.values) > 8 else 0)
    ax.set_xlabel(x_axis.reference)
    if y_axis is not None:
        ax.set_yticks(range(len(y_axis.values)), [f"{v:g}" if not isinstance(v, bool) else str(v) for v in y_axis.values])
        ax.set_ylabel(y_axis.reference)
    else:
        ax.set_yticks([])
    ax.set_title("Ultimate coordination error (max |e| over the last half, worst joint)")
    handles = [Patch(facecolor="#d62728", hatch="xx", edgecolor="white", label="diverged"),
               Patch(facecolor="#7f7f7f", hatch="..", edgecolor="white", label="failed")]
    position = _tick_position(x_axis.values, x_limit) if x_limit is not None else None
    if position is not None:
        handles.append(ax.axvline(position, color="black", linestyle="--", linewidth=1.5,
                                  label=f"stability limit predicted by tune: k0 = {x_limit:.4g}"))
    fig.legend(handles=handles, loc="lower right", ncol=len(handles), fontsize=8)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
