"""Bad URDFs: each a clear message naming the link or joint, a non-zero exit of `orchestrator robot build`, no
FMU and no scenario written."""
from __future__ import annotations

import pytest

from orchestrator.cli import main
from orchestrator.errors import RobotError
from orchestrator.robot.urdf import load_chain
from tests.robot import urdfs

BASE = urdfs.prismatic_chain()


def replaced(old_start: str, new: str) -> list[str]:
    return [new if part.startswith(old_start) else part for part in BASE]


def many_joints() -> list[str]:
    parts = [urdfs.link("base", None)] + [urdfs.link(f"m{i}") for i in range(8)]
    parent = "base"
    for i in range(8):
        parts.append(urdfs.joint(f"r{i}", "revolute", parent, f"m{i}"))
        parent = f"m{i}"
    return parts


CASES = {
    # name: (parts, load_chain kwargs, words the message must contain)
    "tree-without-tip": (BASE + [urdfs.link("side"), urdfs.joint("side_joint", "revolute", "l1", "side")], {},
                         ["not a serial chain", "'l1'", "side_joint"]),
    "closed-loop": (BASE + [urdfs.joint("loop_joint", "revolute", "l4", "l2")], {},
                    ["closed loop", "'l2'", "loop_joint"]),
    "missing-inertial": (replaced('<link name="l3"', urdfs.link("l3", None)), {}, ["'l3'", "no <inertial>", "j3"]),
    "zero-inertia": (replaced('<link name="l3"', urdfs.link("l3", 1.0, 'ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" '
                                                                      'izz="0"')), {},
                     ["'l3'", "not positive definite"]),
    "non-pd-inertia": (replaced('<link name="l2"', urdfs.link("l2", 1.0, 'ixx="0.01" ixy="0.5" ixz="0" iyy="0.01" '
                                                                         'iyz="0" izz="0.01"')), {},
                       ["'l2'", "not positive definite"]),
    "zero-mass": (replaced('<link name="l4"', urdfs.link("l4", 0.0)), {}, ["'l4'", "zero mass"]),
    "mimic": (replaced('<joint name="j4"', urdfs.joint("j4", "revolute", "l3", "l4", axis="1 0 0",
                                                       extra='<mimic joint="j3" multiplier="1"/>')), {},
              ["'j4'", "mimic"]),
    "more-than-7": (many_joints(), {}, ["8 moving joints", "r7", "at most 7"]),
    "joint-not-on-chain": (BASE, {"tip": "l3", "joint_names": ["j1", "j4"]}, ["'j4'", "not on the chain"]),
    "unknown-tip": (BASE, {"tip": "nowhere"}, ["'nowhere'"]),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_urdf_is_rejected_with_a_clear_message(case, tmp_path):
    parts, kwargs, words = CASES[case]
    path = urdfs.write(tmp_path / f"{case}.urdf", parts)
    with pytest.raises(RobotError) as info:
        load_chain(path, **kwargs)
    message = str(info.value)
    assert str(path) in message
    for word in words:
        assert word in message, (word, message)


@pytest.mark.parametrize("case", ["closed-loop", "mimic", "more-than-7", "tree-without-tip"])
def test_cli_exits_nonzero_and_writes_nothing(case, tmp_path, capsys):
    parts, kwargs, words = CASES[case]
    path = urdfs.write(tmp_path / f"{case}.urdf", parts)
    dist, scenario = tmp_path / "dist", tmp_path / "scenario.toml"
    argv = ["robot", "build", str(path), "--name", "Bad", "--dist", str(dist), "--scenario", str(scenario)]
    assert main(argv) == RobotError.exit_code
    err = capsys.readouterr().err
    assert err.startswith("orchestrator: error: ") and words[0] in err and "Traceback" not in err
    assert not dist.exists() and not scenario.exists()


def test_not_a_urdf_and_a_bad_name_are_clear_errors(tmp_path, capsys):
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'>")
    assert main(["robot", "build", str(bad), "--name", "Bad", "--dist", str(tmp_path / "d")]) == RobotError.exit_code
    assert "not a readable URDF" in capsys.readouterr().err
    good = urdfs.write(tmp_path / "good.urdf", BASE)
    assert main(["robot", "build", str(good), "--name", "bad name", "--dist", str(tmp_path / "d")]) != 0
    assert not (tmp_path / "d").exists()


@pytest.mark.parametrize("text, words", [
    ("[default]\nK = 100.0\nB = 1.0\n", ["joint 'j1'", "no J"]),
    ("[default]\nK = 100.0\nJ = -1.0\nB = 1.0\n", ["joint 'j1'", "J = -1.0"]),
    ("[default]\nK = 100.0\nJ = 1.0\nB = 1.0\n[joints.elbow]\nJ = 2.0\n", ["[joints.elbow]", "not a moving joint"]),
    ("[default]\nK = 100.0\nJ = 1.0\nB = 1.0\nstiffness = 3\n", ["unknown keys", "stiffness"]),
    ("[default\n", ["flexible-joint parameters"]),
], ids=["missing-J", "negative-J", "unknown-joint", "unknown-key", "bad-toml"])
def test_bad_flexible_parameters_are_rejected(text, words, tmp_path):
    from orchestrator.robot.flex import load_flex_params
    params = tmp_path / "flex.toml"
    params.write_text(text)
    chain = load_chain(urdfs.write(tmp_path / "ok.urdf", BASE))
    with pytest.raises(RobotError) as info:
        load_flex_params(chain, params)
    assert str(params) in str(info.value)
    for word in words:
        assert word in str(info.value), (word, str(info.value))


def test_flexible_without_stiffness_names_the_joint_and_writes_nothing(tmp_path, capsys):
    good = urdfs.write(tmp_path / "good.urdf", BASE)   # no <dynamics K>, no good.flex.toml
    argv = ["robot", "build", str(good), "--name", "Bad", "--flexible", "--dist", str(tmp_path / "d"),
            "--scenario", str(tmp_path / "s.toml")]
    assert main(argv) == RobotError.exit_code
    err = capsys.readouterr().err
    assert "joint 'j1': no K" in err and "Traceback" not in err
    assert not (tmp_path / "d").exists() and not (tmp_path / "s.toml").exists()
