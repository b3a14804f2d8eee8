"""tests/fmpy_logger.collected_messages: after a simulate_fmu with a collecting logger, an FMU that logs through
fmpy's default callbacks works (fmpy's printf proxy pointed back at its default logger). In a subprocess: without
the helper the second call dies with a segmentation fault (fmpy's proxy calls the freed callback)."""
from __future__ import annotations

import subprocess
import sys

from .fmus import ROOT, archive

SCRIPT = """
import fmpy, sys
sys.path.insert(0, {root!r})
from tests.fmpy_logger import collected_messages
with collected_messages() as (logger, messages):
    fmpy.simulate_fmu({fmu!r}, stop_time=0.01, output_interval=0.005, logger=logger)
print("collected", len(messages))
fmpy.simulate_fmu({fmu!r}, stop_time=0.03, output_interval=0.01)   # 10 ms: above its range, logs a warning
print("second done")
"""


def test_default_logging_works_after_a_collecting_logger():
    script = SCRIPT.format(root=str(ROOT), fmu=str(archive("Arm2SlaveController", 2)))
    proc = subprocess.run([sys.executable, "-c", script],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-2000:])
    assert "collected" in proc.stdout and "second done" in proc.stdout
    assert "the largest step at which the default gains" in proc.stdout   # the warning reached fmpy's default logger
