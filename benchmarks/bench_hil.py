"""`make bench-hil` (a benchmark, not a test): flex1_hil and cft4_hil at 2 kHz in real time, each for --seconds
(default 60) inside a loopback-only network namespace, once on the machine as it is and once with one CPU-bound
process running beside it. Prints, per run and node, the deadline misses (fraction), period jitter p99, work per
point p50/p99 and the frame latency p99 per route, whether SCHED_FIFO and mlockall were granted, and the load
average before the run; writes everything to benchmarks/results_hil.json. Issue 13's targets: misses <= 0.1 %,
jitter p99 <= 50 us, latency p99 <= one period (idle); misses <= 1 % beside a CPU-bound process.
First, for each condition, the floor of the machine: a bare C loop sleeping to the same absolute 0.5 ms deadlines
(build/bench/sleep_floor, `make bench-hil` builds it) and its jitter; the hil nodes cannot wake better than that.
At the end a table: per run and node the hot path (native = can_node.c, or python), misses, jitter p99, and the
frame latency p99 of the routes the node receives, in periods. `--python` runs the nodes' Python path instead
(ROBOSYNC_HIL_HOT_PATH=python), for comparison.

    .venv/bin/python benchmarks/bench_hil.py [--seconds S] [--scenarios flex1_hil cft4_hil] [--python]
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


FLOOR = ROOT / "build" / "bench" / "sleep_floor"
PERIOD = 0.0005
TARGETS = "targets: misses <= 0.1 % (<= 1 % beside a CPU hog), jitter p99 <= 50 us, latency p99 <= 1 period"


def run_hil(scenario: str, seconds: float, out: Path, python: bool = False) -> dict:
    command = (f"{SETUP} && test \"$(ip -o link show | wc -l)\" -eq 1 && exec {sys.executable} -m orchestrator hil "
               f"{ROOT / 'scenarios' / (scenario + '.toml')} --stop-time {seconds} --no-plots --output {out}")
    env = dict(os.environ, **({"ROBOSYNC_HIL_HOT_PATH": "python"} if python else {}))
    done = subprocess.run(["unshare", "--net", "sh", "-c", command], capture_output=True, text=True, cwd=ROOT,
                          timeout=4 * seconds + 120, env=env)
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
            "sched_fifo": t["realtime"].get("sched_fifo"), "mlockall": t["realtime"].get("mlockall"),
            "hot_path": t.get("hot_path", "python"), "instances": node["instances"]}
    latency = {route: {"p50_us": v["p50_us"], "p99_us": v["p99_us"], "p99_over_period": v["p99_us"] / (step * 1e6)}
               for route, v in summary["hil"]["frame_latency"].items()}
    return {"nodes": nodes, "frame_latency": latency}


def floor(seconds: float) -> dict:
    """Two bare C clock_nanosleep loops at the same period side by side, as the two nodes run (the machine's
    timer wake-up with no work at all); the worse of the two."""
    if not FLOOR.is_file():
        return {"error": f"{FLOOR.relative_to(ROOT)} not built (make bench-hil builds it)"}
    loops = [subprocess.Popen([str(FLOOR), str(seconds), str(int(PERIOD * 1e6))], stdout=subprocess.PIPE, text=True)
             for _ in range(2)]
    outputs = [loop.communicate(timeout=seconds + 60)[0] for loop in loops]
    if any(loop.returncode != 0 for loop in loops):
        return {"error": "sleep_floor failed"}
    both = [json.loads(text) for text in outputs]
    return max(both, key=lambda f: f["jitter_p99_us"]) | {"both": both}


def _receiving_routes(scenario: str) -> dict[str, set[str]]:
    """Route name -> instances at its destination (to put each route's latency on its receiving node's line)."""
    import tomllib
    table = tomllib.loads((ROOT / "scenarios" / f"{scenario}.toml").read_text(encoding="utf-8"))
    return {r["name"]: {d.split(".", 1)[0] for d in r["destinations"]} for r in table["can"]["route"]}


def table(results: dict) -> str:
    lines = [TARGETS, f"{'run':44} {'node':6} {'path':7} {'misses':>8} {'jit p99':>9} {'latency p99 (periods)':<36}"
             f" load"]
    for key, r in results.items():
        load = "{:.2f}".format(r["load_average_before"][0])
        if "floor" in key:
            f = r.get("floor", {})
            lines.append(f"{key:44} {'-':6} {'C':7} {100 * f.get('later_than_one_period', float('nan')):7.3f}% "
                         f"{f.get('jitter_p99_us', float('nan')):7.1f}us {'(2 bare clock_nanosleep loops)':36} {load}")
            continue
        if "error" in r:
            lines.append(f"{key:44} error: {r['error']}")
            continue
        routes = _receiving_routes(key.split(",")[0])
        for name, node in r["nodes"].items():
            here = [f"{route} {v['p99_over_period']:.2f}" for route, v in r["frame_latency"].items()
                    if routes.get(route, set()) & set(node["instances"])]
            path = "native" if node["hot_path"] == "native" else "python"
            lines.append(f"{key:44} {name:6} {path:7} {100 * node['missed_fraction']:7.3f}% "
                         f"{node['jitter_p99_us']:7.1f}us {', '.join(here):36} {load}")
    return "\n".join(lines)


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--scenarios", nargs="+", default=["flex1_hil", "cft4_hil"])
    parser.add_argument("--python", action="store_true", help="the nodes' Python path (ROBOSYNC_HIL_HOT_PATH=python)")
    args = parser.parse_args(argv)
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        print("bench-hil needs unshare and ip (iproute2)", file=sys.stderr)
        return {}
    results = {}
    for condition in ("as is", "one CPU-bound process beside"):
        for scenario in ["floor"] + args.scenarios:
            hog = subprocess.Popen([sys.executable, "-c", HOG]) if condition != "as is" else None
            try:
                load = os.getloadavg()
                if scenario == "floor":
                    entry = {"floor": floor(min(args.seconds, 15.0))}
                else:
                    with tempfile.TemporaryDirectory() as out:
                        entry = report(run_hil(scenario, args.seconds, Path(out) / "hil", args.python), PERIOD)
            finally:
                if hog is not None:
                    hog.kill()
                    hog.wait()
            key = f"{scenario}, {condition}"
            results[key] = {"load_average_before": load, **entry}
            print(key, json.dumps(results[key], indent=1), flush=True)
            time.sleep(1.0)
    (ROOT / "benchmarks" / "results_hil.json").write_text(json.dumps(results, indent=1), encoding="utf-8")
    print(table(results))
    return results


if __name__ == "__main__":
    main()
