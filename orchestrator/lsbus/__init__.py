"""The orchestrator as an FMI-LS-BUS importer: the `[lsbus.<network>]` section (orchestrator/lsbus/config.py).

Registered on import as the hook of the `[lsbus]` section (channels.register_section_hook): each network becomes
a `NetworkChannel` (the event of a communication point, at its place in the schedule) and a `NetworkPartition`
(its FMUs, in event mode, stepped between clock ticks). Layers inside: `network` / `bus` / `config` /
`terminals` (orchestrator/README.md).
"""
from __future__ import annotations

from orchestrator.channels import SectionChannels, register_section_hook
from orchestrator.errors import ValidationError

from .config import NETWORK_DEFAULTS, NetworkSpec, parse_section
from .network import Network, NetworkChannel, NetworkPartition

__all__ = ["NETWORK_DEFAULTS", "NetworkSpec", "lsbus_hook"]


def lsbus_hook(table: dict, system, scenario) -> SectionChannels:
    networks, problems = parse_section(table, system, str(scenario.file))
    if problems:
        raise ValidationError(problems)
    channels, partitions = [], []
    for spec in networks:
        network = Network(spec, system, scenario)
        channel = NetworkChannel(network)
        channels.append(channel)
        partitions.append(NetworkPartition(network, channel))
    return SectionChannels(channels, None, partitions)


register_section_hook("lsbus", lsbus_hook)
