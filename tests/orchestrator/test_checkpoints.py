"""Checkpoints and resume (issue 23): a run killed with SIGKILL at seeded random points and resumed each time
ends with the results of the uninterrupted run, byte for byte; damaged checkpoints are refused and the previous
one is used; a changed scenario or FMU is refused by name; SIGINT / SIGTERM leave a checkpoint, exit 130 / 143.

The reference is the same run without checkpoints (`orchestrator run`, never resumed): the facts compared are
that run's results.csv bytes and summary.json metrics. A killed run is a real process killed by SIGKILL: the
driver below sends it to its own process right after the stepping loop has passed the seeded point (the loop
gives control back at its checkpoints and, natively, at least every 512 rows), so where it dies is exact
whatever the machine's speed, and the results directory holds whatever the run had written when it died.
"""
from __future__ import annotations

import json
import random
import shutil
import signal
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from conftest import ROOT, fmu_path
from orchestrator import cli
from orchestrator.checkpoint import (CHECKPOINT_NAME, PREVIOUS_NAME, decode, encode, load_checkpoint,
                                     write_checkpoint)
from orchestrator.errors import CheckpointError
from orchestrator.outputs import WORK_NAME

STEP = 0.0005
STOP = 1.0                      # s: 2000 points
EVERY = 0.1                     # s between checkpoints: 200 points
OPTIONS = ["--stop-time", str(STOP), "--no-plots", "--no-progress", "-q"]

# run the CLI; after the loop passed point K (argv[1]), send signal S (argv[2]) to this very process
DRIVER = """
import os, signal, sys
from orchestrator import cli, execution
point, number = int(sys.argv[1]), int(sys.argv[2])
pause = execution.Execution.pause
def pause_then_signal(self, n, native=None):
    pause(self, n, native)
    if n >= point and not getattr(self, "_signalled", False):
        self._signalled = True
        os.kill(os.getpid(), number)
execution.Execution.pause = pause_then_signal
sys.exit(cli.main(sys.argv[3:]))
"""

FAULTS = ["--set", "can.route.master_encoders.drop=0.1", "--set", "can.route.master_encoders.jitter=0.002",
          "--set", "can.route.master_encoders.latency=0.001", "--set", "can.route.slave_encoders.reorder=0.1",
          "--set", "can.route.slave_encoders.corrupt=0.05", "--set", "can.route.slave_encoders.duplicate=0.1",
          "--set", "can.route.slave_encoders.seed=7"]


