"""Helpers for your own tests of the FMUs and controllers ("virtual CAN tests").

Run a scenario (a shipped scenario's name such as `"flex1_can"`, a path, or a loaded
`orchestrator.scenario.Scenario`) with overrides, get every recorded signal as a numpy array and
the run's summary, inject CAN faults or frames into a route at given times, and assert on the result
with messages that show the numbers:

    from orchestrator.testing import CanDropout, simulate, assert_coordinated, assert_flag_raised

    run = simulate("flex1_can", {"controller.k0": 70}, stop_time=4.0,
                   can_events=[CanDropout("master_encoders", start=2.0, end=2.1)])
    assert_flag_raised(run, "controller.safe_mode", between=(2.0, 2.1))
    assert_coordinated(run, tolerance=0.5)

The pytest plugin (`orchestrator.pytest_plugin`, loaded automatically once the package is
installed) adds fixtures around `simulate` and markers.

CAN events act on one route of the scenario's `[can]` section in a lockstep run (one process):

- `CanDropout`: the route's sender is silent in [start, end) (the route's own `silent` windows);
- `CanCorruption`: every frame the sender submits in [start, end) gets one bit flipped after its
  CRC was computed, so the receiver counts a `crc_errors` and delivers nothing;
- `CanFrame`: one extra frame on the bus at the first communication point at or after `time`,
  sent before the route's own frame of that point: given `counts` it is a valid frame (with the
  route's current sequence counter unless `sequence` is given, so it replaces the genuine sample,
  which then counts as a duplicate), given `data` it is those raw bytes.
"""
from __future__ import annotations

import contextlib
import copy
import dataclasses
import difflib
import math
import os
import socket
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path

import numpy as np

from .channels import Channel, find_section_hook, register_section_hook
from .errors import OrchestratorError
from .execution import run_scenario
from .resources import find_scenario
from .scenario import Scenario, load_scenario
from .ssp import load_ssp

__all__ = ["Simulation", "JointMetrics", "simulate", "CanDropout", "CanCorruption", "CanFrame", "CanEvent",
           "InjectionError", "assert_completed", "assert_coordinated", "assert_ultimate_error_below",
           "assert_rms_error_below", "assert_torque_below", "assert_flag_raised", "assert_flag_never_raised",
           "in_loopback_namespace"]

_TIME_EPS = 1e-9


class InjectionError(OrchestratorError):
    """A CAN event names a route the scenario does not have, or cannot be applied."""

    exit_code = 2


# ---------------------------------------------------------------- CAN events

@dataclasses.dataclass(frozen=True)
class CanDropout:
    """The sender of `route` is silent in [start, end) s (frames sampled then are never sent)."""

    route: str
    start: float
    end: float


@dataclasses.dataclass(frozen=True)
class CanCorruption:
    """Every frame of `route` submitted in [start, end) s has bit `bit` flipped after the CRC."""

    route: str
    start: float
    end: float
    bit: int = 0


@dataclasses.dataclass(frozen=True)
class CanFrame:
    """One extra frame of `route` at the first communication point >= `time` s.

    Give `counts` (one per joint signal of the route; a valid frame, sequence counter `sequence` or
    the route's current one) or raw `data` bytes.
    """

    route: str
    time: float
    counts: tuple[int, ...] | None = None
    data: bytes | None = None
    sequence: int | None = None


CanEvent = CanDropout | CanCorruption | CanFrame


def _check_events(events: Sequence[CanEvent], table: dict | None, file: str) -> None:
    if not events:
        return
    if table is None:
        raise InjectionError(f"{file}: CAN events need a scenario with a [can] section")
    routes = [r.get("name") for r in table.get("route", []) if isinstance(r, dict)]
    for event in events:
        if not isinstance(event, (CanDropout, CanCorruption, CanFrame)):
            raise InjectionError(f"a CAN event must be a CanDropout, CanCorruption or CanFrame, got {event!r}")
        if event.route not in routes:
            raise InjectionError(f"{file}: {type(event).__name__} names route '{event.route}', "
                                 f"the [can] section has {', '.join(map(str, routes)) or 'no routes'}")
        if isinstance(event, (CanDropout, CanCorruption)) and not event.end > event.start:
            raise InjectionError(f"{type(event).__name__} on '{event.route}': end {event.end} must be after "
                                 f"start {event.start}")
        if isinstance(event, CanFrame) and (event.counts is None) == (event.data is None):
            raise InjectionError(f"CanFrame on '{event.route}' at {event.time} s: give counts or data (one of them)")


