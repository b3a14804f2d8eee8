"""Typed exception tree of the orchestrator.

Every error the user can cause carries a one-line message naming the file, key
or instance and the reason; the CLI prints it and exits non-zero.
"""
from __future__ import annotations

__all__ = ["OrchestratorError", "ScenarioError", "ValidationError", "FmuError", "FmuCallError", "SspError",
           "ChannelError", "InterruptedRun"]


class OrchestratorError(Exception):
    """Base of every error the orchestrator raises on purpose."""

    exit_code = 1


class ScenarioError(OrchestratorError):
    """A scenario file cannot be read: syntax, unknown key, wrong type, bad value."""

    exit_code = 2

    def __init__(self, file: str, key: str | None, reason: str, line: int | None = None):
        self.file, self.key, self.reason, self.line = file, key, reason, line
        where = file if line is None else f"{file}:{line}"
        if key:
            where += f": {key}"
        super().__init__(f"{where}: {reason}")


class ValidationError(OrchestratorError):
    """The system structure has problems (list of `Problem`) found before running."""

    exit_code = 3

    def __init__(self, problems: list, source: str | None = None):
        self.problems = list(problems)
        self.source = source
        first = self.problems[0] if self.problems else "no details"
        more = len(self.problems) - 1
        prefix = f"{source}: " if source else ""
        suffix = f" (and {more} more problem{'s' if more > 1 else ''})" if more > 0 else ""
        super().__init__(f"{prefix}{first}{suffix}")


class FmuError(OrchestratorError):
    """An FMU file cannot be loaded, or an FMU call returned an error."""

    exit_code = 4

    def __init__(self, where: str, reason: str, time: float | None = None, step: int | None = None):
        self.where, self.reason, self.time, self.step = where, reason, time, step
        at = f" at t={time:.9g} s (step {step})" if time is not None else ""
        super().__init__(f"{where}: {reason}{at}")


class FmuCallError(FmuError):
    """An FMI function returned fmiError/fmiFatal (or fmi2Discard/terminate on a step)."""

    def __init__(self, instance: str, function: str, status: int, message: str = "",
                 time: float | None = None, step: int | None = None):
        self.instance, self.function, self.status, self.message = instance, function, status, message
        label = {0: "ok", 1: "warning", 2: "discard", 3: "error", 4: "fatal", 5: "pending"}.get(status, "illegal")
        reason = f"{function} returned {label} ({status})"
        if message:
            reason += f": {message}"
        super().__init__(f"instance '{instance}'", reason, time, step)


class SspError(OrchestratorError):
    """An SSP archive cannot be written or read."""

    exit_code = 5


class OutputError(OrchestratorError):
    """The results directory cannot be used (a file, not writable, someone else's files)."""

    exit_code = 6


class ChannelError(OrchestratorError):
    """A channel was set up wrongly or failed during the run."""


class InterruptedRun(OrchestratorError):
    """The user stopped the run (Ctrl-C: exit 130, SIGTERM: 143); results so far are kept (or checkpointed)."""

    exit_code = 130

    def __init__(self, message: str = "interrupted by the user", exit_code: int = 130):
        super().__init__(message)
        self.exit_code = exit_code


class CheckpointError(OrchestratorError):
    """A checkpoint cannot be written or resumed from: names the file (or the run) and the reason."""

    exit_code = 7

    def __init__(self, where: str, reason: str):
        self.where, self.reason = where, reason
        super().__init__(f"{where}: {reason}")


class RobotError(OrchestratorError):
    """A robot description (URDF) cannot become an FMU family: names the file, link or joint and the reason."""

    exit_code = 6

    def __init__(self, file: str, reason: str):
        self.file, self.reason = file, reason
        super().__init__(f"{file}: {reason}")


class StepSizeError(OrchestratorError):
    """A slave plant and controller cannot be linearized as a sampled loop, or the loop is not stable at the
    smallest step tried (orchestrator.stepsize)."""
