"""The orchestrator tests: the shared fixtures of tests/conftest.py, and the independent reference on the path."""
from __future__ import annotations

import sys
from pathlib import Path

from tests.conftest import FLEX1_NAMES, ROOT, fmu_path  # noqa: F401  (imported by the test modules)

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(ROOT / "tests" / "reference"))
