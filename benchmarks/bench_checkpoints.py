"""Checkpoint benchmark (not a test): per scenario, the size of a checkpoint file and the time to write one,
their share of the run's wall time at `--checkpoint-every 60`, and the time to resume (load, check, restore).

    .venv/bin/python benchmarks/bench_checkpoints.py [--stop-time 120] [--every 60] [scenario ...]
    .venv/bin/python benchmarks/bench_checkpoints.py --staging      # parquet / HDF5 / MAT: streamed vs staged

Each scenario runs twice from its file (stop time overridden; no plots): without checkpoints, and with one
every `--every` simulated seconds; then the checkpointed run is resumed from the checkpoint it kept last
(a copy of its working directory, taken while the run is stopped at that checkpoint by a SIGTERM).
`identical` compares the resumed run's results.csv (and results.parquet / .h5 / .mat: the formats stage their rows
in a raw side file in a checkpointed run) with the uninterrupted run's.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from orchestrator import cli  # noqa: E402
from orchestrator.checkpoint import CHECKPOINT_NAME  # noqa: E402
from orchestrator.outputs import WORK_NAME  # noqa: E402

CASES = {
    "flex1": ["scenarios/flex1.toml"],
    "arm2": ["scenarios/arm2.toml"],
    "cft4": ["scenarios/cft4.toml"],
    "flex1_can (faults)": ["scenarios/flex1_can.toml", "--set", "can.route.master_encoders.drop=0.1",
                           "--set", "can.route.slave_encoders.jitter=0.001"],
    "fleet of 4": ["scenarios/flex1_fleet.toml", "--slaves", "4"],
    "panda": ["scenarios/panda.toml"],
    "flex1 + parquet": ["scenarios/flex1.toml", "--format", "parquet"],
    "flex1 + hdf5": ["scenarios/flex1.toml", "--format", "hdf5"],
    "flex1 + mat": ["scenarios/flex1.toml", "--format", "mat"],
    "flex1_can (faults, py)": ["scenarios/flex1_can.toml", "--no-native", "--set", "can.route.master_encoders.drop=0.1",
                               "--set", "can.route.slave_encoders.jitter=0.001"],
    "can fleet (callbacks)": ["scenarios/flex1_can_fleet.toml"],
}
FILES = {"parquet": "results.parquet", "hdf5": "results.h5", "mat": "results.mat"}
MAT_HEADER = 116     # a MAT file's text header holds its creation date: compared after it
# signal this process at point K (after the loop passed it): the run stops at its next checkpoint (SIGTERM)
DRIVER = """
import os, signal, sys
from orchestrator import cli, execution
point = int(sys.argv[1])
pause = execution.Execution.pause
def pause_then_signal(self, n, native=None):
    pause(self, n, native)
    if n >= point and not getattr(self, "_signalled", False):
        self._signalled = True
        os.kill(os.getpid(), signal.SIGTERM)
