"""Neither the torque limit nor the stuck-measurement monitor acts in any scenario of scenarios/: each one, run
with the defaults, gives bit-identical results to the run with every slave controller's tau_max[j] = 1e300 and
stuck_timeout = 0 (limit and monitor off). The start transient holds the largest torques of every scenario
(arm2 251 N m at t < 0.1 s, cft4 3.9e4 N at t = 0), so the first STOP seconds are run. Compared columns:

| scenario family | columns                                                                   |
|-----------------|---------------------------------------------------------------------------|
| every one       | every recorded column (master, slave, controller, CAN statistics), exactly |

Scenarios needing a host network (hil) or FMUs not built here (`make robots`: panda, ur5) are skipped."""
from __future__ import annotations

import numpy as np
import pytest

from tests.fmu import fmus

SCENARIOS = sorted(p.stem for p in (fmus.ROOT / "scenarios").glob("*.toml"))
STOP = 1.0


def _run(name: str, out, guard_off: bool):
    from orchestrator.execution import run_scenario
    from orchestrator.scenario import load_scenario
    scenario = load_scenario(fmus.ROOT / "scenarios" / f"{name}.toml")
    missing = [i.fmu for i in scenario.instances.values() if not i.fmu.is_file()]
    if missing:
        pytest.skip(f"{missing[0]} not built")
    scenario.write_csv = False
    scenario.write_plots = False
    scenario.record_interval = None
    scenario.stop_time = STOP
    overrides = []
    if guard_off:
        for instance, spec in scenario.instances.items():
            if spec.fmu.name.endswith("SlaveController.fmu"):
                controller = spec.fmu.name.removesuffix(".fmu")
                n = fmus.joints(controller) if controller in fmus.TABLES else 7
                overrides += [f"{instance}.stuck_timeout=0"] + [f"{instance}.tau_max[{j + 1}]=1e300" for j in range(n)]
        assert overrides, name
    result, memory, _ = run_scenario(scenario, out, overrides)
    assert result.completed, result.error
    return memory


@pytest.mark.parametrize("name", [s for s in SCENARIOS if not s.endswith("_hil")])
def test_scenario_identical_with_limit_and_monitor_off(name, tmp_path):
    default = _run(name, tmp_path / "default", False)
    off = _run(name, tmp_path / "off", True)
    assert default.names == off.names and len(default.names) > 1
    for key in default.names:
        assert np.array_equal(np.asarray(default[key]), np.asarray(off[key]), equal_nan=True), key
