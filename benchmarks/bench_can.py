"""CAN adapter benchmark (not a test): frames per second through codec + virtual bus, the
cost the bus adds per communication step in lockstep mode (fake sources/destinations), and
the real Flex1 scenario: scenarios/flex1_can.toml (2 routes) against the direct connection
of the same quantized positions (scenarios/flex1.toml + encoder_resolution), us per step.

    .venv/bin/python benchmarks/bench_can.py [--steps N] [--flex1-stop T]
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from orchestrator.can import build_channels, finish_step, parse  # noqa: E402
from orchestrator.can.codec import codec_for  # noqa: E402
from orchestrator.can.dbc import MessageSpec  # noqa: E402

H = 0.0005


def _best(fn, repeat=3):
    return min(fn() for _ in range(repeat))


def codec_us(fd: bool, n: int = 20000) -> float:
    joints = 4 if fd else 2
    codec = codec_for(MessageSpec("B", 0x101, fd, (1e-3,) * joints))
    counts = list(range(1000, 1000 + joints))

    def run():
        t = time.perf_counter()
        for i in range(n):
            codec.decode(codec.encode(counts, i & 0xFF)[0])
        return (time.perf_counter() - t) / n * 1e6
    return _best(run)


def section(fd: bool, **faults) -> dict:
    joints = 4 if fd else 2
    return {"interface": "virtual", "channel": f"bench-{fd}-{len(faults)}", "fd": fd, "route": [{
        "name": "enc", "frame_id": 0x101, "sources": [f"master.count[{j}]" for j in range(1, joints + 1)],
        "destinations": [f"controller.q_m[{j}]" for j in range(1, joints + 1)], "scale": [1e-3] * joints,
        "timeout": 1.0, **faults}]}


def lockstep_us_per_step(sec: dict, steps: int) -> float:
    joints = len(sec["route"][0]["sources"])
    values = [[int(1000 * math.sin(0.01 * k + j)) for j in range(joints)] for k in range(steps)]

    def run():
        channels = build_channels(parse(sec, H), H)
        ch = channels[0]
        t = time.perf_counter()
        for k in range(steps):
            now = k * H
            ch.send(k, now, values[k])
            ch.receive(k, now)
            finish_step(channels, k, now)
        elapsed = time.perf_counter() - t
        ch.close()
        return elapsed / steps * 1e6
    return _best(run)


def direct_us_per_step(steps: int) -> float:
    """Baseline: the same loop with a direct copy (what the bus replaces)."""
    values = [[k, k + 1] for k in range(steps)]

    def run():
        latest = None
        t = time.perf_counter()
        for k in range(steps):
            latest = tuple(1e-3 * v for v in values[k])
        elapsed = time.perf_counter() - t
        assert latest is not None
        return elapsed / steps * 1e6
    return _best(run)


def _flex1_us_per_step(path: str, stop: float, overrides: list[str], native: bool) -> float:
    from orchestrator.execution import run_scenario
    from orchestrator.scenario import load_scenario

    def run():
        scenario = load_scenario(path)
        scenario.stop_time = stop
        scenario.write_csv = scenario.write_plots = False
        result, _, summary = run_scenario(scenario, None, overrides, native=native)
        assert result.completed, result.error
        return summary["wall_time_per_step_us"]
    return _best(run)


def flex1_results(stop: float) -> dict:
    """Real FMUs: direct (C loop and Python loop) vs the same over two CAN routes."""
    from orchestrator.scenario import load_scenario
    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "scenarios")
    can_path, direct_path = os.path.join(root, "flex1_can.toml"), os.path.join(root, "flex1.toml")
    resolution, = load_scenario(can_path).instances["master"].parameters["encoder_resolution"]
    quantized = [f"master.encoder_resolution[1]={resolution!r}", f"slave.encoder_resolution[1]={resolution!r}"]
    direct_c = _flex1_us_per_step(direct_path, stop, quantized, native=True)
    direct_py = _flex1_us_per_step(direct_path, stop, quantized, native=False)
    over_can = _flex1_us_per_step(can_path, stop, [], native=False)
    over_native = _flex1_us_per_step(can_path, stop, [], native=True)
    return {"flex1 direct, native C loop [us/step]": direct_c,
            "flex1 direct, Python loop [us/step]": direct_py,
            "flex1 over CAN (2 classic routes, virtual, lockstep) [us/step]": over_can,
            "flex1 over CAN, native CAN channel [us/step]": over_native,
            "flex1 over CAN: added vs direct Python loop [us/step]": over_can - direct_py,
            "flex1 over CAN: frames/s (2 frames per step)": 2e6 / over_can}


def whole_process_seconds(scenario: str, stop: float, repeat: int = 3) -> float:
    """CPU seconds (user + sys) of `orchestrator run SCENARIO` as a whole process, best of `repeat`."""
    import resource
    import subprocess
    import tempfile
    best = float("inf")
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as out:
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            subprocess.run([sys.executable, "-m", "orchestrator", "run", scenario, "--stop-time", repr(stop),
                            "--no-plots", "--no-progress", "--output", out], check=True, stdout=subprocess.DEVNULL)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
        best = min(best, after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    return best


def process_ratio(stop: float = 30.0) -> dict:
    """Issue 13 target: a 30 s flex1_can run costs at most 3x the direct native run (whole process)."""
    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "scenarios")
    direct = whole_process_seconds(os.path.join(root, "flex1.toml"), stop)
    over_can = whole_process_seconds(os.path.join(root, "flex1_can.toml"), stop)
    return {f"flex1 {stop:g} s direct, whole process [CPU s]": direct,
            f"flex1_can {stop:g} s (native CAN channel), whole process [CPU s]": over_can,
            "flex1_can / flex1 whole process (target <= 3)": over_can / direct}


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--flex1-stop", type=float, default=5.0, dest="flex1_stop",
                        help="simulated seconds of the Flex1 runs (0: skip them)")
    args = parser.parse_args(argv)
    results = {
        "codec classic encode+decode [us/frame]": codec_us(False),
        "codec CAN FD (4 joints) encode+decode [us/frame]": codec_us(True),
    }
    direct = direct_us_per_step(args.steps)
    for label, sec in [("classic, no faults", section(False)), ("CAN FD 4 joints, no faults", section(True)),
                       ("classic, all faults", section(False, latency=H, jitter=H, drop=0.05, duplicate=0.05,
                                                       reorder=0.05, corrupt=0.05))]:
        per_step = lockstep_us_per_step(sec, args.steps)
        results[f"lockstep {label} [us/step]"] = per_step
        results[f"lockstep {label}: added vs direct [us/step]"] = per_step - direct
        results[f"lockstep {label} [frames/s]"] = 1e6 / per_step
    results["direct copy baseline [us/step]"] = direct
    if args.flex1_stop > 0:
        results.update(flex1_results(args.flex1_stop))
        results.update(process_ratio())
    width = max(map(len, results))
    print(f"{'CAN adapter benchmark':<{width}}  value")
    for name, value in results.items():
        print(f"{name:<{width}}  {value:10.2f}")
    return results


if __name__ == "__main__":
    main()
