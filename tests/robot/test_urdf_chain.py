"""What the importer makes of URDF details pinocchio's comparison does not cover: continuous joints, limits and
friction, locked joints, the tip."""
from __future__ import annotations

import numpy as np

from orchestrator.robot.urdf import load_chain
from tests.robot import urdfs


def test_continuous_joint_is_an_unlimited_revolute_and_dynamics_become_friction(tmp_path):
    parts = [p.replace('type="revolute"', 'type="continuous"') if p.startswith('<joint name="j4"') else p
             for p in urdfs.prismatic_chain()]
    chain = load_chain(urdfs.write(tmp_path / "c.urdf", parts))
    j1, j2, j4 = chain.joints[0], chain.joints[1], chain.joints[3]
    assert j4.kind == "revolute" and j4.lower is None and j4.upper is None
    assert (j1.lower, j1.upper, j1.velocity, j1.effort) == (-2.0, 2.0, 3.0, 50.0)
    assert (j1.damping, j1.friction) == (0.2, 0.1)
    assert j2.prismatic and np.allclose(j2.axis, np.array([1, 1, 0]) / np.sqrt(2))


def test_locking_and_tip_merge_the_rest_into_the_parent(tmp_path):
    path = urdfs.write(tmp_path / "p.urdf", urdfs.prismatic_chain())
    full = load_chain(path)
    assert [j.name for j in full.joints] == ["j1", "j2", "j3", "j4"] and full.tip == "l4"   # tool (fixed) merged into l4
    short = load_chain(path, tip="l3")
    assert [j.name for j in short.joints] == ["j1", "j2", "j3"] and short.locked == ("j4",)
    # body 3 now carries l3, l4 and the tool: total mass 1.0 + 0.5 + 0.2
    assert np.isclose(short.joints[2].mass, 1.7) and np.isclose(full.joints[3].mass, 0.7)
    locked = load_chain(path, joint_names=["j1", "j3", "j4"])
    assert locked.locked == ("j2",) and np.isclose(locked.joints[0].mass, 2.0 + 1.5 + 0.4)
