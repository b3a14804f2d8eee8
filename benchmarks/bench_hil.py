"""`make bench-hil` (a benchmark, not a test): flex1_hil and cft4_hil at 2 kHz in real time, each for --seconds
(default 60) inside a loopback-only network namespace, once on the machine as it is and once with one CPU-bound
process running beside it. Prints, per run and node, the deadline misses (fraction), period jitter p99, work per
point p50/p99 and the frame latency p99 per route, whether SCHED_FIFO and mlockall were granted, and the load
average before the run; writes everything to benchmarks/results_hil.json. Issue 13's targets: misses <= 0.1 %,
jitter p99 <= 50 us, latency p99 <= one period (idle); misses <= 1 % beside a CPU-bound process.

    .venv/bin/python benchmarks/bench_hil.py [--seconds S] [--scenarios flex1_hil cft4_hil]
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SETUP = "ip link set lo up && ip route add 224.0.0.0/4 dev lo"
HOG = "while True: pass"


def run_hil(scenario: str, seconds: float, out: Path) -> dict:
    command = (f"{SETUP} && test \"$(ip -o link show | wc -l)\" -eq 1 && exec {sys.executable} -m orchestrator hil "
               f"{ROOT / 'scenarios' / (scenario + '.toml')} --stop-time {seconds} --no-plots --output {out}")
    done = subprocess.run(["unshare", "--net", "sh", "-c", command], capture_output=True, text=True, cwd=ROOT,
                          timeout=4 * seconds + 120)
    if done.returncode != 0:
        return {"error": (done.stderr or done.stdout).strip().splitlines()[-1:]}
    return json.loads((out / "summary.json").read_text())


def report(summary: dict, step: float) -> dict:
    if "error" in summary:
        return summary
    nodes = {}
    for node in summary["hil"]["nodes"]:
        t = node["timing"]
        nodes[f"node{node['node']}"] = {
            "missed_fraction": t["missed_fraction"], "jitter_p99_us": t["period_jitter"]["p99_us"],
            "work_p50_us": t["work"]["p50_us"], "work_p99_us": t["work"]["p99_us"],
            "sched_fifo": t["realtime"].get("sched_fifo"), "mlockall": t["realtime"].get("mlockall")}
    latency = {route: {"p50_us": v["p50_us"], "p99_us": v["p99_us"], "p99_over_period": v["p99_us"] / (step * 1e6)}
               for route, v in summary["hil"]["frame_latency"].items()}
    return {"nodes": nodes, "frame_latency": latency}


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--scenarios", nargs="+", default=["flex1_hil", "cft4_hil"])
    args = parser.parse_args(argv)
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        print("bench-hil needs unshare and ip (iproute2)", file=sys.stderr)
        return {}
    results = {}
    for condition in ("as is", "one CPU-bound process beside"):
        for scenario in args.scenarios:
            hog = subprocess.Popen([sys.executable, "-c", HOG]) if condition != "as is" else None
            try:
                load = os.getloadavg()
                with tempfile.TemporaryDirectory() as out:
                    summary = run_hil(scenario, args.seconds, Path(out) / "hil")
            finally:
                if hog is not None:
                    hog.kill()
                    hog.wait()
            key = f"{scenario}, {condition}"
            results[key] = {"load_average_before": load, **report(summary, 0.0005)}
            print(key, json.dumps(results[key], indent=1))
            time.sleep(1.0)
    (ROOT / "benchmarks" / "results_hil.json").write_text(json.dumps(results, indent=1), encoding="utf-8")
    return results


if __name__ == "__main__":
    main()
