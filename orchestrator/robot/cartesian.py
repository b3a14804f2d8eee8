"""The Cartesian trajectory option of the generated rigid masters (`orchestrator robot build --trajectory
cartesian`): the tip point follows x_d(t) = c + sum_k a_k sin(k w t) per base axis and the master's joint
references come from the inverse kinematics of src_c/rigid/chain_ik.c (fmus/shared/chain_cartesian_trajectory.h).

Only for rigid masters with at least 3 joints: the flexible master's law (9)-(15) needs q_d up to its fourth
derivative, which through the inverse kinematics would need J'' and J''' of the chain (not available); the rigid
master's PID needs q_d, q_d', q_d'' only. The default path: hold posture = the joint-space default offset (middle
of the limits), c = the tip there, a1 = 0.05 m per axis, a2 = a1 / 4, a3 = 0, w = 2 pi 0.2 rad/s; the build
samples one period like the FMU's initialization check and refuses a default the inverse kinematics or the
limits reject (e.g. a hold posture at the edge of the workspace)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import RobotError
from .chainlib import ChainModel
from .tables import chain_values, default_trajectory, readme, role_table, write_role
from .urdf import Chain, load_urdf

AXES = "xyz"
CHECK_SAMPLES = 500          # CARTESIAN_CHECK_SAMPLES of chain_cartesian_trajectory.h
DEFAULT_AMPLITUDE = 0.05     # m
CARTESIAN_SOURCES = ["rigid/chain_ik.c"]
BINDING = ('#include "chain_family.h"\n#include "chain_cartesian_trajectory.h"\n#include "rigid_master_role.h"\n',
           '#include "rigid_plant_state.h"\n')
NOT_FLEXIBLE = ("--trajectory cartesian is for rigid masters only: the flexible master's law (9)-(15) needs q_d up "
                "to its fourth derivative, which through the inverse kinematics would need J'' and J''' of the "
                "chain (the rigid master's PID needs q_d, q_d', q_d''); use the joint-space trajectory")


def tip_point(chain: Chain) -> tuple[float, float, float]:
    """The origin of the tip link in frame n (the last moving joint's child link): fixed and locked joints
    between them composed at 0."""
    robot = load_urdf(Path(chain.file))
    by_child = {j.child: j for j in robot.joints}
    last = next(j for j in robot.joints if j.name == chain.joints[-1].name).child
    T = np.eye(4)
    link = chain.tip
    while link != last:
        joint = by_child[link]
        T = np.asarray(joint.origin if joint.origin is not None else np.eye(4), dtype=float) @ T
        link = joint.parent
    return tuple(float(x) for x in T[:3, 3])


def default_path(chain: Chain, tip: tuple[float, float, float]) -> dict[str, float]:
    """cart_offset_a, cart_a1_a, cart_a2_a, cart_a3_a (a = x, y, z) and traj_omega of the default path."""
    hold = default_trajectory(chain)["traj_offset"]
    centre = ChainModel(chain_values(chain), -chain.gravity[2]).tip_position(hold, tip)
    out = {"traj_omega": 2 * math.pi * 0.2}
    for k, axis in enumerate(AXES):
        out[f"cart_offset_{axis}"] = float(centre[k])
        out[f"cart_a1_{axis}"] = DEFAULT_AMPLITUDE
        out[f"cart_a2_{axis}"] = DEFAULT_AMPLITUDE / 4
        out[f"cart_a3_{axis}"] = 0.0
    return out


def path_at(path: dict[str, float], t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x, xd, xdd = np.zeros(3), np.zeros(3), np.zeros(3)
    for k, axis in enumerate(AXES):
        x[k] = path[f"cart_offset_{axis}"]
        for h in (1, 2, 3):
            a, w = path[f"cart_a{h}_{axis}"], h * path["traj_omega"]
            x[k] += a * math.sin(w * t)
            xd[k] += a * w * math.cos(w * t)
            xdd[k] -= a * w * w * math.sin(w * t)
    return x, xd, xdd


def check_path(chain: Chain, tip, path: dict[str, float]) -> None:
    """The FMU's initialization check in Python (chainlib): RobotError naming the time and joint."""
    model = ChainModel(chain_values(chain), -chain.gravity[2])
    task = model.ik_task(tip, default_trajectory(chain)["traj_offset"])
    period = 2 * math.pi / path["traj_omega"]
    for k in range(CHECK_SAMPLES + 1):
        t = period * k / CHECK_SAMPLES
        x, xd, xdd = path_at(path, t)
        try:
            q, qd, _ = model.ik_desired(task, x, xd, xdd)
        except RobotError as e:
            raise RobotError(chain.file, f"--trajectory cartesian: the default tip path leaves the reach of the "
                                         f"inverse kinematics at t = {t:.4g} s, x_d = {np.round(x, 6).tolist()} m "
                                         f"({e.reason})") from None
        for j, joint in enumerate(chain.joints):
            low = -math.inf if joint.lower is None else joint.lower
            high = math.inf if joint.upper is None else joint.upper
            if not low <= q[j] <= high or (joint.velocity and abs(qd[j]) > joint.velocity):
                raise RobotError(chain.file, f"--trajectory cartesian: the default tip path takes joint "
                                             f"'{joint.name}' to q = {q[j]:.6g}, q' = {qd[j]:.6g} at t = {t:.4g} s, "
                                             f"outside its limits")


KINEMATICS = ["joint_type", "axis_x", "axis_y", "axis_z", *(f"rot_{r}{c}" for r in "123" for c in "123"),
              "origin_x", "origin_y", "origin_z"]
CARTESIAN_PARAMETERS = [*(f"tip_point_{a}" for a in AXES),
                        *(f"{k}_{a}" for k in ("cart_offset", "cart_a1", "cart_a2", "cart_a3") for a in AXES)]
# InitialUnknowns: q_d(t0) of every joint comes from the IK of x_d(t0), so every joint's reference depends on the
# whole chain's kinematics, the tip path and the hold posture (all elements), and the PID torque on them too.
REFERENCE_DEPENDENCIES = [*KINEMATICS, *CARTESIAN_PARAMETERS, "traj_offset", "traj_omega"]
CARTESIAN_INITIAL_DEPENDENCIES = {
    "q_ref": REFERENCE_DEPENDENCIES,
    "tau": ["Kp[i]", "Kd[i]", "tau_max[i]", "q0[i]", "qd0[i]", "encoder_resolution[i]", *REFERENCE_DEPENDENCIES]}


def cartesian_variables(tip, path: dict[str, float]) -> list[dict]:
    out = []
    for axis, value in zip(AXES, tip):
        out.append({"name": f"tip_point_{axis}", "causality": "parameter", "unit": "m", "start": value,
                    "description": f"Tip point in frame n (the last joint's link), {axis}: the point x_d(t) moves"})
    for key, text in (("cart_offset", "Centre c"), ("cart_a1", "Amplitude of sin(w t)"),
                      ("cart_a2", "Amplitude of sin(2 w t)"), ("cart_a3", "Amplitude of sin(3 w t)")):
        for axis in AXES:
            out.append({"name": f"{key}_{axis}", "causality": "parameter", "unit": "m",
                        "start": path[f"{key}_{axis}"], "tunable": True,
                        "description": f"{text} of the tip path x_d(t) = c + sum_k a_k sin(k w t), base {axis}"})
    return out


def cartesian_master_table(chain: Chain, name: str, gains: dict[str, list[float]], q0: list[float],
                           step: float) -> dict:
    """The rigid master table with the joint-space amplitudes replaced by the tip path (traj_offset stays: the
    hold posture; traj_omega: the path's w; q_min, q_max, qd_max: the check)."""
    if chain.n < 3:
        raise RobotError(chain.file, f"--trajectory cartesian: {chain.n} joints cannot move a tip point in 3 "
                                     "dimensions (at least 3 are needed)")
    tip = tip_point(chain)
    path = default_path(chain, tip)
    check_path(chain, tip, path)
    table = role_table(chain, name, "MasterRobot", gains, q0, step)
    variables = [v for v in table["variable"] if v["name"] not in ("traj_a1", "traj_a2", "traj_a3")]
    for v in variables:
        if v["name"] == "traj_offset":
            v["description"] = ("Hold posture of the inverse kinematics: its start and the null-space coordinates "
                                "held for n > 3 (src_c/rigid/chain_ik.h)")
        if v["name"] == "traj_omega":
            v["description"] = "Fundamental angular frequency w of the tip path x_d(t)"
    table["variable"] = variables + cartesian_variables(tip, path)
    for v in table["variable"]:
        if v["name"] in CARTESIAN_INITIAL_DEPENDENCIES:
            v["initial_depends_on"] = list(CARTESIAN_INITIAL_DEPENDENCIES[v["name"]])
    table["fmu"]["sources"] = list(table["fmu"]["sources"]) + CARTESIAN_SOURCES
    table["fmu"]["description"] = table["fmu"]["description"].replace(
        "tracking offset + sum a_k sin(k w t)", "tracking the inverse kinematics of a tip path c + sum a_k sin(k w t)")
    return table


def write_cartesian_master(chain: Chain, name: str, directory: Path, gains: dict[str, list[float]],
                           q0: list[float], step: float) -> Path:
    table = cartesian_master_table(chain, name, gains, q0, step)
    text = readme(chain, "MasterRobot") + ("Cartesian trajectory: the tip point tip_point_x/y/z of frame n follows "
                                           "c + sum a_k sin(k w t) per base axis through the inverse kinematics of "
                                           "src_c/rigid/chain_ik.h (fmus/shared/chain_cartesian_trajectory.h).\n")
    return write_role(directory, f"{name}MasterRobot", table, BINDING, text)

