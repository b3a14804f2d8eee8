"""Neither the torque limit nor the stuck-measurement monitor acts in the scenarios of scenarios/: each one, run
with the defaults, gives bit-identical results to the run with every slave controller's tau_max[j] = 1e300 and
stuck_timeout = 0 (limit and monitor off). The start transient holds the largest torques of every scenario
(arm2 251 N m at t < 0.1 s, cft4 3.9e4 N at t = 0), so the first STOP seconds are run.

| scenarios                                  | switched off             | compared columns                   |
|--------------------------------------------|--------------------------|------------------------------------|
| arm2*, cft4*, flex1*, flex2*, panda_flex   | tau_max, stuck_timeout   | every recorded column, exactly     |
| panda, panda_cart, ur5, cft4_lsbus (LIMITED) | stuck_timeout          | every recorded column, exactly     |

The rigid generated robots' scenarios start beyond the URDF effort: the old code clamped there too (tau_max =
effort since the robots were generated), so the limit acts in their first 0.1 s (shown below) and only the monitor
is switched off for them. In cft4_lsbus the controller sees q_m = q_s = 0 until the first CAN FD frames arrive
(0.5 / 1 ms: CanEncoderRx outputs 0 before its first frame), so its torques sit at the limit then. Scenarios needing a host network (hil) are left out; those whose FMUs are not built
(`make robots`) are skipped."""
from __future__ import annotations

import numpy as np
import pytest
from fmpy import read_model_description

from tests.fmu import fmus

SCENARIOS = sorted(p.stem for p in (fmus.ROOT / "scenarios").glob("*.toml"))
STOP = 1.0
LIMITED = {"panda", "panda_cart", "ur5", "cft4_lsbus"}


def _controllers(scenario) -> dict[str, list[float]]:
    """instance -> default tau_max of every slave controller of the scenario."""
    out = {}
    for instance, spec in scenario.instances.items():
        if spec.fmu.name.endswith("SlaveController.fmu"):
            md = read_model_description(str(spec.fmu))
            out[instance] = [float(v.start) for v in md.modelVariables if v.name.startswith("tau_max[")]
    return out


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
    controllers = _controllers(scenario)
    assert controllers and all(controllers.values()), name
    overrides = []
    if guard_off:
        for instance, limits in controllers.items():
            overrides += [f"{instance}.stuck_timeout=0"]
            if name not in LIMITED:
                overrides += [f"{instance}.tau_max[{j + 1}]=1e300" for j in range(len(limits))]
    result, memory, _ = run_scenario(scenario, out, overrides)
    assert result.completed, result.error
    return memory, controllers


@pytest.mark.parametrize("name", [s for s in SCENARIOS if not s.endswith("_hil")])
def test_scenario_identical_with_limit_and_monitor_off(name, tmp_path):
    default, controllers = _run(name, tmp_path / "default", False)
    off, _ = _run(name, tmp_path / "off", True)
    assert default.names == off.names and len(default.names) > 1
    for key in default.names:
        assert np.array_equal(np.asarray(default[key]), np.asarray(off[key]), equal_nan=True), key
    reached = [column for inst, limits in controllers.items() for j, x in enumerate(limits)
               for column in [f"{inst}.tau[{j + 1}]"]
               if column in default.names and np.abs(np.asarray(default[column])).max() == x]
    assert bool(reached) == (name in LIMITED), reached
