"""The C chain numerics (src_c/rigid/serial_chain.c via ctypes) of robots imported from a URDF against pinocchio,
the field's reference implementation: at 100 random states M (crba), C(q,q')q' (rnea(q, q', 0) - g), g
(computeGeneralizedGravity), inverse dynamics (rnea) and forward dynamics (aba) agree to 1e-10 relative
(||ours - pinocchio|| <= 1e-10 ||pinocchio||, measured: about 1e-15). The URDF is read by our importer
(yourdfpy) and independently by pinocchio's own URDF parser; locked joints by pinocchio's buildReducedModel."""
from __future__ import annotations

import numpy as np
import pytest

from orchestrator.robot.chainlib import ChainModel
from orchestrator.robot.examples import example_urdf
from orchestrator.robot.tables import chain_values
from orchestrator.robot.urdf import load_chain
from tests.robot.conftest import pinocchio_model

RELATIVE = 1e-10
STATES = 100


def cases(prismatic_urdf):
    return {"panda": (example_urdf("panda"), {"tip": "panda_link8"}),
            "ur5": (example_urdf("ur5"), {}),
            "prismatic": (prismatic_urdf, {}),
            "prismatic-locked-j3": (prismatic_urdf, {"joint_names": ["j1", "j2", "j4"]})}


def close(ours, ref) -> float:
    return float(np.linalg.norm(np.asarray(ours) - np.asarray(ref)) / max(np.linalg.norm(ref), 1e-300))


@pytest.mark.parametrize("case", ["panda", "ur5", "prismatic", "prismatic-locked-j3"])
def test_dynamics_agree_with_pinocchio(case, prismatic_urdf):
    import pinocchio as pin
    path, kwargs = cases(prismatic_urdf)[case]
    chain = load_chain(path, **kwargs)
    ours = ChainModel(chain_values(chain), 9.81)
    model = pinocchio_model(path, chain.locked)
    data = model.createData()
    assert model.nq == chain.n and [model.names[i] for i in range(1, model.njoints)] == [j.name for j in chain.joints]
    rng = np.random.default_rng(10)
    worst = {}
    for _ in range(STATES):
        q, v, a = rng.uniform(-1.5, 1.5, chain.n), rng.uniform(-2, 2, chain.n), rng.uniform(-3, 3, chain.n)
        tau = rng.uniform(-20, 20, chain.n)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        g = pin.computeGeneralizedGravity(model, data, q)
        checks = {"M": close(ours.mass_matrix(q), M),
                  "Cqd": close(ours.bias(q, v), pin.rnea(model, data, q, v, np.zeros(chain.n)) - g),
                  "g": close(ours.gravity(q), g),
                  "rnea": close(ours.inverse_dynamics(q, v, a), pin.rnea(model, data, q, v, a)),
                  "aba": close(ours.forward_dynamics(q, v, tau), pin.aba(model, data, q, v, tau))}
        for k, x in checks.items():
            worst[k] = max(worst.get(k, 0.0), x)
    print(case, {k: f"{x:.2e}" for k, x in worst.items()})
    assert all(x <= RELATIVE for x in worst.values()), worst
