"""`orchestrator hil` in real time with one node stopped by SIGSTOP for 50 ms and continued (issue 23): when it
catches up, the frames the other node sent meanwhile are stamped after its current point; they wait in its
inbox until their point and are counted `early` on their route (test_can_early_frames.py checks, without a
clock, that each point then gets its own sample). Inside a network namespace holding only loopback (skipped,
with the reason, where it cannot be made); the stalled node is found by the path of its own spec file."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from test_can_hil import HIL, SETUP, _need_namespace

ROOT = Path(__file__).resolve().parents[2]


def node_process(spec: Path, deadline: float) -> psutil.Process:
    while time.monotonic() < deadline:
        for process in psutil.process_iter(["cmdline"]):
            if str(spec) in (process.info["cmdline"] or []):
                return process
        time.sleep(0.02)
    pytest.fail(f"no node process of {spec} appeared")


def test_a_node_stalled_for_50_ms_holds_the_frames_from_later_points(tmp_path):
    _need_namespace()
    out = tmp_path / "hil"
    command = (f"{SETUP} && exec {sys.executable} -m orchestrator hil {HIL} --stop-time 3 --no-plots "
               f"--output {out} --peer-timeout 60")
    parent = subprocess.Popen(["unshare", "--net", "sh", "-c", command], cwd=ROOT, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        node = node_process(out / "nodes" / "node2" / "spec.json", deadline)
        while time.monotonic() < deadline and not list((out / "nodes" / "node2").glob("*/results.csv.tmp")):
            time.sleep(0.02)                                   # its recorder started: the run begins 0.2 s later
        time.sleep(1.0)
        node.suspend()                                         # SIGSTOP
        time.sleep(0.05)
        node.resume()                                          # SIGCONT
        stdout, stderr = parent.communicate(timeout=600)
    finally:
        if parent.poll() is None:
            parent.send_signal(signal.SIGKILL)
            parent.wait()
    assert parent.returncode == 0, stdout + stderr
    summary = json.loads((out / "summary.json").read_text())
    receiving = {c["route"]: c["receiver"] for c in summary["channels"] if "receiver" in c}
    early = receiving["master_encoders"]["early"]              # node 2 (slave, controller) receives the master's
    assert early > 0, receiving
    print(f"early frames after the stall: {early}, {receiving['master_encoders']}")
    assert receiving["slave_encoders"]["early"] == 0           # both its ends in node 2: never from a later point
