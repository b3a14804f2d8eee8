"""The generated elastic-joint Panda (scenarios/panda_flex.toml: K from the URDF, J, B of robots/panda.flex.toml,
slave masses x 1.15, the §8 gains on every joint) synchronizes under the flexible controller (17)-(24).
20 s at 2 kHz (about 40 s of CPU: the slowest test of tests/robot). Judged on 10...20 s (the observers start
off and the §8 master gains are slow): no growth (max |e| over 15...20 s <= 1.1 x over 10...15 s) and small
(max |e| over 15...20 s <= 10 % of the master's range of motion there). Measured over 25...30 s of a 30 s run:
0.029, 0.0075, 0.027, 0.0069, 0.012, 0.0078, 0.0093 rad (joints 1..7), periodic from 15 s on; the §7
prediction a w^4 |D(jw)/lambda(jw)| for q_m = q_d is 0.0057...0.0076 rad: joints 2, 4, 6, 7 are close to it,
the vertical-axis joints 1, 3, 5 are 1.6...3.8 x above."""
from __future__ import annotations

import numpy as np

from tests.robot.conftest import run_generated


def test_elastic_panda_synchronizes(tmp_path):
    memory, _ = run_generated("PandaFlex", "panda_flex", tmp_path)
    t = memory.time
    early, late = (t >= 10.0) & (t < 15.0), t >= 15.0
    for i in range(1, 8):
        e = np.abs(memory[f"controller.e[{i}]"])
        assert np.all(np.isfinite(e))
        motion = np.ptp(memory[f"master.q[{i}]"][late])
        assert e[late].max() <= 1.1 * e[early].max(), i
        assert e[late].max() <= 0.1 * motion, (i, e[late].max(), motion)
