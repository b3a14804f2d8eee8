"""Parallel stepping (issue 24, item 3): a flex1 fleet stepped by the native loop on 1 thread and on T threads.

    .venv/bin/python benchmarks/bench_threads.py [--slaves 16] [--stop-time 5] [--repeat 5] [--threads 2]
                                                [--spin-ns 50000 ...] [--output FILE]

One process per run (benchmarks/engines.py orchestrator-native --slaves N --threads T), sequential, threaded
(adaptive, the default: threads where the probe finds them faster) and threaded at every point,
runs alternating, so that a change in the machine's load hits both. Per run: the stepping loop's wall time
(end of initialization to the end of the run), the process's CPU time (every thread) and the load average
before it. Prints per variant the best and the median, the ratio threaded / sequential of both, and whether the
recorded rows are identical (they must be: the goal is speed at the same results). Goal (issue 24):
N = 16 (33 FMUs) on 2 threads <= 0.6 x the sequential loop on 2 cores.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from run_all import run_engine  # noqa: E402

GOAL = 0.6


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--slaves", type=int, default=16)
    parser.add_argument("--stop-time", type=float, default=5.0)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--spin-ns", type=int, nargs="*", default=[],
                        help="also the threaded runs with these spin times of the pool (pool.c)")
    parser.add_argument("--output", type=Path, default=None, help="the measurements as JSON")
    args = parser.parse_args(argv)
    t = str(args.threads)
    variants = {"sequential": ["--threads", "1"], f"threads={t}": ["--threads", t],
                f"threads={t}, every point": ["--threads", t, "--always-threads"]}
    for spin in args.spin_ns:
        variants[f"threads={t}, every point, spin {spin} ns"] = ["--threads", t, "--always-threads", "--spin-ns",
                                                                 str(spin)]
    runs: dict[str, list[dict]] = {key: [] for key in variants}
    identical = True
    with tempfile.TemporaryDirectory() as tmp:
        directory = Path(tmp)
        reference = None
        for r in range(args.repeat):
            for i, (key, extra) in enumerate(variants.items()):
                load = os.getloadavg()[0]
                measured, rows = run_engine("orchestrator-native", args.stop_time, directory, f"t{i}-{r}",
                                            args.slaves, tuple(extra))
                measured["load_before"] = load
                runs[key].append(measured)
                if reference is None:
                    reference = rows
                identical &= bool(np.array_equal(rows, reference))
    report = {"slaves": args.slaves, "fmus": 1 + 2 * args.slaves, "stop_time": args.stop_time,
              "cores": len(os.sched_getaffinity(0)), "identical_rows": identical, "goal": GOAL, "variants": {}}
    base = None
    print(f"flex1 fleet N={args.slaves} ({1 + 2 * args.slaves} FMUs), {args.stop_time:g} s, {args.repeat} runs "
          f"each, {report['cores']} cores; rows identical: {identical}")
    print(f"{'variant':40s} {'threads':>7s} {'on threads':>10s} {'loop best':>10s} {'median':>8s} {'cpu median':>10s} "
          f"{'us/step':>8s} {'ratio':>6s} {'load':>5s}")
    for key, measured in runs.items():
        loops = [m["loop_s"] for m in measured]
        cpus = [m["cpu_s"] for m in measured]
        entry = {"threads": measured[0]["threads"], "steps_on_threads": [m["steps_on_threads"] for m in measured],
                 "loop_best_s": min(loops), "loop_median_s": statistics.median(loops),
                 "cpu_median_s": statistics.median(cpus), "steps": measured[0]["steps"],
                 "load_before": [m["load_before"] for m in measured], "loop_s": loops, "cpu_s": cpus}
        if base is None:
            base = entry
        entry["ratio_best"] = entry["loop_best_s"] / base["loop_best_s"]
        entry["ratio_median"] = entry["loop_median_s"] / base["loop_median_s"]
        report["variants"][key] = entry
        share = statistics.mean(entry["steps_on_threads"]) / entry["steps"]
        print(f"{key:40s} {entry['threads']:7d} {100 * share:9.0f}% {entry['loop_best_s']:9.3f}s {entry['loop_median_s']:7.3f}s "
              f"{entry['cpu_median_s']:9.3f}s {1e6 * entry['loop_best_s'] / entry['steps']:8.1f} "
              f"{entry['ratio_best']:6.2f} {statistics.mean(entry['load_before']):5.1f}")
    threaded = report["variants"][f"threads={args.threads}"]
    print(f"goal: threaded / sequential <= {GOAL} (best of runs): {threaded['ratio_best']:.2f} "
          f"({'met' if threaded['ratio_best'] <= GOAL else 'missed'})")
    if args.output is not None:
        args.output.write_text(json.dumps(report, indent=1) + "\n")
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())
