"""FMI co-simulation master for master-slave robot synchronization (robosync).

Layers (as in libcosim): slave (`fmu`), system structure (`system`, `scenario`),
algorithm (`algorithm`), observers (`recorder`), execution (`execution`); the whole table, checked by
import-linter, is in orchestrator/README.md.

The Python API, for scripts and tests (the names below are imported on first use):

- `orchestrator.load_scenario` reads a scenario file into a `orchestrator.Scenario`;
- `orchestrator.run_scenario` runs it and returns a `orchestrator.RunResult`, the recorded
  signals and the summary;
- `orchestrator.simulate` (from `orchestrator.testing`) does both for a shipped scenario's name or
  a path, with overrides and CAN events, and returns a `orchestrator.Simulation` of numpy arrays;
- `orchestrator.testing` has the assert helpers, `orchestrator.pytest_plugin` the pytest fixtures,
  `orchestrator.resources` finds the installed FMUs and scenarios, `orchestrator.can` is the CAN adapter;
- every error raised on purpose is an `orchestrator.OrchestratorError`.
"""
from .errors import (ChannelError, FmuCallError, FmuError, OrchestratorError, ScenarioError,
                     SspError, ValidationError)

__version__ = "0.1.0"      # the one place of the version (pyproject.toml reads it)

__all__ = ["OrchestratorError", "ScenarioError", "ValidationError", "FmuError", "FmuCallError",
           "SspError", "ChannelError", "load_scenario", "Scenario", "run_scenario", "RunResult",
           "simulate", "Simulation"]

_LAZY = {"load_scenario": "scenario", "Scenario": "scenario", "run_scenario": "execution",
         "RunResult": "execution", "simulate": "testing", "Simulation": "testing"}


def __getattr__(name: str):
    """The API names import their module on first use (the command line stays quick to start)."""
    if name in _LAZY:
        import importlib
        value = globals()[name] = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
        return value
    raise AttributeError(f"module 'orchestrator' has no attribute '{name}'")
