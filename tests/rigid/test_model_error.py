"""Model error (seed "rigid_master_slave_coordination" §5: coordination "despite obvious model
uncertainties"): the slave controller's masses and inertias +-20 % off the slave plant's still coordinate.
scenarios/arm2_model_error.toml and cft4_model_error.toml carry the +20 % case; -20 % by --set."""
from __future__ import annotations

import pytest

from tests.rigid.helpers import FAMILIES, run, ultimate
from tests.rigid.test_coordination_claims import assert_coordinated

ARM2_PLANT = {"m1": 1.8, "m2": 1.1, "I1": 0.13, "I2": 0.055}                      # robots.md, slave
CFT4_PLANT = {"m1": 6.9, "m2": 3.45, "m4": 2.3, "m5": 1.15, "m_tool": 0.575,       # surrogate §5, slave
              "I2": 0.0345, "I4": 0.0253, "I5": 0.00345}
PLANT = {"arm2": ARM2_PLANT, "cft4": CFT4_PLANT}


def model_overrides(family: str, factor: float) -> list[str]:
    return [f"controller.{k}={v * factor!r}" for k, v in PLANT[family].items()]


@pytest.mark.parametrize("family", ["arm2", "cft4"])
def test_scenario_file_is_the_plus_20_percent_case(family):
    """The scenario's controller parameters are exactly 1.2 x the slave plant's (relative 1e-12: decimal
    rounding of the written values only)."""
    from tests.rigid.helpers import load
    parameters = load(f"{family}_model_error").instances["controller"].parameters
    for key, plant in PLANT[family].items():
        assert parameters[key] == pytest.approx(1.2 * plant, rel=1e-12), key


@pytest.mark.parametrize("family, factor", [("arm2", 1.2), ("arm2", 0.8), ("cft4", 1.2), ("cft4", 0.8)])
def test_coordinates_despite_20_percent_mass_error(family, factor, tmp_path):
    """Both signs: bounded error after the transient (assert_coordinated: no growth between 5...10 s and
    15...20 s, ultimate max |e| <= 5 % of the master's motion). Measured ultimate max |e|:
    arm2 +20 % 15.3 / 5.2 mrad, -20 % 17.1 / 5.2 mrad (nominal 3.6 / 1.6); cft4 +20 % 4.7 mm, 1.8, 2.0,
    3.9 mrad, -20 % 8.5 mm, 2.3, 2.1, 3.6 mrad (nominal 5.6 mm, 2.0, 1.8, 3.7 mrad).
    For arm2 the model error is what limits the coordination: the error must be larger than nominal on
    joint 1 (it is 4x); for cft4 the uncompensated friction dominates and +20 % even helps q1, so no
    ordering is asserted there, only that the parameters reach the controller (q1's error differs from
    nominal by more than 10 %)."""
    overrides = [] if factor == 1.2 else model_overrides(family, factor)
    memory, summary = run(f"{family}_model_error", tmp_path, overrides)
    assert_coordinated(memory, FAMILIES[family])
    nominal_max, _ = ultimate(run(family, tmp_path / "nominal")[1])
    if family == "arm2":
        assert ultimate(summary)[0][0] > 2 * nominal_max[0]
    else:
        assert abs(ultimate(summary)[0][0] / nominal_max[0] - 1.0) > 0.1
