"""Cost per communication step of the slave controllers' torque limit and stuck-measurement monitor
(fmus/shared/torque_guard.h): wall time per step of scenarios run with the defaults vs. with the limit and the
monitor off (tau_max = 1e300, stuck_timeout = 0), alternating runs (the results are bit-identical, so the same
numerics run; the difference is the guard, within the noise of the machine).

    .venv/bin/python benchmarks/guard_cost.py [RUNS]     # prints one JSON line per scenario; not a test
"""
import json
import pathlib
import statistics
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
STOP = 5.0
SCENARIOS = {"arm2": 2, "cft4": 4, "flex1": 1, "flex2": 2, "cft4_flex": 4}


def wall_per_step(name: str, n: int, off: bool, out: pathlib.Path) -> float:
    from orchestrator.execution import run_scenario
    from orchestrator.scenario import load_scenario
    scenario = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    scenario.write_csv = False
    scenario.write_plots = False
    scenario.stop_time = STOP
    overrides = (["controller.stuck_timeout=0"] + [f"controller.tau_max[{j + 1}]=1e300" for j in range(n)]
                 if off else [])
    start = time.perf_counter()
    result, _, _ = run_scenario(scenario, out, overrides)
    elapsed = time.perf_counter() - start
    assert result.completed, result.error
    return elapsed / (STOP / (scenario.step or 5e-4))


def main() -> int:
    runs = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    with tempfile.TemporaryDirectory() as tmp:
        for name, n in SCENARIOS.items():
            on, off = [], []
            for k in range(runs):
                on.append(wall_per_step(name, n, False, pathlib.Path(tmp) / f"{name}-on-{k}"))
                off.append(wall_per_step(name, n, True, pathlib.Path(tmp) / f"{name}-off-{k}"))
            print(json.dumps({"scenario": name, "runs": runs, "us_per_step_on": round(statistics.median(on) * 1e6, 2),
                              "us_per_step_off": round(statistics.median(off) * 1e6, 2),
                              "spread_us": round((max(on + off) - min(on + off)) * 1e6, 2),
                              "guard_us_per_step": round((statistics.median(on) - statistics.median(off)) * 1e6, 2)}),
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
