"""`make bench`: the flex1 system (three FMI 2 FMUs, 0.5 ms step, 300 s, four outputs recorded every 10 ms)
in every engine, one process per run, one after the other; then one master with N slaves.

    .venv/bin/python benchmarks/run_all.py [--stop-time 300] [--repeat 3] [--fleet-stop-time 5] [--fleet-repeat 3]
                                           [--output FILE] [--strict]

Per engine: wall time (best of --repeat runs), microseconds per communication step, peak memory (VmHWM of the
process doing the work) and the ratio to the orchestrator's native path; every engine's trajectory is checked
against the orchestrator's (Gauss-Seidel engines bit for bit; ecospy and libcosimpy, which use a Jacobi-like
fixed-step algorithm, against the orchestrator's Jacobi run). Then the cost per step for N = 1, 4, 16, 64
slaves (stepping loop only, best of --fleet-repeat) with a linear fit. Prints the tables, writes benchmarks/results.json; exits 1 if an engine fails or a
trajectory differs (targets missed are reported, and fail the run only with --strict).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from engines import RECORDED  # noqa: E402

REFERENCE = "orchestrator-native"
PEERS = ("ecospy", "libcosimpy")
ENGINES = ("orchestrator-python", "orchestrator-native", "orchestrator-native-jacobi", "ecospy", "libcosimpy",
           "c-loop")
ALGORITHM = {"orchestrator-python": "Gauss-Seidel", "orchestrator-native": "Gauss-Seidel",
             "orchestrator-native-jacobi": "Jacobi", "ecospy": "ecos fixed step (Jacobi-like)",
             "libcosimpy": "libcosim fixed step (Jacobi)", "c-loop": "Gauss-Seidel"}
FLEET = (1, 4, 16, 64)
STATE_TOLERANCE = 1e-9        # |difference| allowed between engines that order the same work differently
LINEAR_TOLERANCE = 0.10       # largest |residual| / cost of the linear fit in N


class EngineFailed(Exception):
    pass


def run_engine(engine: str, stop_time: float, directory: Path, tag: str, slaves: int = 1,
               extra: tuple[str, ...] = ()) -> tuple[dict, np.ndarray]:
    output = directory / f"{tag}.npy"
    command = [sys.executable, str(HERE / "engines.py"), engine, str(output), "--stop-time", repr(stop_time),
               "--slaves", str(slaves), *extra]
    proc = subprocess.run(command, capture_output=True, text=True, timeout=900)
    if proc.returncode != 0:
        lines = [line for line in proc.stderr.splitlines() if "error" in line.lower()] or proc.stderr.splitlines()
        raise EngineFailed(f"{engine} (N={slaves}) exited {proc.returncode}: {lines[-1] if lines else ''}")
    return json.loads(proc.stdout.strip().splitlines()[-1]), np.load(output)


def best_of(engine: str, stop_time: float, repeat: int, directory: Path) -> tuple[dict, np.ndarray]:
    runs = []
    for i in range(repeat):
        measured, rows = run_engine(engine, stop_time, directory, f"{engine}-{i}")
        runs.append(measured)
        if i == 0:
            first_rows = rows
    best = dict(min(runs, key=lambda m: m["wall_s"]))
    best["all_wall_s"] = [m["wall_s"] for m in runs]
    best["peak_rss_kb"] = max(m["peak_rss_kb"] for m in runs)
    best["us_per_step"] = 1e6 * best["wall_s"] / best["steps"]
    return best, first_rows


# ---------------------------------------------------------------- trajectories

def compare(rows: np.ndarray, reference: np.ndarray, first_row: int = 0) -> dict:
    """Max |difference| per recorded column (rows from first_row)."""
    if rows.shape != reference.shape:
        return {"same_shape": False}
    difference = np.abs(rows[first_row:] - reference[first_row:])
    return {"same_shape": True, "identical": bool(np.array_equal(rows[first_row:], reference[first_row:])),
            "max_abs_difference": {name: float(difference[:, 1 + i].max()) for i, name in enumerate(RECORDED)},
            "time_max_abs_difference": float(difference[:, 0].max())}


def trajectory_checks(rows: dict[str, np.ndarray]) -> dict:
    """Which engine must agree with which reference, and how closely."""
    checks = {}
    for engine in ("orchestrator-python", "c-loop"):            # the same Gauss-Seidel work: bit for bit
        result = compare(rows[engine], rows[REFERENCE])
        result.update(reference=REFERENCE, rule="identical arrays", ok=result.get("identical", False))
        checks[engine] = result
    jacobi = rows["orchestrator-native-jacobi"]
    result = compare(rows["libcosimpy"], jacobi, first_row=1)    # libcosim initializes inside its first step
    result.update(reference="orchestrator-native-jacobi", rule=f"every column within {STATE_TOLERANCE:g} from t=10 ms",
                  ok=result["same_shape"] and max(result["max_abs_difference"].values()) <= STATE_TOLERANCE)
    checks["libcosimpy"] = result
    result = compare(rows["ecospy"], jacobi)
    states = ("master.q[1]", "slave.q[1]")
    result.update(reference="orchestrator-native-jacobi",
                  rule=f"states {', '.join(states)} within {STATE_TOLERANCE:g} (ecos reads the controller's "
                       "feedthrough outputs after its inputs are updated, the orchestrator's Jacobi before)",
                  ok=result["same_shape"] and max(result["max_abs_difference"][s] for s in states) <= STATE_TOLERANCE)
    checks["ecospy"] = result
    result = compare(jacobi, rows[REFERENCE])
    result.update(reference=REFERENCE, rule="differs from Gauss-Seidel (a check that the comparison can tell "
                                             "orderings apart)",
                  ok=result["same_shape"] and result["max_abs_difference"]["slave.q[1]"] > 1e3 * STATE_TOLERANCE)
    checks["orchestrator-native-jacobi"] = result
    return checks


# ---------------------------------------------------------------- N slaves

FLEET_VARIANTS = {"native": ("orchestrator-native", ()), "python": ("orchestrator-python", ())}


def fleet(stop_time: float, repeat: int, directory: Path) -> dict:
    points = {key: [] for key in FLEET_VARIANTS}
    identical = []
    for n in FLEET:
        runs = {}
        for i, (key, (engine, extra)) in enumerate(FLEET_VARIANTS.items()):
            tries = [run_engine(engine, stop_time, directory, f"fleet-{i}-{n}-{r}", n, extra) for r in range(repeat)]
            runs[key] = min(tries, key=lambda t: t[0]["loop_s"])
        reference = runs["native"][1]
        identical.append(all(bool(np.array_equal(rows, reference)) for _, rows in runs.values()))
        for key, (measured, _) in runs.items():
            points[key].append({"slaves": n, "fmus": 1 + 2 * n, "wall_s": measured["wall_s"],
                                "loop_s": measured["loop_s"], "steps": measured["steps"],
                                "us_per_step": 1e6 * measured["loop_s"] / measured["steps"],
                                "peak_rss_kb": measured["peak_rss_kb"], "recorded_columns": measured["columns"]})
    return {"stop_time": stop_time, "identical_native_python": identical, "cost": "stepping loop only "
            "(from the end of initialization to the end of the run), per communication step",
            **{key: {"points": p, "fit": linear_fit(p)} for key, p in points.items()}}


def linear_fit(points: list[dict]) -> dict:
    """cost = a + b N by least squares on the relative residuals (weights 1/cost: N spans 1..64, so an
    unweighted fit would only see N = 64); linear if no point is off the line by more than LINEAR_TOLERANCE."""
    n = np.array([p["slaves"] for p in points], dtype=float)
    cost = np.array([p["us_per_step"] for p in points])
    slope, intercept = np.polyfit(n, cost, 1, w=1.0 / cost)
    residual = cost - (intercept + slope * n)
    r2 = 1.0 - float(np.sum(residual ** 2) / np.sum((cost - cost.mean()) ** 2))
    relative = np.abs(residual) / cost
    return {"model": "us_per_step = a + b * N (weights 1/cost)", "a_us": float(intercept), "b_us_per_slave": float(slope),
            "residual_us": [float(r) for r in residual], "max_relative_residual": float(relative.max()),
            "r_squared": r2, "linear": bool(relative.max() <= LINEAR_TOLERANCE)}


# ---------------------------------------------------------------- report

def targets(engines: dict) -> list[dict]:
    native = engines[REFERENCE]["us_per_step"]
    fastest_peer = min(PEERS, key=lambda e: engines[e]["us_per_step"])
    c_floor = engines["c-loop"]["us_per_step"]
    python = engines["orchestrator-python"]["us_per_step"]
    return [
        {"target": f"native path at most as slow as the fastest peer ({fastest_peer})",
         "value": native / engines[fastest_peer]["us_per_step"], "limit": 1.0},
        {"target": "native path within 2x of the plain C loop", "value": native / c_floor, "limit": 2.0},
        {"target": "Python-stepped path, us per communication step", "value": python, "limit": 15.0},
        {"target": "native / ecospy, both with their default threads (issue 24)",
         "value": native / engines["ecospy"]["us_per_step"], "limit": 0.5},
    ]


def print_tables(report: dict) -> None:
    engines = report["engines"]
    native = engines[REFERENCE]["us_per_step"]
    print(f"\nflex1: 3 FMI 2 FMUs, step {report['step']} s, {report['stop_time']:g} s simulated "
          f"({engines[REFERENCE]['steps']} steps), {len(RECORDED)} outputs every 10 ms; best of {report['repeat']}")
    print(f"{'engine':<28}{'algorithm':<32}{'wall s':>9}{'cpu s':>8}{'threads':>8}{'us/step':>10}{'peak MB':>10}"
          f"{'/native':>9}  trajectory")
    for name, m in engines.items():
        check = report["trajectories"].get(name)
        verdict = "reference" if check is None else ("same" if check["ok"] else "DIFFERENT")
        cpu = f"{m['cpu_s']:.3f}" if "cpu_s" in m else "-"
        print(f"{name:<28}{ALGORITHM[name]:<32}{m['wall_s']:>9.3f}{cpu:>8}{str(m.get('threads', '-')):>8}"
              f"{m['us_per_step']:>10.3f}{m['peak_rss_kb'] / 1024:>10.1f}{m['us_per_step'] / native:>9.2f}  {verdict}")
    print(f"load average before / after: {report['load_before']:.2f} / {report['load_after']:.2f}")
    print("\ntargets:")
    for t in report["targets"]:
        print(f"  {t['target']}: {t['value']:.3g} (limit {t['limit']:g}) {'met' if t['met'] else 'MISSED'}")
    if "fleet" in report:
        f = report["fleet"]
        print(f"\none master, N slaves ({f['stop_time']:g} s simulated), us per communication step:")
        print(f"{'N':>4}{'FMUs':>6}{'native':>10}{'python':>10}  same trajectory")
        for a, b, same in zip(f["native"]["points"], f["python"]["points"], f["identical_native_python"]):
            print(f"{a['slaves']:>4}{a['fmus']:>6}{a['us_per_step']:>10.2f}{b['us_per_step']:>10.2f}  {same}")
        for key in FLEET_VARIANTS:
            fit = f[key]["fit"]
            print(f"  {key}: {fit['a_us']:.3f} + {fit['b_us_per_slave']:.3f} * N us/step, residuals "
                  f"{', '.join(f'{r:+.3f}' for r in fit['residual_us'])} us (max {100 * fit['max_relative_residual']:.1f}%"
                  f" of the cost), R^2 = {fit['r_squared']:.5f}: {'linear' if fit['linear'] else 'NOT LINEAR'}")
    print(f"\nbenchmark wall time {report['benchmark_wall_s']:.0f} s; results: {report['output']}")


def machine() -> dict:
    cpu = ""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        cpu = next((line.split(":", 1)[1].strip() for line in cpuinfo.read_text().splitlines()
                    if line.startswith("model name")), "")
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(), "system": platform.platform()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="the engines' benchmark (make bench)")
    parser.add_argument("--stop-time", type=float, default=300.0)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--fleet-stop-time", type=float, default=5.0, help="0: skip the N-slave runs")
    parser.add_argument("--fleet-repeat", type=int, default=3)
    parser.add_argument("--output", type=Path, default=HERE / "results.json")
    parser.add_argument("--strict", action="store_true", help="exit 1 when a target is missed")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    report = {"stop_time": args.stop_time, "step": 0.0005, "record_interval": 0.01, "recorded": list(RECORDED),
              "repeat": args.repeat, "machine": machine(), "date": time.strftime("%Y-%m-%d %H:%M:%S"),
              "load_before": os.getloadavg()[0]}
    try:
        with tempfile.TemporaryDirectory() as tmp:
            rows, engines = {}, {}
            for engine in ENGINES:
                print(f"running {engine} ...", file=sys.stderr, flush=True)
                engines[engine], rows[engine] = best_of(engine, args.stop_time, args.repeat, Path(tmp))
            report["engines"] = engines
            report["trajectories"] = trajectory_checks(rows)
            if args.fleet_stop_time > 0:
                print("running one master with N slaves ...", file=sys.stderr, flush=True)
                report["fleet"] = fleet(args.fleet_stop_time, args.fleet_repeat, Path(tmp))
    except EngineFailed as e:
        print(f"bench: error: {e}", file=sys.stderr)
        return 1
    report["targets"] = [dict(t, met=t["value"] <= t["limit"]) for t in targets(report["engines"])]
    report["benchmark_wall_s"] = time.perf_counter() - started
    report["load_after"] = os.getloadavg()[0]
    report["output"] = os.path.relpath(args.output)
    args.output.write_text(json.dumps(report, indent=2) + "\n")
    print_tables(report)
    wrong = [name for name, check in report["trajectories"].items() if not check["ok"]]
    if "fleet" in report and not all(report["fleet"]["identical_native_python"]):
        wrong.append("fleet native != python")
    if wrong:
        print(f"bench: error: trajectories differ: {', '.join(wrong)}", file=sys.stderr)
        return 1
    if args.strict and not all(t["met"] for t in report["targets"]):
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
