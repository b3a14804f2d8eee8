"""Channels: pluggable carriers for groups of connections (extension point for the CAN adapter).

A channel replaces the direct copies of some connections.  At every communication
point the algorithm reads the channel's source outputs, calls `send`, then
`receive`, and writes what `receive` returned into the destination inputs.

Plug-ins (the CAN adapter, `orchestrator.can`) register the hook of their scenario section here and are
found by name (`find_section_hook("can")` imports `orchestrator.can`, which registers itself), so the core
never imports them. A channel the native stepping loop can step (orchestrator/native.py) also has
`native_support()` (None, or why not) and `native_channels(execution, slot)`: the C structs that step it
and every other channel of the system.
"""
from __future__ import annotations

import abc
import importlib
from collections import deque
from dataclasses import dataclass, field
from typing import Callable, Sequence


class Channel(abc.ABC):
    """Carries the values of a group of connections (source outputs -> destination inputs)."""

    sources: tuple[str, ...]       # "instance.variable" of source outputs, in order
    destinations: tuple[str, ...]  # "instance.variable" of destination inputs, same length
    # a channel moving its values itself (an LS-BUS network) is ordered by instances instead: it runs after
    # the inputs of `after_inputs_of` are set and before the outputs of `before_outputs_of` are read
    after_inputs_of: tuple[str, ...] = ()
    before_outputs_of: tuple[str, ...] = ()

    @abc.abstractmethod
    def send(self, step: int, time: float, values: Sequence[float]) -> None:
        """At communication point `step`, with the source outputs just read."""

    @abc.abstractmethod
    def receive(self, step: int, time: float) -> Sequence[float] | None:
        """Same communication point, after send(): values for the destination inputs,
        or None = keep the destinations' previous values."""

    def fault_outputs(self) -> dict[str, float]:
        """Extra recorded signals, e.g. fault flags."""
        return {}

    def statistics(self) -> dict:
        """Counters for summary.json."""
        return {}

    def close(self) -> None:
        pass

    # checkpoints (orchestrator/checkpoint.py): a channel whose state can be saved says so and gives it
    def checkpoint_support(self) -> str | None:
        """None if the channel's state can be checkpointed, else why not."""
        return f"the channel {type(self).__name__} cannot be checkpointed"

    def checkpoint_state(self) -> dict:
        raise NotImplementedError

    def restore_state(self, state: dict) -> None:
        raise NotImplementedError


def _check_lengths(sources: Sequence[str], destinations: Sequence[str]) -> None:
    if len(sources) != len(destinations):
        raise ValueError(f"channel needs as many sources as destinations, "
                         f"got {len(sources)} and {len(destinations)}")


class DirectChannel(Channel):
    """Identity: the destinations get the source values of the same communication point."""

    def __init__(self, sources: Sequence[str], destinations: Sequence[str]):
        _check_lengths(sources, destinations)
        self.sources, self.destinations = tuple(sources), tuple(destinations)
        self._latest: Sequence[float] | None = None

    def send(self, step, time, values):
        self._latest = tuple(values)

    def receive(self, step, time):
        return self._latest

    def checkpoint_support(self):
        return None

    def checkpoint_state(self):
        return {"latest": None if self._latest is None else list(self._latest)}

    def restore_state(self, state):
        self._latest = None if state["latest"] is None else tuple(state["latest"])


class ScaledChannel(DirectChannel):
    """Destination = scale * source (e.g. Int32 encoder counts -> radians)."""

    def __init__(self, sources: Sequence[str], destinations: Sequence[str], scale: float):
        super().__init__(sources, destinations)
        self.scale = float(scale)

    def send(self, step, time, values):
        self._latest = tuple(self.scale * v for v in values)


