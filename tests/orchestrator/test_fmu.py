"""Slave layer: descriptions (FMI 2 scalars, FMI 3 arrays flattened), get/set by name, IoBlocks."""
from __future__ import annotations

import math

import pytest

from conftest import fmu_path
from orchestrator.errors import FmuCallError, FmuError
from orchestrator.fmu import FmuSlave, read_description


@pytest.mark.parametrize("version", [2, 3])
def test_description_flattens_vectors_and_reads_feedthrough(version):
    d = read_description(fmu_path(version, "Flex1SlaveController"))
    assert d.fmi_version == version and d.model_identifier == "Flex1SlaveController"
    assert d.default_step == 5e-4
    assert d.expand("q_m") == ("q_m[1]",) and d.expand("k0") == ("k0",) and d.expand("nope") is None
    q_m = d.variables["q_m[1]"]
    assert (q_m.kind, q_m.causality, q_m.unit, q_m.start) == ("real", "input", "rad", 0.0)
    assert d.feedthrough["tau[1]"] == {"q_m[1]", "q_s[1]", "sensor_fault"} and d.feedthrough["e_hat[1]"] == frozenset()
    assert d.variables["observer_held_torque"].kind == "bool"
    assert d.variables["n_substeps"].kind == "int"
    plant = read_description(fmu_path(version, "Flex1SlavePlant"))
    assert not plant.has_feedthrough


@pytest.mark.parametrize("version", [2, 3])
def test_slave_get_set_by_name_and_blocks(version):
    slave = FmuSlave(read_description(fmu_path(version, "Flex1SlavePlant")), "slave")
    try:
        slave.instantiate()
        slave.setup(0.0, 1.0)
        slave.set_values({"q0[1]": 0.25, "theta0[1]": 0.25, "n_substeps": 2})
        slave.enter_initialization()
        slave.exit_initialization()
        assert slave.get("q[1]") == 0.25 and slave.get("n_substeps") == 2
        tau = slave.io_block(["tau[1]"], for_input=True)
        outputs = slave.io_block(["q[1]", "qd[1]"], for_input=False)
        tau.values[tau.offsets[0]] = 0.0
        assert tau.transfer() == 0
        step = slave.stepper()
        assert step(0.0, 1e-3) == 0
        assert outputs.transfer() == 0
        q, qd = (outputs.values[i] for i in outputs.offsets)
        # from rest with the spring relaxed only gravity acts: q'' = -(m g0 l / 2) sin(q0) / M
        qdd = -0.5 * 1.0 * 9.81 * 1.0 * math.sin(0.25) / 0.4
        assert qd == pytest.approx(qdd * 1e-3, rel=1e-3)
        assert q - 0.25 == pytest.approx(0.5 * qdd * 1e-6, rel=1e-3)
        with pytest.raises(FmuCallError, match="n_substeps .* cannot be set in state Step Mode"):
            slave.set_values({"n_substeps": 0})
        with pytest.raises(FmuError, match="no variable named 'nope'"):
            slave.get("nope")
    finally:
        slave.close()
        slave.close()                        # twice is harmless


def test_not_an_fmu(tmp_path):
    fake = tmp_path / "broken.fmu"
    fake.write_text("not a zip")
    with pytest.raises(FmuError, match="broken.fmu.*cannot read modelDescription.xml"):
        read_description(fake)
    with pytest.raises(FmuError, match="not found"):
        read_description(tmp_path / "missing.fmu")


def test_native_plan_is_plain_data_with_the_fmus_value_references(flex1):
    import json
    from orchestrator.algorithm import compile_schedule, native_plan
    from orchestrator.execution import prepare
    system, _, _ = prepare(flex1)
    plan = json.loads(json.dumps(native_plan(compile_schedule(system, "gauss-seidel", ["controller.e[1]"]), system)))
    for block in plan["blocks"]:
        description = system.instances[plan["instances"][block["instance"]]].description
        assert block["vrs"] == [description.variables[n].vr for n in block["names"]]
    order = [(op["kind"], plan["instances"][op["target"]]) for op in plan["operations"]]
    assert order == [("read", "master"), ("read", "slave"), ("write", "controller"), ("read", "controller"),
                     ("write", "slave")]
    write_controller = plan["operations"][2]
    assert len(write_controller["copies"]) == 2          # q_m <- master.q, q_s <- slave.q
