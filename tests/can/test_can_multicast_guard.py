"""udp_multicast is opened only inside a loopback-only network namespace (never traffic off this machine)."""
import socket

import pytest

from orchestrator.can.bus import ALLOW_HOST_MULTICAST, open_bus
from orchestrator.can.errors import BusOpenError


def _active_non_loopback() -> list[str]:
    names = []
    for _, name in socket.if_nameindex():
        try:
            state = open(f"/sys/class/net/{name}/operstate").read().strip()
        except OSError:
            state = "unknown"
        if name != "lo" and state != "down":
            names.append(name)
    return names


def test_udp_multicast_is_refused_where_other_interfaces_are_up(monkeypatch):
    active = _active_non_loopback()
    if not active:
        pytest.skip("this namespace has only loopback: the guard lets udp_multicast through here")
    monkeypatch.delenv(ALLOW_HOST_MULTICAST, raising=False)
    with pytest.raises(BusOpenError, match="refusing to open udp_multicast") as info:
        open_bus("udp_multicast", "239.74.163.2", False)
    assert active[0] in str(info.value)
