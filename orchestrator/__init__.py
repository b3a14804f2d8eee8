"""FMI co-simulation master for master-slave robot synchronization.

Layers (as in libcosim): slave (`fmu`), system structure (`system`, `scenario`),
algorithm (`algorithm`), execution (`execution`), observers (`recorder`).
"""
from .errors import (ChannelError, FmuCallError, FmuError, OrchestratorError, ScenarioError,
                     SspError, ValidationError)

__all__ = ["OrchestratorError", "ScenarioError", "ValidationError", "FmuError", "FmuCallError",
           "SspError", "ChannelError"]
__version__ = "0.1.0"
