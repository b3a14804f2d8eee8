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


def test_snapped_rotations_are_exact_and_change_the_dynamics_below_1e_12():
    """The rigid builds' chain (snap_rotations): the Panda's rpy = +-pi/2 rotations carry 6.1e-17 for their zeros;
    snapped, every entry is 0 or +-1 (those within 1e-15 of one), the rest unchanged, and M, C(q, v) v, g of the
    generic chain (C, build/robot/librigidchain.so) stay within 1e-12 relative of the URDF's own numbers."""
    import numpy as np

    from orchestrator.robot.chainlib import ChainModel
    from orchestrator.robot.examples import example_urdf
    from orchestrator.robot.tables import chain_values
    from orchestrator.robot.urdf import load_chain
    raw = load_chain(example_urdf("panda"), tip="panda_link8")
    snap = load_chain(example_urdf("panda"), tip="panda_link8", snap_rotations=True)
    moved = 0
    for a, b in zip(raw.joints, snap.joints):
        for x, y in zip(a.rot, b.rot):
            assert y == x or (y in (0.0, 1.0, -1.0) and abs(x - y) < 1e-15)
            moved += y != x
        assert a.origin == b.origin and a.inertia == b.inertia and a.com == b.com
    assert moved >= 12   # two 6.1e-17 entries in each of the six rotated frames
    models = [ChainModel(chain_values(c)) for c in (raw, snap)]
    rng = np.random.default_rng(7)
    for _ in range(100):
        q, v = rng.uniform(-2, 2, 7), rng.uniform(-2, 2, 7)
        for f in ("mass_matrix", "gravity"):
            A, B = (getattr(m, f)(q) for m in models)
            assert np.abs(A - B).max() <= 1e-12 * np.abs(A).max()
        A, B = (m.bias(q, v) for m in models)
        assert np.abs(A - B).max() <= 1e-12 * np.abs(A).max()
