"""Internal rates independent of the communication step (src_c/fmi/internal_rate.c).

Every FMU whose table has an internal-rate parameter (servo_period: sampled servo of the master robots;
max_step: maximum integration step of the plants and the continuous-time Flex1 master), found by table
discovery, runs alone under fmpy.simulate_fmu at h = 0.5, 1, 5, 10, 20 ms. Inside doStep the framework runs
whole internal periods at the times start + k P of the FMU's own grid, so every h that is a whole multiple of
P = 0.5 ms must give, at the common points (every 20 ms), the trajectory of stepping at P. Tolerance: 1e-12
relative to max(1, |value|) (measured: bit-identical, differences 0). Steps that are no whole multiple of P (the
servo on its own clock, the drifting t += h of an importer): tests/fmu/test_any_step.py."""
from __future__ import annotations

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from .fmus import ROOT, archive, built_tables, fmubuild

TABLES = built_tables()
RATED = sorted(name for name, t in TABLES.items() if t.internal_step is not None)
MASTERS = [name for name in RATED if name.endswith("MasterRobot")]
STEPS = (5e-4, 1e-3, 5e-3, 1e-2, 2e-2)
COMMON = 2e-2
TOLERANCE = 1e-12


def _simulate(name: str, fmi: int, h: float, **kwargs):
    return fmpy.simulate_fmu(str(archive(name, fmi)), stop_time=2.0, output_interval=h, **kwargs)


def _at_common_points(result) -> tuple[np.ndarray, np.ndarray]:
    k = result["time"] / COMMON
    rows = np.abs(k - np.round(k)) < 1e-6
    columns = [np.asarray(result[c][rows], dtype=float).reshape(int(rows.sum()), -1)
               for c in result.dtype.names if c != "time"]
    return result["time"][rows], np.hstack(columns)


def test_every_master_and_plant_has_an_internal_rate():
    for name, table in TABLES.items():
        if name.endswith(("MasterRobot", "SlavePlant")):
            rate = table.internal_step
            assert rate is not None and rate.start == (5e-4,), name
    assert {"Arm2MasterRobot", "Cft4MasterRobot", "Flex1MasterRobot"} <= set(MASTERS)


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("name", RATED)
def test_whole_multiples_of_the_internal_period_give_the_same_trajectory(name, fmi):
    times, reference = _at_common_points(_simulate(name, fmi, STEPS[0]))
    assert len(times) == 101 and np.all(np.isfinite(reference))
    for h in STEPS[1:]:
        t, values = _at_common_points(_simulate(name, fmi, h))
        np.testing.assert_allclose(t, times, rtol=0, atol=1e-12)
        scale = np.maximum(1.0, np.abs(reference))
        worst = float(np.max(np.abs(values - reference) / scale))
        assert worst <= TOLERANCE, f"{name} FMI {fmi} h = {h}: {worst:g}"


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("name", RATED)
def test_a_step_of_more_than_a_million_internal_steps_is_refused(name, fmi, capsys):
    """Any h > 0 is taken (the servo runs on its own clock), but not one that would take more than 1e6 internal
    steps inside one call (600 s at P = 0.5 ms: 1.2e6): refused with an error naming the count and the rate."""
    rate = TABLES[name].internal_step.name
    with pytest.raises(FMICallException):
        fmpy.simulate_fmu(str(archive(name, fmi)), stop_time=600.0, output_interval=600.0)
    out = capsys.readouterr().out
    assert f"communicationStepSize = 600 s would take 1.2e+06 > 1e+06 internal steps of {rate} = 0.0005 s" in out, out


@pytest.mark.parametrize("name", [n for n in RATED if TABLES[n].internal_step.name == "max_step"])
def test_max_step_divides_any_step_into_equal_internal_steps(name):
    """Documented behaviour for max_step: h = 0.7 ms runs as two internal steps of 0.35 ms. The trajectory
    differs from the 0.5 ms one only by the RK4 error: at the common points (every 3.5 ms) within 1e-6 of
    max(1, |value|)."""
    a = _simulate(name, 2, 5e-4)
    b = _simulate(name, 2, 7e-4)
    ka, kb = np.round(a["time"] / 3.5e-3, 6), np.round(b["time"] / 3.5e-3, 6)
    common = np.intersect1d(ka[ka == np.round(ka)], kb[kb == np.round(kb)])
    assert len(common) > 500
    for column in (c for c in a.dtype.names if c != "time" and a[c].dtype.kind == "f"):
        x = a[column][np.isin(ka, common)]
        y = b[column][np.isin(kb, common)]
        assert np.max(np.abs(x - y) / np.maximum(1.0, np.abs(x))) < 1e-6, column


CONTROLLERS = sorted(name for name, t in TABLES.items() if t.stable_step_max > 0)


def test_every_slave_controller_documents_its_stable_step_range():
    assert {f"{family}SlaveController" for family in ("Flex1", "Arm2", "Cft4")} <= set(CONTROLLERS)
    for name in CONTROLLERS:
        assert f"up to {TABLES[name].stable_step_max} s" in "".join(fmubuild().documentation_html(TABLES[name], 2)
                                                                     .splitlines())


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("name", CONTROLLERS)
def test_a_step_above_the_stable_range_is_warned_through_the_logger(name, fmi, capsys):
    limit = TABLES[name].stable_step_max
    fmpy.simulate_fmu(str(archive(name, fmi)), stop_time=3 * limit, output_interval=limit)
    assert "largest step at which the default gains" not in capsys.readouterr().out
    fmpy.simulate_fmu(str(archive(name, fmi)), stop_time=3 * 1.5 * limit, output_interval=1.5 * limit)
    out = capsys.readouterr().out
    assert f"is above {limit:g} s, the largest step at which the default gains" in out, out


@pytest.mark.parametrize("family", ["arm2", "cft4"])
def test_rigid_stable_step_limit_is_the_tuned_spectral_radius_crossing(family):
    """orchestrator tune's sampled loop (RK4, plant at its max_step) has spectral radius < 1 at the documented
    limit and > 1 a tenth of a millisecond above it."""
    from orchestrator.scenario import load_scenario
    from orchestrator.tuning import tune_scenario
    limit = TABLES[f"{family.capitalize()}SlaveController"].stable_step_max

    def radius(h):
        scenario = load_scenario(ROOT / "scenarios" / f"{family}.toml")
        scenario.step = h
        [tuned] = tune_scenario(scenario)
        return tuned.report.spectral_radius
    assert radius(limit) < 1.0 < radius(limit + 1e-4)


def test_flex1_stable_step_limit_is_measured_on_the_loop(tmp_path):
    """tune has no sampled model of the flexible loop: the limit is measured. At the documented step the flex1
    loop stays bounded (max |e| over the last 10 of 30 s below 0.02, against 0.0078 at 0.5 ms); at twice that
    step it diverges."""
    from orchestrator.execution import run_scenario
    from orchestrator.scenario import load_scenario
    limit = TABLES["Flex1SlaveController"].stable_step_max
    outcome = {}
    for h in (limit, 2 * limit):
        scenario = load_scenario(ROOT / "scenarios" / "flex1.toml")
        scenario.write_csv = scenario.write_plots = False
        scenario.step, scenario.stop_time, scenario.record_interval = h, 30.0, None
        result, memory, _ = run_scenario(scenario, tmp_path / f"h{h}", [])
        late = memory.time > 20.0
        outcome[h] = float(np.max(np.abs(memory["controller.e[1]"][late]))) if result.completed else np.inf
    assert outcome[limit] < 0.02 and not outcome[2 * limit] < 1.0, outcome
