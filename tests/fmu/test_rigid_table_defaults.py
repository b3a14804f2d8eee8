"""The rigid FMUs' variable tables declare the same robots, gains and initial values as the default parameter sets
of src_c/rigid that the C unit tests and docs/cft4_surrogate.md use (one robot, not two that drift apart)."""
import json
import subprocess

import pytest

from tests.fmu import fmus

ROOT = fmus.ROOT
ROBOT = ["m1", "m2", "l1", "lc1", "lc2", "I1", "I2", "g0"]
CFT4 = ["l4", "l5", "shoulder_height", "m1", "m2", "c2", "I2", "m4", "c4", "I4", "m5", "c5", "I5", "m_tool", "g0",
        "motor_inertia", "gear_ratio"]
FRICTION = ["Bv", "Bf1", "w1", "Bf2", "w2"]


@pytest.fixture(scope="module")
def c_defaults(tmp_path_factory):
    binary = tmp_path_factory.mktemp("defaults") / "print_rigid_defaults"
    sources = sorted(str(p) for d in ("rigid", "sensors", "numerics") for p in (ROOT / "src_c" / d).glob("*.c"))
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", f"-I{ROOT / 'src_c'}", "-o",
                    str(binary), str(ROOT / "tests" / "c" / "tools" / "print_rigid_defaults.c"), *sources, "-lm"],
                   check=True)
    return json.loads(subprocess.run([str(binary)], check=True, capture_output=True, text=True).stdout)


def starts(name: str) -> dict:
    return {v["name"]: v.get("start") for v in fmus.variables(name)}


def expected(name: str, d: dict) -> dict:
    """What each table must declare, from the C default sets (keys of print_rigid_defaults.c)."""
    family, role = ("arm2", name[4:]) if name.startswith("Arm2") else ("cft4", name[4:])
    robot_keys = ROBOT if family == "arm2" else CFT4
    side = "master" if role == "MasterRobot" else "slave"
    robot = d[f"{family}_{side}"]
    out = {k: robot[k] for k in robot_keys}
    if family == "cft4" and role != "SlaveController":
        out.update({k: robot[k] for k in FRICTION})
        out["encoder_resolution"] = robot["encoder_resolution"]
    init = d[f"{family}_init"]
    if role == "MasterRobot":
        out.update({k: d[f"{family}_pid"][k] for k in ("Kp", "Kd", "Ki")}, q0=init["qm"])
        if family == "cft4":
            out.update({f"traj_a{i}": d["cft4_traj"][f"a{i}"] for i in range(5)},
                       traj_sf=d["cft4_traj"]["sf"], traj_omega_hz=d["cft4_traj"]["omega_hz"],
                       delta1=robot["delta1"], delta2=robot["delta2"])
    elif role == "SlavePlant":
        out["q0"] = init["qs"]
    else:
        out.update({k: d[f"{family}_slave_gains"][k] for k in ("Kp", "Kd", "Lp1", "Lp2")}, qs_hat0=init["qh"])
    return out


RIGID = [n for n in fmus.NAMES if n.startswith(("Arm2", "Cft4")) and not n.startswith("Cft4Flex")]


@pytest.mark.parametrize("name", RIGID)
def test_table_starts_equal_the_c_default_sets(name, c_defaults):
    table = starts(name)
    for key, value in expected(name, c_defaults).items():
        assert key in table, f"{name}: no variable {key}"
        assert table[key] == pytest.approx(value, rel=1e-15, abs=0), f"{name}.{key}"


def test_every_rigid_fmu_is_checked():
    assert len(RIGID) == 6
