"""`orchestrator hil` with a node process that dies (issue 23): the others stop by the barrier timeout, the
summary names the dead node and the last point it recorded, and every node's rows up to that point are kept
and merged. The dying node hosts the test FMU Crasher (tests/orchestrator/fmus), connected to the master: it
aborts its process at t = 2.5 s: past the 2000 rows (1 ms apart) of the CSV's first block, so the node
has written rows before it dies however fast the machine is (the 1 s wall-clock flush alone would not say so). Lockstep over udp_multicast, inside a network namespace holding only loopback
(skipped, with the reason, where it cannot be made)."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from test_can_hil import _in_namespace, _need_namespace, read_csv

ROOT = Path(__file__).resolve().parents[2]


def test_a_dead_node_is_named_and_the_others_data_is_kept(tmp_path):
    _need_namespace()
    crasher = ROOT / "build" / "test_fmus" / "fmi2" / "Crasher.fmu"
    if not crasher.is_file():
        pytest.fail("build/test_fmus/fmi2/Crasher.fmu is missing: run `make test-fmus`")
    text = (ROOT / "scenarios" / "flex1_hil.toml").read_text().replace('"../fmus/', f'"{(ROOT / "fmus").as_posix()}/')
    text = text.replace("[[connections]]", f'[instances.crasher]\nfmu = "{crasher.as_posix()}"\n'
                        '[instances.crasher.parameters]\ncrash_at = 2.5\n\n'
                        '[[connections]]\nfrom = "master.q"\nto = "crasher.u"\n\n[[connections]]', 1)
    scenario = tmp_path / "hil_crash.toml"
    scenario.write_text(text)
    out = tmp_path / "hil"
    done = _in_namespace(f"{sys.executable} -m orchestrator hil --lockstep {scenario} --stop-time 3 --no-plots "
                         f"--output {out} --barrier-timeout 2 --peer-timeout 60")
    assert done.returncode == 1, done.stdout + done.stderr
    summary = json.loads((out / "summary.json").read_text())
    dead = summary["hil"]["dead_nodes"]
    assert [(d["node"], d["instances"], d["signal"]) for d in dead] == [(1, ["master", "crasher"], "SIGABRT")]
    merged = read_csv(out / "results.partial.csv")
    assert not (out / "results.csv").exists()
    last = dead[0]["last_time"]
    assert last is not None and last < 2.5 and merged["time"][-1] == last
    assert summary["status"] == "failed" and summary["stopped_at"]["time"] == last
    reason = summary["stopped_at"]["reason"]
    assert f"node 1 (master, crasher) died (killed by SIGABRT), its last recorded point t={last:.9g} s" in reason
    assert "node 2 (slave, controller) exited with 1" in reason and "no step marker" in reason   # by the barrier
    slave = read_csv(out / "nodes" / "node2" / "results.partial.csv")           # node 2 went on until its timeout
    assert slave["time"][-1] > last
    rows = len(merged["time"])
    for name in ("slave.q[1]", "controller.tau[1]", "controller.e[1]"):
        assert np.array_equal(merged[name], slave[name][:rows])
    assert np.all(np.isfinite(merged["master.q[1]"]))                          # node 1: kept up to its death
