"""Recording cost at scale: the flex1 scenario over --stop-time (default 1200 s), whole `orchestrator run`
processes, its default recording (18 signals every 1 ms) against 4 signals every 10 ms.

    .venv/bin/python benchmarks/bench_recording.py [--stop-time 1200] [--long-stop-time 12000] [--repeat 1]

Prints wall time and peak memory (ru_maxrss of the child) of both runs, their ratio (target <= 2.5), the
recording cost per value, and the peak memory of the default run at --long-stop-time (bounded: the in-memory
copy is decimated, CSV streamed); writes benchmarks/recording.json.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
SCENARIO = ROOT / "scenarios" / "flex1.toml"
FOUR = '["master.q", "slave.q", "controller.e", "controller.tau"]'


def run(stop_time: float, extra: list[str]) -> dict:
    with tempfile.TemporaryDirectory(prefix="bench-recording-") as directory:
        command = [sys.executable, "-m", "orchestrator", "run", str(SCENARIO), "--stop-time", repr(stop_time),
                   "--output", str(Path(directory) / "out"), "--no-progress", *extra]
        started = time.perf_counter()
        done = subprocess.run([sys.executable, "-c", MEASURE, *command], capture_output=True, text=True, cwd=ROOT)
        wall = time.perf_counter() - started
        if done.returncode != 0:
            raise SystemExit(f"orchestrator run failed: {done.stderr.strip()}")
        peak_kb = int(done.stdout.strip().splitlines()[-1])
        size = (Path(directory) / "out" / "results.csv").stat().st_size
    return {"wall_s": wall, "peak_rss_mb": peak_kb / 1024, "csv_mb": size / 1e6}


# a fresh parent per run, so ru_maxrss of its children is that run's peak memory
MEASURE = ("import resource, subprocess, sys; done = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL); "
           "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss); sys.exit(done.returncode)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop-time", type=float, default=1200.0)
    parser.add_argument("--long-stop-time", type=float, default=12000.0)
    parser.add_argument("--repeat", type=int, default=1)
    args = parser.parse_args()
    step = 0.0005
    default = min((run(args.stop_time, []) for _ in range(args.repeat)), key=lambda r: r["wall_s"])
    four = min((run(args.stop_time, ["--set", f"recording.variables={FOUR}", "--set", "recording.interval=0.01"])
                for _ in range(args.repeat)), key=lambda r: r["wall_s"])
    values_default = (args.stop_time / 0.001 + 1) * 18
    values_four = (args.stop_time / 0.01 + 1) * 4
    result = {"stop_time": args.stop_time, "steps": round(args.stop_time / step), "default_18_at_1ms": default,
              "four_at_10ms": four, "ratio": default["wall_s"] / four["wall_s"],
              "recording_cost_per_value_ns": 1e9 * (default["wall_s"] - four["wall_s"]) / (values_default - values_four)}
    if args.long_stop_time > 0:
        result["long_run"] = {"stop_time": args.long_stop_time, **run(args.long_stop_time, [])}
    print(json.dumps(result, indent=2))
    (HERE / "recording.json").write_text(json.dumps(result, indent=2) + "\n")
    print(f"ratio default / 4-signals = {result['ratio']:.2f} (target <= 2.5)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
