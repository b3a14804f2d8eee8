"""FMI-LS-BUS benchmark (not a test): wall time (best of --repeat runs) of scenarios/flex1_lsbus.toml (integrated
bus at 500 kbit/s and ideal) and flex1_lsbus_bus_fmu.toml against flex1_can.toml and the direct flex1 run of the
same quantized positions, each network stepped by the native loop (orchestrator/native/lsbus_network.c) and, with
--python, once by the Python importer (--no-native); the cost per communication step and per frame; the bus load
of flex1_lsbus and cft4_lsbus at 500 kbit/s and 1 Mbit/s.

    .venv/bin/python benchmarks/bench_lsbus.py [--stop T] [--repeat N] [--python]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from orchestrator.execution import run_scenario  # noqa: E402
from orchestrator.scenario import load_scenario  # noqa: E402

R = 9.587379924285257e-05


def run(name: str, stop: float, overrides=(), repeat: int = 1, native: bool = True, **network) -> tuple[float, dict]:
    """(the best wall time of `repeat` runs, the summary of the last)."""
    scenario = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    scenario.stop_time = stop
    scenario.write_csv = scenario.write_plots = False
    if network:
        scenario.extra_sections["lsbus"]["can1"].update(network)
    best = float("inf")
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as out:
            result, _, summary = run_scenario(scenario, Path(out), list(overrides), native=native)
        assert result.completed, result.error
        best = min(best, result.wall_time)
    return best, summary


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop", type=float, default=30.0, help="simulated seconds of the flex1 runs")
    parser.add_argument("--repeat", type=int, default=3, help="runs of each case, the best wall time counts")
    parser.add_argument("--python", action="store_true", help="also one run of each network on the Python loop")
    args = parser.parse_args()
    stop, steps, k = args.stop, round(args.stop / 0.0005), args.repeat
    figures = {}
    direct, _ = run("flex1", stop, [f"master.encoder_resolution[1]={R!r}", f"slave.encoder_resolution[1]={R!r}"],
                    repeat=k)
    figures["flex1 direct (native) [s]"] = direct
    figures["flex1_can [s]"] = run("flex1_can", stop, repeat=k)[0]
    cases = {"flex1_lsbus 500 kbit/s": ("flex1_lsbus", {}), "flex1_lsbus ideal bus": ("flex1_lsbus", {"baud_rate": 0}),
             "flex1_lsbus_bus_fmu": ("flex1_lsbus_bus_fmu", {})}
    base = None
    for label, (name, network) in cases.items():
        timed, summary = run(name, stop, repeat=k, **network)
        assert summary["stepping"] == "native", summary["stepping"]
        figures[f"{label} [s]"] = timed
        figures[f"{label} / direct"] = timed / direct
        base = base if label != "flex1_lsbus 500 kbit/s" else (timed, summary)
        if args.python:
            figures[f"{label} Python loop [s]"] = run(name, stop, native=False, **network)[0]
    timed, summary = base
    frames = next(c for c in summary["channels"] if c.get("network"))["frames"]
    figures["flex1_lsbus us per step"] = timed / steps * 1e6
    figures["flex1_lsbus us per frame (over direct)"] = (timed - direct) / frames * 1e6
    short = min(stop, 2.0)
    for name in ("flex1_lsbus", "cft4_lsbus"):
        for baud in (500_000, 1_000_000):
            load = next(c for c in run(name, short, baud_rate=baud)[1]["channels"] if c.get("network"))["bus_load"]
            figures[f"{name} bus load at {baud // 1000} kbit/s"] = load
    print(json.dumps(figures, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