def _with_dropouts(table: dict, events: Sequence[CanEvent]) -> dict:
    """A copy of the [can] table whose routes carry the dropouts as `silent` windows."""
    table = copy.deepcopy(table)
    for route in table.get("route", []):
        extra = [[e.start, e.end] for e in events if isinstance(e, CanDropout) and e.route == route.get("name")]
        if extra:
            route["silent"] = list(route.get("silent", [])) + extra
    return table


class _CorruptingInjector:
    """Stands in for a route sender's FaultInjector: flips a bit of frames in the windows, then delegates."""

    def __init__(self, injector, windows: Sequence[CanCorruption]) -> None:
        self._injector, self._windows = injector, list(windows)
        self.corrupted_by_test = 0

    def submit(self, frame, now: float) -> None:
        for window in self._windows:
            if window.start <= now < window.end:
                data = bytearray(frame.data)
                if not 0 <= window.bit < 8 * len(data):
                    raise InjectionError(f"CanCorruption on '{window.route}': bit {window.bit} is outside the "
                                         f"{len(data)}-byte frame")
                data[window.bit // 8] ^= 1 << (window.bit % 8)
                frame = dataclasses.replace(frame, data=bytes(data))
                self.corrupted_by_test += 1
        self._injector.submit(frame, now)

    def __getattr__(self, name: str):
        return getattr(self._injector, name)


class _InjectingChannel(Channel):
    """A route channel of the CAN adapter with the test's corruptions and extra frames."""

    def __init__(self, route_channel, events: Sequence[CanEvent]) -> None:
        self.inner = route_channel
        self.name = route_channel.name
        self.sources, self.destinations = route_channel.sources, route_channel.destinations
        self._frames = sorted((e for e in events if isinstance(e, CanFrame)), key=lambda e: e.time)
        self._corruptions = [e for e in events if isinstance(e, CanCorruption)]
        self._injector: _CorruptingInjector | None = None
        self.frames_injected = 0

    def _can_channel(self):
        return self.inner.session.open()[self.inner.index]

    def send(self, step, time, values):
        channel = self._can_channel()
        if self._corruptions and self._injector is None:
            self._injector = channel.sender.injector = _CorruptingInjector(channel.sender.injector, self._corruptions)
        while self._frames and self._frames[0].time <= time + _TIME_EPS:
            self._transmit(channel, self._frames.pop(0), step, time)
        self.inner.send(step, time, values)

    def _transmit(self, channel, event: CanFrame, step: int, time: float) -> None:
        from .can.faults import WireFrame     # the CAN adapter (python-can, cantools) only for CAN events
        data = event.data
        if data is None:
            sequence = event.sequence if event.sequence is not None else step // channel.timing.period_steps
            data, _ = channel.codec.encode(list(event.counts), sequence % 256)
        channel.transport.transmit([WireFrame(channel.route.frame_id, bytes(data), channel.route.fd, time)], time)
        self.frames_injected += 1

    def receive(self, step, time):
        return self.inner.receive(step, time)

    def fault_outputs(self):
        return self.inner.fault_outputs()

    def statistics(self):
        injected = {"frames": self.frames_injected,
                    "corrupted": self._injector.corrupted_by_test if self._injector else 0}
        return {**self.inner.statistics(), "injected_by_test": injected}

    def close(self):
        self.inner.close()


@contextlib.contextmanager
def _can_events_installed(events: Sequence[CanEvent]) -> Iterator[None]:
    """The [can] section hook, for the duration of one run, applying `events` to the routes it makes."""
    if not events:
        yield
        return
    original = find_section_hook("can")      # imports orchestrator.can, which registers it

    def hook(table, system, scenario, *more):
        made = original(_with_dropouts(table, events), system, scenario, *more)
        for i, channel in enumerate(made.channels):
            mine = [e for e in events if e.route == getattr(channel, "name", None)]
            if mine and getattr(channel, "sends", False) and hasattr(channel, "session"):
                made.channels[i] = _InjectingChannel(channel, mine)
        return made

    register_section_hook("can", hook)
    try:
        yield
    finally:
        register_section_hook("can", original)


# ---------------------------------------------------------------- running

@dataclasses.dataclass(frozen=True)
class JointMetrics:
    """The coordination metrics of one joint, as in summary.json (NaN where not recorded).

    With one master and N slaves (a `[fleet]`) each value is the worst over the slaves and `errors`
    names the error signal of every slave.
    """

    joint: int
    errors: tuple[str, ...]         # the recorded error signal(s), e.g. ("controller.e[1]",)
    max_abs_error: float
    max_abs_error_last_half: float
    rms_error_last_half: float
    max_abs_torque: float


@dataclasses.dataclass
class Simulation:
    """One finished (or failed) run: the signals as numpy arrays, the summary, the metrics."""

    scenario: object                # orchestrator.scenario.Scenario, overrides applied
    result: object                  # orchestrator.execution.RunResult
    summary: dict                   # what summary.json holds
    signals: dict[str, np.ndarray]  # "time" and every recorded "instance.variable" (and can.<route>.fault)
    output_dir: Path

    @property
    def completed(self) -> bool:
        return bool(self.result.completed)

    @property
    def time(self) -> np.ndarray:
        return self.signals["time"]

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.signals[name]
        except KeyError:
            close = difflib.get_close_matches(name, list(self.signals), n=3)
            hint = f" (close: {', '.join(close)})" if close else ""
            raise KeyError(f"'{name}' was not recorded{hint}") from None

    def __contains__(self, name: str) -> bool:
        return name in self.signals

    @property
    def joints(self) -> list[JointMetrics]:
        """Per joint the coordination metrics of summary.json (whole run, last half; fleets: worst slave)."""
        metrics = self.summary["metrics"]
        per_slave = [metrics.get("joints", [])] if "slaves" not in metrics else \
            [slave["joints"] for slave in metrics["slaves"]]
        nan = float("nan")
        return [JointMetrics(j["joint"], tuple(e["error"] for joints in per_slave for e in joints
                                               if e["joint"] == j["joint"] and "error" in e),
                             _num(j.get("max_abs_error", nan)), _num(j.get("max_abs_error_last_half", nan)),
                             _num(j.get("rms_error_last_half", nan)), _num(j.get("max_abs_torque", nan)))
                for j in metrics.get("joints", [])]

    def max_abs_error_after(self, after: float) -> dict[int, float]:
        """Per joint, max |e| over the samples at t >= after (fleets: over every slave)."""
        later = self.time >= after - _TIME_EPS
        return {j.joint: max(_max_abs(self[name][later]) for name in j.errors) for j in self.joints if j.errors}

    def intervals(self, name: str) -> list[tuple[float, float | None]]:
        """Where the 0/1 signal `name` is raised: [(first sample at 1, first sample back at 0 or None)]."""
        raised = self[name] > 0.5
        edges = np.flatnonzero(np.diff(np.concatenate([[False], raised, [False]]).astype(np.int8)))
        time = self.time
        return [(float(time[a]), float(time[b]) if b < len(time) else None) for a, b in zip(edges[::2], edges[1::2])]

    def channel(self, route: str) -> dict:
        """The statistics of a CAN route (summary.json `channels`): sender, receiver counters, injected."""
        for entry in self.summary.get("channels", []):
            if entry.get("route") == route:
                return entry
        routes = [e.get("route") for e in self.summary.get("channels", []) if e.get("route")]
        raise KeyError(f"no CAN route '{route}' in this run (routes: {', '.join(routes) or 'none'})")


def _num(value) -> float:
    return float("nan") if value is None else float(value)


def _max_abs(values: np.ndarray) -> float:
    return float(np.max(np.abs(values))) if len(values) else float("nan")


def _load(scenario):
    if isinstance(scenario, Scenario):
        import copy
        return copy.deepcopy(scenario)     # simulate sets stop time, step, csv on its own copy
    path = find_scenario(scenario)
    if path.suffix.lower() == ".ssp":
        return load_ssp(path)
    return load_scenario(path)


def _override_texts(overrides: Mapping[str, object] | Sequence[str] | None) -> list[str]:
    if overrides is None:
        return []
    if isinstance(overrides, Mapping):
        return [f"{name}={str(value).lower() if isinstance(value, (bool, np.bool_)) else str(value)}"
                for name, value in overrides.items()]
    return list(overrides)


def simulate(scenario, overrides: Mapping[str, object] | Sequence[str] | None = None, *,
             stop_time: float | None = None, step: float | None = None, output_dir: str | Path | None = None,
             can_events: Sequence[CanEvent] = (), write_files: bool = False, native: bool = True) -> Simulation:
    """Run `scenario` and return a `Simulation` (also when the run failed: see `assert_completed`).

    `scenario`: a shipped scenario's name (`"flex1"`), a .toml/.ssp path or a loaded Scenario.
    `overrides`: `{"controller.k0": 70, "controller.Kp[1]": 800.0}` or `["controller.k0=70", ...]`,
    as `--set` on the command line. `output_dir` receives summary.json (default: the scenario's
    results directory); `write_files` also writes results.csv and the plots there.
    Bad input (scenario, overrides, events) raises `orchestrator.OrchestratorError` subclasses.
    """
    loaded = _load(scenario)
    if stop_time is not None:
        loaded.stop_time = float(stop_time)
    if step is not None:
        loaded.step = float(step)
    loaded.write_csv = loaded.write_csv and write_files
    _check_events(can_events, loaded.extra_sections.get("can"), str(loaded.file))
    directory = Path(output_dir) if output_dir is not None else loaded.results_dir
    with _can_events_installed(list(can_events)):
        result, memory, summary = run_scenario(loaded, directory, _override_texts(overrides),
                                               plots=write_files and loaded.write_plots, native=native)
    signals = {name: np.array(values) for name, values in memory.as_dict().items()}
    return Simulation(loaded, result, summary, signals, directory)


# ---------------------------------------------------------------- assertions

def _joint_lines(values: dict[int, float], bound: float, what: str, strict: bool = True) -> list[str]:
    """One line per joint: the value, the comparison as it came out, the bound."""
    def relation(v: float) -> str:
        if strict:
            return "<" if v < bound else ">="
        return "<=" if v <= bound else ">"
    return [f"joint {j}: {what} = {v:.6g} {relation(v)} {bound:.6g}" for j, v in values.items()]


def assert_completed(sim: Simulation) -> None:
    """The run reached its stop time."""
    __tracebackhide__ = True
    if not sim.completed:
        raise AssertionError(f"the run stopped at t = {sim.result.time_reached:.9g} s "
                             f"(step {sim.result.steps_done} of {sim.result.total_steps}): {sim.result.error}")


def _error_metrics(sim: Simulation, after: float) -> dict[int, float]:
    __tracebackhide__ = True
    values = sim.max_abs_error_after(after)
    if not values:
        raise AssertionError("this run recorded no coordination error signal ([metrics] error)")
    return values


def assert_coordinated(sim: Simulation, tolerance: float, *, after: float | None = None) -> None:
    """The run completed, every error sample is finite, and per joint max |e| <= tolerance from `after` on.

    `after` defaults to the middle of the run (the "last half" of summary.json).
    """
    __tracebackhide__ = True
    assert_completed(sim)
    after = sim.summary["metrics"].get("last_half_from", 0.0) if after is None else after
    values = _error_metrics(sim, after)
    infinite = [j.joint for j in sim.joints if not all(np.all(np.isfinite(sim[name])) for name in j.errors)]
    lines = _joint_lines(values, tolerance, f"max |e| for t >= {after:g} s", strict=False)
    if infinite or not all(v <= tolerance for v in values.values()):
        extra = [f"joint {j}: non-finite error samples" for j in infinite]
        raise AssertionError("not coordinated:\n  " + "\n  ".join(lines + extra))


def assert_ultimate_error_below(sim: Simulation, bound: float, *, after: float | None = None) -> None:
    """Per joint, the ultimate error (max |e| over the end of the run, t >= after) is below `bound`.

    `after` defaults to the last 10 % of the run.
    """
    __tracebackhide__ = True
    time = sim.time
    if after is None:
        after = time[0] + 0.9 * (time[-1] - time[0]) if len(time) else 0.0
    values = _error_metrics(sim, after)
    if not all(v < bound for v in values.values()):
        lines = _joint_lines(values, bound, f"max |e| for t >= {after:g} s")
        overall = ", ".join(f"joint {j.joint}: {j.max_abs_error:.6g}" for j in sim.joints)
        raise AssertionError("ultimate error not below the bound:\n  " + "\n  ".join(lines)
                             + f"\n  (max |e| over the whole run: {overall})")


def assert_rms_error_below(sim: Simulation, bound: float) -> None:
    """Per joint, the RMS of e over the last half of the run is below `bound`."""
    __tracebackhide__ = True
    values = {j.joint: j.rms_error_last_half for j in sim.joints if j.errors}
    if not values or not all(v < bound for v in values.values()):
        lines = _joint_lines(values, bound, "RMS e over the last half") or ["no error signal recorded"]
        raise AssertionError("RMS error not below the bound:\n  " + "\n  ".join(lines))


def assert_torque_below(sim: Simulation, limit: float) -> None:
    """Per joint, max |tau| of the slave over the whole run is below `limit`."""
    __tracebackhide__ = True
    values = {j.joint: j.max_abs_torque for j in sim.joints if math.isfinite(j.max_abs_torque)}
    if not values or not all(v < limit for v in values.values()):
        lines = _joint_lines(values, limit, "max |tau|") or ["no torque signal recorded"]
        raise AssertionError("torque not below the limit:\n  " + "\n  ".join(lines))


def _rises(sim: Simulation, name: str) -> np.ndarray:
    values = sim[name]
    raised = values > 0.5
    return sim.time[raised & ~np.concatenate([[False], raised[:-1]])]


def assert_flag_raised(sim: Simulation, name: str, *, between: tuple[float, float] | None = None) -> float:
    """The 0/1 signal `name` rises (to 1) at least once, in [between[0], between[1]] if given; returns
    the first such time."""
    __tracebackhide__ = True
    rises = _rises(sim, name)
    if between is not None:
        rises = rises[(rises >= between[0] - _TIME_EPS) & (rises <= between[1] + _TIME_EPS)]
    if not len(rises):
        window = f" in [{between[0]:g}, {between[1]:g}] s" if between is not None else ""
        all_rises = ", ".join(f"{t:.6g}" for t in _rises(sim, name)[:5]) or "never"
        raise AssertionError(f"{name} was not raised{window} (raised at: {all_rises} s; "
                             f"recorded {sim.time[0]:g} .. {sim.time[-1]:g} s)")
    return float(rises[0])


def assert_flag_never_raised(sim: Simulation, name: str) -> None:
    """The 0/1 signal `name` stays 0 over the whole run."""
    __tracebackhide__ = True
    values = sim[name]
    raised = sim.time[values > 0.5]
    if len(raised):
        raise AssertionError(f"{name} was raised for {len(raised)} recorded samples, first at t = {raised[0]:.6g} s")


# ---------------------------------------------------------------- environment

def in_loopback_namespace() -> bool:
    """True when every network interface but `lo` is down (a `unshare --net` namespace).

    Only there the CAN adapter opens `udp_multicast` buses (see the README's CAN section).
    """
    for _, name in socket.if_nameindex():
        if name == "lo":
            continue
        try:
            with open(os.path.join("/sys/class/net", name, "operstate"), encoding="ascii") as f:
                if f.read().strip() != "down":
                    return False
        except OSError:
            return False
    return True
