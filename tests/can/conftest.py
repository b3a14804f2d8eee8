"""Backends of the CAN adapter suite; udp_multicast only inside a loopback-only namespace."""
from __future__ import annotations

import os
import socket

import pytest

import can_harness

from can_harness import NETNS_FLAG


def _only_loopback() -> bool:
    return [name for _, name in socket.if_nameindex()] == ["lo"]


@pytest.fixture(params=["virtual", "udp_multicast"])
def backend(request):
    name = request.param
    if name == "udp_multicast":
        if os.environ.get(NETNS_FLAG) != "1":
            pytest.skip("udp_multicast runs only inside the loopback-only network namespace "
                        "(test_can_udp_namespace.py re-runs this suite there)")
        if not _only_loopback():
            pytest.skip("refusing udp_multicast: this network namespace has interfaces besides lo")
    return can_harness.BACKENDS[name]