execution.Execution.pause = pause_then_signal
sys.exit(cli.main(sys.argv[2:]))
"""


def run(args: list[str]) -> dict:
    assert cli.main(["run", *args]) == 0, args
    out = Path(args[args.index("--output") + 1])
    return json.loads((out / "summary.json").read_text())


def bench(name: str, case: list[str], stop: float, every: float, tmp: Path) -> dict:
    common = [*case, "--stop-time", str(stop), "--no-plots", "--no-progress", "-q"]
    plain = run([*common, "--output", str(tmp / "plain")])
    checked = run([*common, "--output", str(tmp / "checked"), "--checkpoint-every", str(every)])
    cp = checked["checkpoints"]
    # a run stopped by SIGTERM just after its first checkpoint, then resumed
    point = int(round(every / plain["step"]))
    out = tmp / "stopped"
    done = subprocess.run([sys.executable, "-c", DRIVER, str(point - 1), "run", *common, "--output", str(out),
                           "--checkpoint-every", str(every)], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 143, done.stderr
    size = (out / WORK_NAME / CHECKPOINT_NAME).stat().st_size
    started = time.perf_counter()
    assert cli.main(["resume", str(out), "--no-progress", "-q"]) == 0
    resume_total = time.perf_counter() - started
    resumed = json.loads((out / "summary.json").read_text())
    same = (out / "results.csv").read_bytes() == (tmp / "plain" / "results.csv").read_bytes()
    for name in (case[i + 1] for i, a in enumerate(case) if a == "--format"):
        skip = MAT_HEADER if name == "mat" else 0
        same = same and (out / FILES[name]).read_bytes()[skip:] == (tmp / "plain" / FILES[name]).read_bytes()[skip:]
    return {"scenario": name, "stepping": plain["stepping"], "steps": plain["steps"],
            "wall_plain_s": plain["wall_time"], "wall_checkpointed_s": checked["wall_time"],
            "checkpoints": cp["written"], "checkpoint_bytes": cp["bytes_last"],
            "checkpoint_s": cp["seconds_total"] / max(1, cp["written"]),
            "share_of_wall": cp["seconds_total"] / checked["wall_time"],
            "stopped_checkpoint_bytes": size,
            "restore_s": resumed["checkpoints"]["resumed_from"]["restore_seconds"],
            "resume_command_s": resume_total, "identical_csv": same}


def staging_cost(rows: int = 120001, columns: int = 19, repeat: int = 3) -> None:
    """The binary formats' recording: streamed (a run without checkpoints) against staged in the raw side file
    and written at the end (a checkpointed run), `rows` random rows recorded in blocks of 512 (best of `repeat`)."""
    import numpy as np
    from orchestrator.recorder import BinaryRecorder
    data = np.random.default_rng(23).random((rows, columns))
    for name in ("parquet", "hdf5", "mat"):
        best = {}
        for staged in (False, True) * repeat:
            if name == "mat" and not staged:
                continue                                   # MAT is always staged
            with tempfile.TemporaryDirectory(prefix="bench-staging-") as folder:
                recorder = BinaryRecorder(Path(folder), name, staged=staged)
                started = time.perf_counter()
                recorder.start([f"c{i}" for i in range(columns - 1)], rows)
                for k in range(0, rows, 512):
                    recorder.record_block(np.arange(k, min(k + 512, rows)), data[k:k + 512, 0], data[k:k + 512, 1:])
                recorder.finish()
                best[staged] = min(best.get(staged, float("inf")), time.perf_counter() - started)
        print(f"{name:8s} {rows} x {columns}: " + ", ".join(f"{'staged' if k else 'streamed'} {1e3 * v:.0f} ms"
                                                           for k, v in best.items()), flush=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop-time", type=float, default=120.0)
    parser.add_argument("--every", type=float, default=60.0)
    parser.add_argument("--staging", action="store_true",
                        help="only the binary formats' recording, streamed against staged (no scenario run)")
    parser.add_argument("scenarios", nargs="*", default=list(CASES))
    args = parser.parse_args()
    os.chdir(ROOT)
    if args.staging:
        staging_cost()
        return 0
    rows = []
    for name in args.scenarios:
        with tempfile.TemporaryDirectory(prefix="bench-checkpoints-") as folder:
            row = bench(name, CASES[name], args.stop_time, args.every, Path(folder))
        rows.append(row)
        print(f"{name:20s} {row['stepping'][:6]:6s} ckpt {row['checkpoint_bytes'] / 1e6:7.2f} MB "
              f"{1e3 * row['checkpoint_s']:7.1f} ms  ({100 * row['share_of_wall']:.2f} % of {row['wall_checkpointed_s']:.2f} s)  "
              f"restore {1e3 * row['restore_s']:.1f} ms, resume command {row['resume_command_s']:.2f} s, "
              f"identical {row['identical_csv']}", flush=True)
    print(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    signal.signal(signal.SIGINT, signal.default_int_handler)
    shutil.rmtree(ROOT / "results" / "bench-checkpoints", ignore_errors=True)
    sys.exit(main())
