"""Each fuzz harness (fuzz/) runs for a short bounded time from its seed corpus and must end clean: no crash,
sanitizer report (ASan, UBSan with float-cast-overflow, LeakSanitizer), uncaught Python exception, timeout or
out-of-memory. Each run first replays its whole seed corpus (fuzz/corpus/, the inputs of earlier campaigns and
findings: checked), then mutates for its budget; the budgets add up to 40 s (FUZZ_TEST_SECONDS=N overrides
each): on an idle machine some 50 000 executions of each FMI harness after its ~580 seeds, 350 000 of the CAN codec,
70 000 of the scenario loader; a longer campaign is `make fuzz-long FUZZ_TIME=3600`. A slow machine only makes fewer
executions, never a failure."""
from __future__ import annotations

import json
import os

import pytest

from fuzz import run as fuzz_run

SECONDS = {"fmi2": 12, "fmi3": 12, "lsbus": 5, "can": 5, "scenario": 6}


@pytest.mark.parametrize("name", list(SECONDS))
def test_fuzz_harness_runs_clean(name, tmp_path):
    seconds = int(os.environ.get("FUZZ_TEST_SECONDS", SECONDS[name]))
    outcome = fuzz_run.run(name, seconds, work=tmp_path / "corpus")
    stats = fuzz_run.BUILD / f"stats-{name}.json"
    stats.write_text(json.dumps({"executions": outcome.executions, "coverage": outcome.coverage,
                                 "features": outcome.features, "corpus": outcome.corpus, "seconds": seconds}))
    assert outcome.clean, f"{name}: exit {outcome.returncode}, {outcome.finding}\n{outcome.log_tail}"
    assert outcome.seeds_done, f"{name}: the seed corpus did not run to its end\n{outcome.log_tail}"
    assert outcome.coverage > 0


def test_the_leak_checker_is_live(tmp_path, monkeypatch):
    """A harness that loses one FMU state per input must be reported (so a disabled LeakSanitizer cannot pass)."""
    monkeypatch.setitem(fuzz_run.HARNESSES["fmi2"].env, "FUZZ_LOSE_STATE", "1")
    outcome = fuzz_run.run("fmi2", 10, work=tmp_path / "corpus")
    assert not outcome.clean and "LeakSanitizer" in outcome.finding + outcome.log_tail, outcome.log_tail
