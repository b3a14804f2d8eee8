"""Re-runs the adapter suite on udp_multicast between two processes, inside a network
namespace that holds only loopback (nothing can leave the machine); skipped, with the
reason, where the namespace cannot be made. Hardware interfaces are skipped when absent."""
from __future__ import annotations

import os
import pathlib
import shutil
import subprocess
import sys

import can
import pytest

from can_harness import NETNS_FLAG

HERE = pathlib.Path(__file__).resolve().parent
SETUP = "ip link set lo up && ip route add 224.0.0.0/4 dev lo"


def _namespace_problem() -> str | None:
    if os.environ.get(NETNS_FLAG) == "1":
        return "already inside the namespace"
    for tool in ("unshare", "ip"):
        if shutil.which(tool) is None:
            return f"{tool!r} is not installed"
    probe = subprocess.run(["unshare", "--net", "sh", "-c", SETUP], capture_output=True, text=True)
    if probe.returncode != 0:
        return f"cannot create a loopback-only network namespace: {probe.stderr.strip() or probe.returncode}"
    return None


def test_suite_on_udp_multicast_between_two_processes():
    problem = _namespace_problem()
    if problem:
        print(f"SKIP reason: {problem}")
        pytest.skip(problem)
    suite = HERE / "test_can_adapter_suite.py"
    command = (f"{SETUP} && {NETNS_FLAG}=1 exec {sys.executable} -m pytest -q -p no:cacheprovider "
               f"-k udp_multicast -rs {suite}")
    run = subprocess.run(["unshare", "--net", "sh", "-c", command], capture_output=True, text=True,
                         timeout=900, cwd=HERE)   # only against a hang
    print(run.stdout[-3000:])
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-2000:]
    assert " passed" in run.stdout and "skipped" not in run.stdout.splitlines()[-1], run.stdout[-500:]


@pytest.mark.parametrize("interface,channel", [("socketcan", "can0"), ("pcan", "PCAN_USBBUS1")])
def test_hardware_interface_opens_when_present(interface, channel):
    from orchestrator.can.bus import open_bus
    from orchestrator.can.errors import BusOpenError
    try:
        bus = open_bus(interface, channel, fd=False)
    except BusOpenError as exc:
        pytest.skip(f"{interface} not available here: {exc}")
    try:
        bus.send(can.Message(arbitration_id=0x7F0, data=b"\x01"))
    finally:
        bus.shutdown()
