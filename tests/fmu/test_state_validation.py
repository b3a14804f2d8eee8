"""Forged FMU states are refused field by field (issue 14, defect 4), for every FMU by table discovery.

tests/fmu/state_attack.py runs in a subprocess per archive (a crash is a signal, a hang a timeout): it forges
the call-sequence state word (0, Fatal, two bits, unknown bits), every bounded parameter (NaN, +-inf, beyond
min/max; n_substeps = 2e9 among them), the time (NaN, inf, off the drift-free grid) and internal/output values
(NaN), both as serialized buffers (DeserializeFMUState) and written over a genuine in-memory state
(SetFMUState). Each must give Error with a logged message, allocate nothing and leave the instance unchanged;
afterwards the genuine state restores the same outputs, and doStep, Reset and FreeFMUState work."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tests.fmu import fmus

TIMEOUT = 300   # only stops a hung process (a forged n_substeps accepted would hang doStep)


@pytest.mark.parametrize("name,fmi", fmus.ARCHIVES, ids=fmus.ARCHIVE_IDS)
def test_forged_states_are_refused_and_nothing_changes(name, fmi):
    archive = fmus.archive(name, fmi)
    if not archive.exists():
        pytest.fail(f"{archive} is missing: run `make fmus`")
    proc = subprocess.run([sys.executable, "-m", "tests.fmu.state_attack", str(archive)], cwd=fmus.ROOT,
                          capture_output=True, text=True, timeout=TIMEOUT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    checks = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]
    failed = [c for c in checks if not c["ok"]]
    assert not failed, "\n".join(f"{c['check']}: {c['detail']}" for c in failed)
    names = [c["check"] for c in checks]
    for required in ("state word located (Step Mode = 0x4)", "deserialize: call-sequence state word 0x0",
                     "setFMUState in memory: call-sequence state word 0x20", "time located", "deserialize: time = NaN",
                     "reset after the refusals", "freeFMUState of the genuine state", "and restores"):
        assert required in names, f"check {required!r} did not run"
    refused_parameters = [n for n in names if n.startswith("deserialize: parameter ")]
    assert len(refused_parameters) >= 3, names
    if any(v["name"] == "n_substeps" for v in fmus.variables(name)):
        assert "deserialize: parameter n_substeps = 2000000000" in names