def signalled(point: int, number: int, *args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", DRIVER, str(point), str(number), *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)


def reference(tmp_path: Path, scenario: Path, options: list[str]) -> Path:
    out = tmp_path / "reference"
    assert cli.main(["run", str(scenario), "--output", str(out), *options]) == 0
    return out


def assert_same_results(reference_dir: Path, resumed_dir: Path) -> dict:
    assert (resumed_dir / "results.csv").read_bytes() == (reference_dir / "results.csv").read_bytes()
    expected = json.loads((reference_dir / "summary.json").read_text())
    summary = json.loads((resumed_dir / "summary.json").read_text())
    assert summary["status"] == expected["status"] == "completed"
    assert summary["metrics"] == expected["metrics"]
    assert summary.get("channels") == expected.get("channels")      # CAN counters, frame ages
    assert not (resumed_dir / WORK_NAME).exists()
    return summary


def killed(out: Path, scenario: Path, options: list[str], point: int, resume: bool, every: float = EVERY) -> None:
    done = signalled(point, signal.SIGKILL, "run", scenario, "--output", out, *options,
                     "--checkpoint-every", every, *(["--resume"] if resume else []))
    assert done.returncode == -signal.SIGKILL, done.stderr
    assert (out / WORK_NAME / CHECKPOINT_NAME).is_file()


def kill_points(seed: str, total: int, every: int) -> list[int]:
    """Three seeded points in three different checkpoint intervals, the last two intervals left out (the loop
    must pass a checkpoint or a native return after each point, before the run's end)."""
    rng = random.Random(seed)
    return [i * every + rng.randrange(1, every) for i in sorted(rng.sample(range(1, total // every - 2), 3))]


SCENARIOS = {
    "flex1": ("flex1", []),
    "flex1-python-loop": ("flex1", ["--no-native"]),
    "arm2": ("arm2", []),
    "cft4": ("cft4", []),
    "flex1_can-faults": ("flex1_can", FAULTS),
    "flex1_can-faults-python-path": ("flex1_can", FAULTS + ["--no-native"]),
    # a broadcast route (slave 3 drops 5 % on its receiving side): Python routes called back by the native loop;
    # the master silent 0.1-0.8 s: most checkpoints hold fault flags at 1 (the C loop records them from Python)
    "flex1_can_fleet-python-callbacks": ("flex1_can_fleet", ["--set",
                                                             "can.route.master_encoders.jitter=0.001", "--set",
                                                             "can.route.master_encoders.silent=[[0.1, 0.8]]"]),
    "fleet-of-4": ("flex1_fleet", ["--slaves", "4"]),
}


def scenario_file(name: str) -> Path:
    fmu_path(2, "Flex1MasterRobot")
    return ROOT / "scenarios" / f"{name}.toml"


@pytest.mark.parametrize("case", sorted(SCENARIOS))
def test_killed_three_times_and_resumed_gives_the_uninterrupted_results(tmp_path, case):
    name, extra = SCENARIOS[case]
    scenario, options = scenario_file(name), OPTIONS + extra
    expected = reference(tmp_path, scenario, options)
    total, every = round(STOP / STEP), round(EVERY / STEP)
    points = kill_points(f"issue 23 {case}", total, every)
    out = tmp_path / "run"
    for i, point in enumerate(points):
        killed(out, scenario, options, point, resume=i > 0)
    assert cli.main(["resume", str(out), "--no-progress", "-q"]) == 0
    summary = assert_same_results(expected, out)
    resumed = summary["checkpoints"]["resumed_from"]
    assert resumed["step"] % every == 0 and resumed["step"] > points[-1] - every     # the last one written


FORMAT_FILES = {"parquet": "results.parquet", "hdf5": "results.h5", "mat": "results.mat"}
MAT_HEADER = 116           # bytes of a MAT 5 file's descriptive text: scipy.io writes the creation date there


def decoded(path: Path):
    """The columns and rows of a results file, read back by its own library."""
    import numpy as np
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq
        table = pq.read_table(path)
        return table.column_names, np.column_stack([c.to_numpy() for c in table.columns])
    if path.suffix == ".h5":
        import h5py
        with h5py.File(path, "r") as f:
            return [str(c) for c in f["results"].attrs["columns"]], f["results"][()]
    import scipy.io
    mat = scipy.io.loadmat(path)
    return [str(c.item()).strip() for c in mat["columns"].ravel()], mat["data"]


@pytest.mark.parametrize("name, extra", [("parquet", []), ("hdf5", []), ("mat", []),
                                         ("parquet", ["--no-native"])])
def test_binary_results_killed_and_resumed_are_the_uninterrupted_files(tmp_path, name, extra):
    """5 s (5001 rows, one every second point: two parquet row groups / HDF5 chunks of 4096) killed three times; the file of the
    resumed run against the one of a run without checkpoints (streamed, for parquet and HDF5), and its data
    against that run's results.csv."""
    import numpy as np
    stop, every = 5.0, 0.5
    options = ["--stop-time", str(stop), "--no-plots", "--no-progress", "-q", "--format", name, *extra]
    scenario = scenario_file("flex1")
    expected = reference(tmp_path, scenario, options)
    out = tmp_path / "run"
    for i, point in enumerate(kill_points(f"issue 23 {name} {extra}", round(stop / STEP), round(every / STEP))):
        killed(out, scenario, options, point, resume=i > 0, every=every)
        assert (out / WORK_NAME / (FORMAT_FILES[name] + ".raw")).is_file()       # the rows staged so far
    assert cli.main(["resume", str(out), "--no-progress", "-q"]) == 0
    summary = assert_same_results(expected, out)
    assert summary["results_files"] == [FORMAT_FILES[name]]
    got, want = (out / FORMAT_FILES[name]).read_bytes(), (expected / FORMAT_FILES[name]).read_bytes()
    if name == "mat":
        assert len(got) == len(want) and got[MAT_HEADER:] == want[MAT_HEADER:]
        assert got[:MAT_HEADER].startswith(b"MATLAB 5.0 MAT-file")
    else:
        assert got == want
    columns, data = decoded(out / FORMAT_FILES[name])
    csv = np.loadtxt(expected / "results.csv", delimiter=",", skiprows=1)
    header = (expected / "results.csv").read_text().split("\n", 1)[0].split(",")
    assert columns == header and data.shape == csv.shape and len(csv) > 4096
    assert np.array_equal(data.view(np.uint64), csv.view(np.uint64))       # bit for bit (%.17g is exact)


def test_rows_staged_after_the_checkpoint_are_cut_on_resume(tmp_path):
    """Killed at 9.5 s, its last checkpoint at 5 s (before row 5000): the raw side file holds a full block of 4096 rows
    more (written when the buffer filled); the resumed run cuts them and writes them again."""
    import numpy as np
    options = ["--stop-time", "10", "--no-plots", "--no-progress", "-q", "--format", "hdf5"]
    scenario = scenario_file("flex1")
    expected = reference(tmp_path, scenario, options)
    out = tmp_path / "run"
    killed(out, scenario, options, 19000, resume=False, every=5.0)
    state, _, _ = load_checkpoint(out / WORK_NAME)
    staged = (out / WORK_NAME / "results.h5.raw").stat().st_size // 8 // state["observers"][-1]["columns"]
    assert state["step"] == 10000 and state["observers"][-1]["rows"] == 5000 and staged == 5000 + 4096
    assert cli.main(["resume", str(out), "--no-progress", "-q"]) == 0
    assert_same_results(expected, out)
    assert (out / "results.h5").read_bytes() == (expected / "results.h5").read_bytes()
    assert np.array_equal(decoded(out / "results.h5")[1], decoded(expected / "results.h5")[1])


def test_a_urdf_robot_killed_and_resumed(tmp_path):
    scenario = ROOT / "scenarios" / "panda.toml"
    for role in ("MasterRobot", "SlavePlant", "SlaveController"):
        if not (ROOT / "fmus" / "dist" / "fmi2" / f"Panda{role}.fmu").is_file():
            pytest.fail("the Panda FMUs are missing: run `make robots`")
    options = ["--stop-time", "0.5", "--no-plots", "--no-progress", "-q"]
    expected = reference(tmp_path, scenario, options)
    out = tmp_path / "run"
    for i, point in enumerate(kill_points("issue 23 panda", 1000, 100)):
        killed(out, scenario, options, point, resume=i > 0, every=0.05)
    assert cli.main(["resume", str(out), "--no-progress", "-q"]) == 0
    assert_same_results(expected, out)


# ---------------------------------------------------------------- damaged checkpoints, changes

@pytest.fixture(scope="module")
def killed_flex1(tmp_path_factory):
    """A flex1 run killed right after its checkpoint at point 1200 (the previous one: 1000), and its reference."""
    tmp = tmp_path_factory.mktemp("killed")
    scenario = scenario_file("flex1")
    expected = reference(tmp, scenario, OPTIONS)
    out = tmp / "run"
    killed(out, scenario, OPTIONS, 1100, resume=False)
    return scenario, expected, out


def copy_of(run: Path, tmp_path: Path) -> Path:
    target = tmp_path / "copy"
    shutil.copytree(run, target)
    return target


def test_a_checkpoint_file_cut_or_changed_at_any_byte_is_refused():
    value = {"step": 7, "fmus": [b"\x00\x01state", b"x" * 300], "text": "é", "numbers": [1.5, float("inf"), 2 ** 70],
             "array": __import__("numpy").arange(12.0).reshape(3, 4)}
    data = encode(value)
    back = decode(data)
    assert back["fmus"] == value["fmus"] and back["numbers"] == value["numbers"] and back["text"] == "é"
    assert (back["array"] == value["array"]).all()
    rng = random.Random(23)
    for position in sorted(rng.sample(range(len(data)), 40)):
        with pytest.raises(CheckpointError, match="truncated|not a checkpoint"):
            decode(data[:position], "checkpoint.rsc")
        changed = bytearray(data)
        changed[position] ^= 1 << rng.randrange(8)
        with pytest.raises(CheckpointError, match="checksum mismatch|not a checkpoint|format version|truncated"):
            decode(bytes(changed), "checkpoint.rsc")


def test_the_previous_checkpoint_is_kept_until_the_new_one_is_complete(tmp_path):
    write_checkpoint(tmp_path, {"step": 1})
    write_checkpoint(tmp_path, {"step": 2})
    assert load_checkpoint(tmp_path)[0]["step"] == 2
    (tmp_path / CHECKPOINT_NAME).write_bytes((tmp_path / CHECKPOINT_NAME).read_bytes()[:-3])
    state, path, notes = load_checkpoint(tmp_path)
    assert state["step"] == 1 and path.name == PREVIOUS_NAME
    assert "truncated" in notes[0] and CHECKPOINT_NAME in notes[0]
    (tmp_path / PREVIOUS_NAME).write_bytes(b"garbage")
    with pytest.raises(CheckpointError, match="no complete checkpoint.*truncated.*not a checkpoint"):
        load_checkpoint(tmp_path)


@pytest.mark.parametrize("damage", ["cut", "flipped"])
def test_resume_falls_back_to_the_previous_checkpoint(tmp_path, killed_flex1, capsys, damage):
    scenario, expected, run = killed_flex1
    out = copy_of(run, tmp_path)
    last = out / WORK_NAME / CHECKPOINT_NAME
    data = bytearray(last.read_bytes())
    position = random.Random(damage).randrange(len(data))
    last.write_bytes(bytes(data[:position]) if damage == "cut" else
                     bytes(data[:position]) + bytes([data[position] ^ 0x10]) + bytes(data[position + 1:]))
    assert cli.main(["resume", str(out), "--no-progress", "-q"]) == 0
    assert "resumed from checkpoint.previous.rsc" in capsys.readouterr().err
    summary = assert_same_results(expected, out)
    assert summary["checkpoints"]["resumed_from"]["step"] == 1000      # the one before the last (1200)


def test_resume_refuses_a_changed_scenario_naming_the_key(tmp_path, killed_flex1, capsys):
    scenario, expected, run = killed_flex1
    out = copy_of(run, tmp_path)
    code = cli.main(["run", str(scenario), "--output", str(out), *OPTIONS, "--resume",
                     "--set", "controller.k0=70"])
    err = capsys.readouterr().err
    assert code == 7 and "cannot resume: the scenario changed: instances.controller.parameters" in err, err
    code = cli.main(["run", str(scenario), "--output", str(out), "--stop-time", "1.5", "--resume", "-q"])
    assert code == 7 and "algorithm.stop_time = 1.0 -> 1.5" in capsys.readouterr().err
    assert cli.main(["resume", str(out), "--no-progress", "-q"]) == 0       # refused: nothing was touched
    assert_same_results(expected, out)


def test_resume_refuses_a_changed_fmu_naming_the_instance(tmp_path, capsys):
    """The scenario and its FMUs copied; the controller's archive gets one more (harmless) file."""
    (tmp_path / "scenarios").mkdir()
    shutil.copy(scenario_file("flex1"), tmp_path / "scenarios")
    dist = tmp_path / "fmus" / "dist" / "fmi2"
    dist.mkdir(parents=True)
    for name in ("Flex1MasterRobot", "Flex1SlavePlant", "Flex1SlaveController"):
        shutil.copy(fmu_path(2, name), dist)
    scenario, out = tmp_path / "scenarios" / "flex1.toml", tmp_path / "run"
    killed(out, scenario, OPTIONS, 500, resume=False)
    with zipfile.ZipFile(dist / "Flex1SlaveController.fmu", "a") as archive:
        archive.writestr("documentation/changed.txt", "another build")
    assert cli.main(["resume", str(out), "--no-progress", "-q"]) == 7
    err = capsys.readouterr().err
    assert "the FMU of instance 'controller' (Flex1SlaveController.fmu) changed: its archive's SHA-256 differs" \
        in err, err


def test_an_fmu_that_cannot_serialize_its_state_is_named_before_the_run(tmp_path, capsys):
    fmu = ROOT / "build" / "test_fmus" / "fmi2" / "BouncingBall.fmu"
    if not fmu.is_file():
        pytest.fail("build/test_fmus is missing: run `make test-fmus`")
    path = tmp_path / "one.toml"
    path.write_text(f'[algorithm]\nstep = 0.01\nstop_time = 0.1\n[instances.plant]\nfmu = "{fmu.as_posix()}"\n')
    code = cli.main(["run", str(path), "--output", str(tmp_path / "out"), "--checkpoint-every", "0.05", "-q"])
    err = capsys.readouterr().err
    assert code == 7 and "instance 'plant' (BouncingBall.fmu): its FMU cannot serialize its state" in err, err
    assert not (tmp_path / "out" / "summary.json").exists()        # said before the run started


def test_what_cannot_be_checkpointed_is_named_before_the_run(tmp_path, capsys):
    """A CAN bus log (its writer cannot be cut back) and `orchestrator hil` (its nodes are not checkpointed)."""
    code = cli.main(["run", str(scenario_file("flex1_can")), "--output", str(tmp_path / "out"), *OPTIONS,
                     "--set", 'can.log="bus.asc"', "--checkpoint-every", "0.1"])
    err = capsys.readouterr().err
    assert code == 7 and "cannot be checkpointed: a bus log is written (can.log)" in err, err
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["stopped_at"]["step"] == 0   # before step 0
    code = cli.main(["hil", str(ROOT / "scenarios" / "flex1_hil.toml"), "--output", str(tmp_path / "hil"),
                     "--stop-time", "0.1", "--set", "checkpoint.every=0.05"])
    err = capsys.readouterr().err
    assert code == 7 and "orchestrator hil nodes are not checkpointed: a real-time node's results depend" in err, err
    assert not (tmp_path / "hil" / "nodes").exists()


def test_frames_left_on_the_virtual_bus_and_in_an_inbox_are_kept_by_a_checkpoint():
    """The transport's state: what is on the bus stays there for the running run, comes back on a fresh bus (the
    resumed run's), and is dispatched to the inbox of its route on both, with the same counters."""
    from orchestrator.can.bus import DrainTransport, open_bus
    from orchestrator.can.faults import WireFrame
    frames = [WireFrame(0x101, bytes([1, 2, 3, 4, 5, 6, 7, 8]), False, 0.0), WireFrame(0x102, b"\xff" * 8, False, 0.0)]
    sender = DrainTransport(open_bus("virtual", "ckpt-test-a", False))
    inbox = sender.register(rx_id=(0x101, False))
    sender.transmit(frames, now=0.25)
    state = sender.checkpoint_state()
    assert state["counts"]["sent"] == 2 and [m[0] for m in state["pending"]] == [0x101, 0x102]
    fresh = DrainTransport(open_bus("virtual", "ckpt-test-b", False))
    fresh_inbox = fresh.register(rx_id=(0x101, False))
    fresh.restore_state(decode(encode(state)))
    for transport, box in ((sender, inbox), (fresh, fresh_inbox)):
        transport.poll(0, 0.25)
        assert [(f.frame_id, f.data) for f in box] == [(0x101, frames[0].data)]
        assert transport.counts == {"sent": 2, "received": 1, "foreign": 1, "send_errors": 0}
        transport.close()


# ---------------------------------------------------------------- signals

@pytest.mark.parametrize("number, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupt_writes_a_last_checkpoint_and_the_run_resumes(tmp_path, killed_flex1, number, code):
    scenario, expected, _ = killed_flex1
    out = tmp_path / "run"
    done = signalled(1100, number, "run", scenario, "--output", out, *OPTIONS, "--checkpoint-every", 0.3)
    assert done.returncode == code, done.stderr
    assert "resume with: orchestrator resume" in done.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and signal.Signals(number).name in summary["stopped_at"]["reason"]
    last = summary["checkpoints"]["last_time"]
    assert 1100 * STEP < last <= 1100 * STEP + 2 * 0.3              # the last one: where the signal was seen
    assert cli.main(["resume", str(out), "--no-progress", "-q"]) == 0
    assert_same_results(expected, out)


def test_an_interrupt_without_checkpoints_keeps_the_partial_results(tmp_path):
    out = tmp_path / "run"
    done = signalled(600, signal.SIGTERM, "run", scenario_file("flex1"), "--output", out, *OPTIONS, "--no-native")
    assert done.returncode == 143, done.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and "SIGTERM" in summary["stopped_at"]["reason"]
    assert (out / "results.partial.csv").is_file() and not (out / WORK_NAME).exists()


def test_scenario_keys_and_wall_clock_checkpoints_leave_the_results_as_they_were(tmp_path, killed_flex1):
    """[checkpoint] wall_every (set like any scenario key) so small that every point the loop checks writes one."""
    scenario, expected, _ = killed_flex1
    out = tmp_path / "run"
    assert cli.main(["run", str(scenario), "--output", str(out), *OPTIONS, "--no-native",
                     "--set", "checkpoint.wall_every=1e-9"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["checkpoints"]["written"] >= STOP / STEP // 64 - 1      # the Python loop looks every 64 points
    assert (out / "results.csv").read_bytes() == (expected / "results.csv").read_bytes()
    assert summary["metrics"] == json.loads((expected / "summary.json").read_text())["metrics"]
    assert not (out / WORK_NAME).exists() and not (out / CHECKPOINT_NAME).exists()
