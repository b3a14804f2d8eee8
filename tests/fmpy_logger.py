"""fmpy.simulate_fmu(logger=...) in tests, without the crash it leaves behind.

fmpy formats the FMU's printf-style messages in a native proxy that keeps one process-wide pointer to the Python
logger: every simulate_fmu(logger=f) points it at f's ctypes callback, which is freed when simulate_fmu returns.
The next FMU that logs through fmpy's default callbacks (simulate_fmu without a logger) then calls freed memory
and the process dies with a segmentation fault. `collected_messages` points the proxy back at fmpy's default
logger when its block ends. (The orchestrator never uses that proxy: orchestrator/fmu.py has its own.)"""
from __future__ import annotations

import contextlib
import ctypes
from typing import Callable, Iterator

_DEFAULT: list = []      # fmpy's default logger as a ctypes callback, kept alive for the whole process


def _restore_default_logger() -> None:
    from fmpy import fmi2
    try:
        from fmpy.logging import addLoggerProxy
    except Exception:      # no proxy on this platform: nothing to restore
        return
    if not _DEFAULT:
        _DEFAULT.append(fmi2.fmi2CallbackLoggerTYPE(fmi2.printLogMessage))
    callbacks = fmi2.fmi2CallbackFunctions()
    callbacks.logger = _DEFAULT[0]
    addLoggerProxy(ctypes.byref(callbacks))


@contextlib.contextmanager
def collected_messages() -> Iterator[tuple[Callable, list[str]]]:
    """(logger, messages): pass logger to fmpy.simulate_fmu; messages gets every message text (FMI 2 and 3)."""
    messages: list[str] = []

    def logger(*args):     # FMI 2: (env, instance, status, category, message); FMI 3: (env, status, category, message)
        message = args[-1]
        messages.append(message.decode() if isinstance(message, bytes) else str(message))
    try:
        yield logger, messages
    finally:
        _restore_default_logger()
