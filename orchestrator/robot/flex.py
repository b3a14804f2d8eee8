"""The flexible-joint family of a URDF robot (`orchestrator robot build --flexible`): controller (17)-(24) of seed
flexible_joint_synchronization on the reduced model (1)-(3) over the URDF's link chain.

A URDF has no field for joint stiffness K, rotor inertia J or motor damping B: they come from a small TOML
(--flex-params FILE, default <urdf>.flex.toml next to the URDF when it exists):

    [default]            # every joint
    K = 7000.0           # N m/rad (N/m)
    J = 0.2              # kg m^2 (kg), reflected rotor inertia
    B = 2.0              # N m s/rad, motor-side viscous damping
    [joints.panda_joint5]
    J = 0.05

K missing from the TOML falls back to a non-standard `<dynamics K="...">` attribute of the joint in the URDF when
present (the Panda of example-robot-data carries K="7000" on every arm joint). The tables follow the Flex1 tables
(fmus/Flex1*/variables.toml, issue-9's flex role templates) with the flex1 link replaced by the chain."""
from __future__ import annotations

import math
import tomllib
import xml.etree.ElementTree as ElementTree
from pathlib import Path

from ..errors import RobotError
from .tables import (_TRAJECTORY, ROOT, _chain_variables, _joint_units, controller_stop_time,
                     declare_initial_dependencies, default_trajectory, master_trajectory_variables, position_bounds)
from .urdf import Chain

FLEX1_ROBOT = {"M", "K", "B", "m", "l", "J", "g0", "q_d_offset", "q_d_amplitude", "q_d_omega"}
FLEX_SOURCES = ["flex/flexible_chain.c", "rigid/serial_chain.c", "rigid/trajectory.c", "numerics/rk4.c",
                "sensors/encoder.c"]
FLEX_BINDING = {"MasterRobot": ('#include "chain_flex_family.h"\n#include "chain_flex_trajectory.h"\n'
                                '#include "flex_master_role.h"\n',
                                '#include "flex_plant_state.h"\n'),
                "SlavePlant": ('#include "chain_flex_family.h"\n#include "flex_slave_plant_role.h"\n',
                               '#include "flex_plant_state.h"\n'),
                "SlaveController": ('#include "chain_flex_family.h"\n#include "flex_slave_controller_role.h"\n',
                                    '#include "flex_controller_state.h"\n')}
KEYS = ("K", "J", "B")


def _urdf_stiffness(chain: Chain) -> dict[str, float]:
    root = ElementTree.parse(chain.file).getroot()
    out = {}
    for joint in root.iter("joint"):
        dynamics = joint.find("dynamics")
        if dynamics is not None and "K" in dynamics.attrib:
            try:
                out[joint.get("name")] = float(dynamics.attrib["K"])
            except ValueError:
                pass
    return out


def load_flex_params(chain: Chain, path: Path | None) -> dict[str, list[float]]:
    """K, J, B per joint of the chain; RobotError naming the file, joint and key."""
    if path is None:
        candidate = Path(chain.file).with_suffix(".flex.toml")
        path = candidate if candidate.is_file() else None
    data: dict = {}
    if path is not None:
        try:
            data = tomllib.loads(Path(path).read_text())
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise RobotError(str(path), f"flexible-joint parameters: {exc}") from None
        unknown = set(data) - {"default", "joints"}
        if unknown:
            raise RobotError(str(path), f"unknown tables {sorted(unknown)} (expected [default], [joints.NAME])")
        names = {j.name for j in chain.joints}
        for name in data.get("joints", {}):
            if name not in names:
                raise RobotError(str(path), f"[joints.{name}]: not a moving joint of the chain "
                                            f"({', '.join(sorted(names))})")
    where = str(path) if path else chain.file
    urdf_k = _urdf_stiffness(chain)
    out: dict[str, list[float]] = {k: [] for k in KEYS}
    for j in chain.joints:
        own = {**data.get("default", {}), **data.get("joints", {}).get(j.name, {})}
        bad = set(own) - set(KEYS)
        if bad:
            raise RobotError(where, f"joint '{j.name}': unknown keys {sorted(bad)} (expected K, J, B)")
        if "K" not in own and j.name in urdf_k:
            own["K"] = urdf_k[j.name]
        for key in KEYS:
            if key not in own:
                raise RobotError(where, f"joint '{j.name}': no {key} (give it in --flex-params FILE)")
            value = own[key]
            if not isinstance(value, (int, float)) or not math.isfinite(value) or \
                    (value <= 0 if key in ("K", "J") else value < 0):
                raise RobotError(where, f"joint '{j.name}': {key} = {value!r} must be a finite number "
                                        f"{'> 0' if key in ('K', 'J') else '>= 0'}")
            out[key].append(float(value))
    return out