class DelayChannel(Channel):
    """FIFO delaying the values by `k` communication steps (k = 0 behaves like DirectChannel).

    Before k values have been sent, receive() returns None, so the destinations keep
    their previous (start) values.
    """

    def __init__(self, sources: Sequence[str], destinations: Sequence[str], k: int):
        _check_lengths(sources, destinations)
        if k < 0:
            raise ValueError(f"delay must be >= 0 steps, got {k}")
        self.sources, self.destinations, self.k = tuple(sources), tuple(destinations), int(k)
        self._fifo: deque[tuple[float, ...]] = deque()
        self.sent = 0

    def send(self, step, time, values):
        self._fifo.append(tuple(values))
        self.sent += 1

    def receive(self, step, time):
        if len(self._fifo) <= self.k:
            return None
        return self._fifo.popleft()

    def statistics(self):
        return {"delay_steps": self.k, "sent": self.sent}

    def checkpoint_support(self):
        return None

    def checkpoint_state(self):
        return {"fifo": [list(v) for v in self._fifo], "sent": self.sent}

    def restore_state(self, state):
        self._fifo = deque(tuple(v) for v in state["fifo"])
        self.sent = int(state["sent"])


class Partition(abc.ABC):
    """Instances a plug-in steps itself (an LS-BUS network: FMI 3 FMUs in event mode, with clocks, stepped
    between clock ticks inside a communication step). The execution instantiates them with `event_mode`,
    calls `bind` before the first transfer, `start` after initialization and `step` in place of their doStep
    (at the place of the first of them in the schedule; the others are not stepped on their own)."""

    instances: tuple[str, ...]

    def event_mode(self, instance: str) -> bool:
        """Whether `instance` is instantiated with eventModeUsed = true."""
        return False

    @abc.abstractmethod
    def bind(self, slaves: dict) -> None:
        """The loaded slaves by instance name, before initialization."""

    @abc.abstractmethod
    def start(self, time: float) -> None:
        """After every instance left initialization mode."""

    @abc.abstractmethod
    def step(self, time: float, step: float) -> int:
        """Every instance of the partition from `time` to `time + step`: an FMI status (0 OK)."""


@dataclass
class SectionChannels:
    """What a section hook may return instead of a plain list of channels."""
    channels: list[Channel]
    # called once per communication point, after every transfer (e.g. CAN finish_step)
    after_transfer: Callable[[int, float], None] | None = None
    partitions: list[Partition] = field(default_factory=list)   # instances the plug-in steps itself


# Scenario sections handled by plug-ins (e.g. "can" by orchestrator.can).
# A hook gets (section_table, system_structure, scenario) -- scenario.step is already
# resolved -- and returns a list of channels or a SectionChannels.
ChannelHook = Callable[[dict, object, object], "list[Channel] | SectionChannels"]
_SECTION_HOOKS: dict[str, ChannelHook] = {}
# A section of a fleet scenario (one master, N slaves) is rewritten per slave by its plug-in's
# replicate(table, slaves, replicated instance names, file) -> table; without one it cannot be replicated.
SectionReplicator = Callable[[dict, int, set, str], dict]
_SECTION_REPLICATORS: dict[str, SectionReplicator] = {}


def register_section_hook(section: str, hook: ChannelHook, replicate: SectionReplicator | None = None) -> None:
    """Let a plug-in turn a top-level scenario table (e.g. [can]) into channels (and rewrite it for a fleet)."""
    _SECTION_HOOKS[section] = hook
    if replicate is not None:
        _SECTION_REPLICATORS[section] = replicate


def section_hook(section: str) -> ChannelHook | None:
    return _SECTION_HOOKS.get(section)


def find_section_hook(section: str) -> ChannelHook | None:
    """The hook of a section; if none is registered, `orchestrator.<section>` is imported first (a plug-in
    registers itself on import). None when no plug-in handles the section."""
    hook = section_hook(section)
    if hook is None:
        module = f"orchestrator.{section}"
        try:
            importlib.import_module(module)
        except ModuleNotFoundError as e:
            if e.name != module:
                raise
        hook = section_hook(section)
    return hook


def section_replicator(section: str) -> SectionReplicator | None:
    """How the plug-in of a section rewrites it for a fleet, None if it cannot (or no plug-in handles it)."""
    find_section_hook(section)
    return _SECTION_REPLICATORS.get(section)


def checkpoint_problem(system) -> str | None:
    """Why the channels and after-transfer hooks of `system`, stepped in Python (the Python loop, or callbacks of
    the native one), cannot be checkpointed (None: they can)."""
    for channel in system.channels:
        reason = channel.checkpoint_support()
        if reason is not None:
            return reason
    for hook in system.after_transfer:
        support = getattr(hook, "checkpoint_support", None)
        reason = support() if support is not None else "the system has after-transfer hooks stepped in Python"
        if reason is not None:
            return reason
    return None
