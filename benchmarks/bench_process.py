"""`orchestrator run SCENARIO` as a whole process (imports, unpacking, the run, results.csv, summary, plots), for
one or more checkouts, the checkouts alternating run by run so that a change in the machine's load hits each.

    .venv/bin/python benchmarks/bench_process.py --checkout OLD --checkout . [--scenario flex2] [--repeat 5]
                                                 [--plots] [--write-bytecode]

Each run: `python -m orchestrator run scenarios/<scenario>.toml --no-progress [--no-plots]` in the checkout (its
own package first on sys.path, this interpreter and its packages), output in a temporary directory. Per run the
wall time, the CPU time (user + system of the process and its threads: less sensitive to a loaded machine) and
the load average before it; per checkout the best and the median, and the ratio to the first checkout.
`--write-bytecode`: Python writes and reads its __pycache__ (without it the environment decides, e.g.
PYTHONDONTWRITEBYTECODE); one unmeasured run per checkout first. Issue 24 goal (flex2, no plots): the whole
process <= 0.5 x e18361d's on the same machine. Not a test (timings).
"""
from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def run_once(checkout: Path, scenario: str, plots: bool, output: Path, env: dict) -> dict:
    command = [sys.executable, "-m", "orchestrator", "run", f"scenarios/{scenario}.toml", "--no-progress",
               "--output", str(output)] + ([] if plots else ["--no-plots"])
    load = os.getloadavg()[0]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    proc = subprocess.run(command, cwd=checkout, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"{checkout}: {' '.join(command)} failed:\n{proc.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall": wall, "cpu": cpu, "load": load}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkout", type=Path, action="append", required=True,
                        help="a checkout with its FMUs and native library built (repeat; the first is the base)")
    parser.add_argument("--scenario", default="flex2")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--plots", action="store_true", help="write the plots too (default: --no-plots)")
    parser.add_argument("--write-bytecode", action="store_true")
    args = parser.parse_args(argv)
    env = dict(os.environ)
    if args.write_bytecode:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
    checkouts = [c.resolve() for c in args.checkout]
    runs: dict[Path, list[dict]] = {c: [] for c in checkouts}
    with tempfile.TemporaryDirectory() as tmp:
        if args.write_bytecode:
            for c in checkouts:
                run_once(c, args.scenario, args.plots, Path(tmp) / "warm", env)
        for r in range(args.repeat):
            for i, c in enumerate(checkouts):
                runs[c].append(run_once(c, args.scenario, args.plots, Path(tmp) / f"{i}-{r}", env))
    print(f"{args.scenario}, {'with' if args.plots else 'no'} plots, {args.repeat} runs each, checkouts "
          f"alternating, bytecode {'written' if args.write_bytecode else 'as the environment says'}")
    print(f"{'checkout':40s} {'wall best':>9s} {'median':>7s} {'cpu best':>9s} {'median':>7s} {'/ first':>8s} "
          f"{'cpu /':>6s} {'load':>5s}")
    base = None
    for c, measured in runs.items():
        walls, cpus = [m["wall"] for m in measured], [m["cpu"] for m in measured]
        entry = (min(walls), statistics.median(walls), min(cpus), statistics.median(cpus))
        base = base or entry
        print(f"{str(c)[-40:]:40s} {entry[0]:8.3f}s {entry[1]:6.3f}s {entry[2]:8.3f}s {entry[3]:6.3f}s "
              f"{entry[0] / base[0]:8.2f} {entry[2] / base[2]:6.2f} "
              f"{statistics.mean(m['load'] for m in measured):5.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