def flex_default_trajectory(chain: Chain, traj: dict | None = None) -> dict[str, list | float]:
    """The rigid masters' default (tables.default_trajectory, or traj) with one harmonic only (a2 = a3 = 0): the paper's
    §8 master follows a single sine, and the ultimate error of (17)-(24) grows with the fourth derivative of q_d,
    (k w)^4 for harmonic k (§7); a2, a3 stay parameters with the same names as the rigid masters'."""
    traj = traj or default_trajectory(chain)
    return {**traj, "traj_a2": [0.0] * chain.n, "traj_a3": [0.0] * chain.n}


# Outputs whose InitialUnknowns differ from Flex1's (1 joint): q_d of joint i (the rigid masters' harmonic
# series); the feedback linearization (9)-(12) couples every joint through M(q), C, g, K, B, J (its true state, not
# the encoder's); the URDF limits are only checked.
FLEX_INITIAL_DEPENDENCIES = {"MasterRobot": {
    "q_ref": _TRAJECTORY,
    "tau": ["*", "!tau_ext", "!encoder_resolution", "!n_substeps", "!max_step", "!q_min", "!q_max", "!qd_max"]}}


def flex_role_table(chain: Chain, name: str, role: str, flex: dict[str, list[float]], starts: dict[str, list],
                    step: float, mass_scale: float, traj: dict | None = None, scalars: dict | None = None) -> dict:
    variables = []
    raw = tomllib.loads((ROOT / "fmus" / f"Flex1{role}" / "variables.toml").read_text())["variable"]
    for v in raw:
        if v["name"] in FLEX1_ROBOT:
            continue
        v = dict(v)
        if v.get("vector"):
            if "start" in v:
                v["start"] = list(starts.get(v["name"], [0.0] * chain.n))
            if "unit" in v:
                v["unit"] = _joint_units(chain, v["unit"] if isinstance(v["unit"], str) else v["unit"][0])
        elif v["name"] in (scalars or {}):
            v["start"] = scalars[v["name"]]
        if v["name"] == "q0":
            v.update(position_bounds(chain))
        variables.append(v)
    prefix = "Controller's model: " if role == "SlaveController" else ""
    variables += _chain_variables(chain, prefix, 1.0 if role == "MasterRobot" else mass_scale)
    for key, unit, text in (("K", "N.m/rad", "Joint stiffness K of (1)-(2)"),
                            ("B", "N.m.s/rad", "Motor-side viscous damping B of (2)"),
                            ("J", "kg.m2", "Rotor inertia J of (2) (reflected)")):
        variables.append({"name": key, "causality": "parameter", "vector": True, "unit": _joint_units(chain, unit),
                          "start": flex[key], **({"positive": True} if key != "B" else {"min": 0.0}),
                          "description": prefix + text})
    if role == "MasterRobot":
        variables += master_trajectory_variables(chain, flex_default_trajectory(chain, traj))
    declare_initial_dependencies(variables, FLEX1_ROBOT, FLEX_INITIAL_DEPENDENCIES.get(role, {}))
    role_text = {"MasterRobot": "Flexible-joint master under feedback linearization (9)-(12) and tracking (15) of "
                                   "offset + sum a_k sin(k w t)",
                 "SlavePlant": "Flexible-joint slave (1)-(3), torque held over the step, RK4",
                 "SlaveController": "Flexible-joint synchronization controller (17)-(24)"}[role]
    return {"fmu": {"name": f"{name}{role}",
                    "description": f"{role_text}; {chain.n}-joint chain '{chain.robot}' from a URDF "
                                   f"({chain.base} -> {chain.tip}).",
                    "joints": chain.n, "default_step": step,
                    "stop_time": controller_stop_time(step) if role == "SlaveController" else 20.0,
                    "sources": FLEX_SOURCES,
                    "documentation": "README.md"},
            "variable": variables}
