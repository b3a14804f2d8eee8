"""Fixtures of the URDF robot tests: example-robot-data URDFs and pinocchio reduced models."""
from __future__ import annotations

import numpy as np
import pytest

from tests.robot import urdfs


@pytest.fixture(scope="session")
def prismatic_urdf(tmp_path_factory):
    return urdfs.write(tmp_path_factory.mktemp("urdf") / "prismatic.urdf", urdfs.prismatic_chain())


def pinocchio_model(path, locked_names=(), mass_scale: float = 1.0):
    """pinocchio's model of the URDF with the named joints locked at 0 (buildReducedModel), masses scaled."""
    import pinocchio as pin
    full = pin.buildModelFromUrdf(str(path))
    if locked_names:
        full = pin.buildReducedModel(full, [full.getJointId(n) for n in locked_names], pin.neutral(full))
    if mass_scale != 1.0:
        for i in range(1, full.njoints):
            inertia = full.inertias[i]
            full.inertias[i] = pin.Inertia(inertia.mass * mass_scale, inertia.lever,
                                           np.asarray(inertia.inertia) * mass_scale)
    return full
