"""CPU time per communication step of a scenario's FMUs stepped by the plain C loop (build/bench/c_loop,
`make c-loop`; no Python in the loop), for the FMUs of one or more checkouts: user CPU time of the c_loop process
(less sensitive to a loaded machine than wall time), best of R runs, the checkouts alternating.

    python benchmarks/loop_cost.py --stop-time 5 --checkout . --checkout OTHER flex2 panda   # a table; not a test
"""
from __future__ import annotations

import argparse
import pathlib
import resource
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from benchmarks.engines import C_LOOP, c_loop_plan  # noqa: E402
from orchestrator.scenario import load_scenario  # noqa: E402


def cpu_per_step(checkout: pathlib.Path, name: str, stop_time: float, directory: pathlib.Path) -> float:
    scenario = load_scenario(checkout / "scenarios" / f"{name}.toml")
    scenario.stop_time = stop_time
    plan = c_loop_plan(stop_time, directory, scenario, recorded=())
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_utime
    subprocess.run([str(C_LOOP), str(plan), str(directory / "rows.bin")], check=True, capture_output=True)
    return (resource.getrusage(resource.RUSAGE_CHILDREN).ru_utime - before) / round(stop_time / scenario.step) * 1e6


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--checkout", type=pathlib.Path, action="append", required=True)
    p.add_argument("--stop-time", type=float, default=5.0)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("scenarios", nargs="+")
    a = p.parse_args()
    print("| scenario | " + " | ".join(f"{c} [us/step]" for c in a.checkout) + " |")
    print("|---|" + "---|" * len(a.checkout))
    for name in a.scenarios:
        best = [float("inf")] * len(a.checkout)
        for _ in range(a.repeat):
            for k, checkout in enumerate(a.checkout):
                with tempfile.TemporaryDirectory() as tmp:
                    best[k] = min(best[k], cpu_per_step(checkout.resolve(), name, a.stop_time, pathlib.Path(tmp)))
        print(f"| {name} | " + " | ".join(f"{b:.2f}" for b in best) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
