"""Scenario schema errors and the system validator (fake descriptions, no FMU needed)."""
from __future__ import annotations

import textwrap

import pytest

from orchestrator.errors import ScenarioError
from orchestrator.fmu import INT
from orchestrator.scenario import load_scenario, parse_override
from orchestrator.system import Connection, Instance, SystemStructure, algebraic_loops, validate

from fakes import gain_description, integrator_description, make_description

MINIMAL = """
[algorithm]
step = 0.001
stop_time = 1.0
[instances.plant]
fmu = "plant.fmu"
"""


def write(tmp_path, text, name="s.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_minimal_scenario_gets_the_defaults(tmp_path):
    s = load_scenario(write(tmp_path, MINIMAL, "demo.toml"))
    assert s.name == "demo" and s.algorithm == "gauss-seidel" and s.start_time == 0.0
    assert s.instances["plant"].fmu == tmp_path / "plant.fmu"
    assert s.instances["plant"].step_multiple == 1
    assert str(s.results_dir) == "results/demo"
    assert s.record is None and s.write_csv and s.write_plots
    assert s.error_signal == "controller.e" and s.torque_signal == "controller.tau"


def test_toml_syntax_error_names_file_and_line(tmp_path):
    path = write(tmp_path, MINIMAL.replace("stop_time = 1.0", "stop_time = = 1.0"))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert info.value.line == 4          # line 1 is the empty first line of MINIMAL
    assert str(info.value).startswith(f"{path}:4: TOML syntax error")
    assert "\n" not in str(info.value)
    unclosed = write(tmp_path, MINIMAL + "broken = [1, 2\n", "unclosed.toml")
    with pytest.raises(ScenarioError, match=r"unclosed.toml:\d+: TOML syntax error: Unclosed array"):
        load_scenario(unclosed)


@pytest.mark.parametrize("extra, key", [
    ("[instances.plant.parameters]\nk = 1\n[plots]\ncolour = 3\n", "plots.colour"),
    ("[instances.plant]\ncolour = 3\n", "instances.plant.colour"),
    ("[recording]\nintervall = 0.1\n", "recording.intervall"),
    ("[instances.plant.extra]\n", "instances.plant.extra"),
])
def test_unknown_keys_are_errors(tmp_path, extra, key):
    text = MINIMAL + extra if not extra.startswith("[instances.plant]\n") else MINIMAL.replace(
        '[instances.plant]\n', extra)
    with pytest.raises(ScenarioError) as info:
        load_scenario(write(tmp_path, text))
    assert info.value.key == key and "unknown key" in info.value.reason


def test_unknown_top_level_key(tmp_path):
    with pytest.raises(ScenarioError) as info:
        load_scenario(write(tmp_path, "colour = 3\n" + MINIMAL))
    assert info.value.key == "colour"


def test_did_you_mean(tmp_path):
    with pytest.raises(ScenarioError, match="did you mean 'interval'"):
        load_scenario(write(tmp_path, MINIMAL + "[recording]\nintervall = 0.1\n"))


@pytest.mark.parametrize("text, key, reason", [
    (MINIMAL.replace("step = 0.001", 'step = "fast"'), "algorithm.step", "must be a number"),
    (MINIMAL.replace("step = 0.001", "step = -1.0"), "algorithm.step", "positive"),
    (MINIMAL.replace("stop_time = 1.0", ""), "algorithm.stop_time", "missing required key"),
    (MINIMAL + "[algorithm.x]\n", None, None),
    (MINIMAL.replace('fmu = "plant.fmu"', "fmu = 3"), "instances.plant.fmu", "must be a string"),
    (MINIMAL + '[[connections]]\nfrom = "a.b"\n', "connections[0].to", "missing required key"),
    (MINIMAL + "[algorithm2]\n", "algorithm2", "unknown key"),
])
def test_schema_errors_name_the_key(tmp_path, text, key, reason):
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(path) in str(info.value)
    if key:
        assert info.value.key == key and reason in info.value.reason


def test_missing_scenario_file(tmp_path):
    with pytest.raises(ScenarioError, match="scenario file not found"):
        load_scenario(tmp_path / "nope.toml")


def test_override_parsing():
    assert (parse_override("controller.k0=70").path, parse_override("controller.k0=70").value) == ("controller.k0", 70)
    assert parse_override("master.q0[1]=1.5").value == 1.5
    assert parse_override("controller.sensor_fault=true").value is True
    assert parse_override("algorithm.kind=jacobi").value == "jacobi"          # a bare word is a string
    assert parse_override('recording.variables=["master.q"]').value == ["master.q"]
    for bad in ("k0=1", "controller.k0", "controller.k0=", "controller..k0=1"):
        with pytest.raises(ScenarioError, match=r"^--set "):
            parse_override(bad)


# ---------------------------------------------------------------- validator

def two_instances():
    plant = Instance("plant", integrator_description())
    controller = Instance("controller", gain_description())
    return plant, controller


def test_valid_loop_has_no_problems():
    plant, controller = two_instances()
    system = SystemStructure({"plant": plant, "controller": controller},
                             [Connection("plant.y", "controller.u"), Connection("controller.y", "plant.u")])
    assert validate(system) == []
    assert algebraic_loops(system) == []


def reasons(system):
    return [p.reason for p in validate(system)]


def test_every_problem_is_listed_with_its_reason():
    plant, controller = two_instances()
    plant.parameters = {"x0": "one", "nope": 1.0}
    system = SystemStructure({"plant": plant, "controller": controller}, [
        Connection("plant.y", "controller.u", "c0"),
        Connection("plant.y", "controller.u", "c1"),          # second driver
        Connection("ghost.y", "plant.u", "c2"),               # unknown instance
        Connection("controller.z", "plant.u", "c3"),          # unknown variable (and 2nd driver of plant.u)
        Connection("controller.u", "plant.y", "c4"),          # causality both ways
    ])
    found = validate(system)
    text = "\n".join(map(str, found))
    assert "c1: input 'controller.u' has two drivers" in text
    assert "c2: unknown instance 'ghost'" in text
    assert "c3: unknown variable 'z' of instance 'controller'" in text
    assert "c4: causality: source 'controller.u' is input, not an output" in text
    assert "c4: causality: destination 'plant.y' is output, not an input" in text
    assert "parameters.x0: type mismatch: 'x0' is a Real, got 'one'" in text
    assert "parameters.nope: 'plant' (plant) has no variable 'nope'" in text


def test_type_and_unit_mismatch():
    counter = make_description("counter", outputs=["n", "v"], kinds={"n": INT}, units={"v": "rad"})
    plant = Instance("plant", integrator_description())
    system = SystemStructure({"plant": plant, "counter": Instance("counter", counter)},
                             [Connection("counter.n", "plant.u", "c0")])
    assert any("type mismatch: 'counter.n' is int, 'plant.u' is real" in r for r in reasons(system))
    system.connections = [Connection("counter.v", "plant.u", "c0")]
    assert any("unit mismatch: 'counter.v' is in rad, 'plant.u' in m/s" in r for r in reasons(system))


def test_int_source_through_a_channel_is_allowed():
    from orchestrator.channels import ScaledChannel
    counter = make_description("counter", outputs=["n"], kinds={"n": INT})
    system = SystemStructure({"plant": Instance("plant", integrator_description()),
                              "counter": Instance("counter", counter)},
                             channels=[ScaledChannel(["counter.n"], ["plant.u"], 0.001)])
    assert validate(system) == []


def test_unconnected_input_without_start_value():
    bare = make_description("bare", inputs={"u": None}, outputs=["y"])
    system = SystemStructure({"b": Instance("b", bare)})
    assert reasons(system) == ["input 'u' is not connected and has no start value"]
    system.instances["b"].parameters = {"u": 1.0}          # a start value given by the scenario is enough
    assert validate(system) == []


def test_algebraic_loop_is_found_with_its_cycle():
    a, b = Instance("a", gain_description("a")), Instance("b", gain_description("b"))
    system = SystemStructure({"a": a, "b": b}, [Connection("a.y", "b.u"), Connection("b.y", "a.u")])
    loops = algebraic_loops(system)
    assert len(loops) == 1 and set(loops[0]) == {"a.u", "a.y", "b.u", "b.y"}
    assert any(r.startswith("algebraic loop: a.u -> a.y -> b.u -> b.y -> a.u") for r in reasons(system))


def test_self_loop_through_feedthrough():
    a = Instance("a", gain_description("a"))
    system = SystemStructure({"a": a}, [Connection("a.y", "a.u")])
    assert len(algebraic_loops(system)) == 1


def test_loop_broken_by_a_state_is_not_algebraic():
    # a gain -> integrator -> gain: the integrator has no feedthrough
    plant, controller = two_instances()
    system = SystemStructure({"plant": plant, "controller": controller},
                             [Connection("plant.y", "controller.u"), Connection("controller.y", "plant.u")])
    assert algebraic_loops(system) == []


def test_clocks_are_refused_naming_the_variable():
    from fakes import make_description
    from orchestrator.execution import default_recorded
    from orchestrator.system import Connection, Instance, SystemStructure, validate
    source = make_description("Ticker", outputs=["tick", "y"], kinds={"tick": "clock"})
    sink = make_description("Sink", inputs={"tick": None, "u": 0.0}, kinds={"tick": "clock"})
    system = SystemStructure({"a": Instance("a", source), "b": Instance("b", sink, {"tick": True})},
                             [Connection("a.tick", "b.tick", "connections[0]"), Connection("a.y", "b.u")])
    problems = [str(p) for p in validate(system)]
    assert "connections[0]: 'a.tick' is a Clock: clocks are not supported" in problems
    assert "instance 'b'.parameters.tick: 'tick' is a Clock: clocks are not supported" in problems
    assert default_recorded(system) == ["a.y"]           # the default recording leaves clocks out
