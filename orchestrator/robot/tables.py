"""The variable tables, bindings and scenario skeleton of a robot from a URDF (orchestrator.robot.urdf.Chain).

The three tables take the interface of the hand-written Arm2 tables (fmus/Arm2*/variables.toml: tau, q, qd, count,
q0, qd0, encoder_resolution, Kp, Kd, Ki, Lp1, Lp2, friction (14), ...) with the arm2 robot parameters replaced by
the chain parameters of fmus/shared/chain_family.h, so generated and hand-written robots differ only in data.
Limits: q0 min/max per joint from the position limits, tau_max (master PID and slave controller) from the effort, q_min,
q_max, qd_max (master) for the trajectory check; <dynamics damping friction> -> Bv, Bf1 of (14) with w1 =
COULOMB_SHAPE. Tables go into a build directory (not into fmus/, not committed).
"""
from __future__ import annotations

import math
import tomllib
from pathlib import Path

from .posture import COULOMB_SHAPE, nominal_trajectory
from .urdf import Chain

ROOT = Path(__file__).resolve().parents[2]
ROLES = ("MasterRobot", "SlavePlant", "SlaveController")
ARM2_ROBOT = {"m1", "m2", "l1", "lc1", "lc2", "I1", "I2", "g0", "traj_omega"}
NO_LIMIT = 1.0e6            # q_min/q_max of a continuous joint
SOURCES = ["rigid/serial_chain.c", "rigid/trajectory.c", "rigid/pid.c", "rigid/slave_controller.c",
           "rigid/sampled.c", "numerics/rk4.c", "sensors/encoder.c"]
PRISMATIC_UNIT = {"rad": "m", "rad/s": "m/s", "rad/s2": "m/s2", "N.m": "N", "N.m/rad": "N/m",
                  "N.m.s/rad": "N.s/m", "N.m/(rad.s)": "N/(m.s)", "rad.s": "m.s", "s/rad": "s/m", "kg.m2": "kg"}
INERTIA = ("xx", "xy", "xz", "yy", "yz", "zz")
INERTIA_INDEX = {"xx": 0, "xy": 1, "xz": 2, "yy": 4, "yz": 5, "zz": 8}


def chain_values(chain: Chain, mass_scale: float = 1.0) -> dict[str, list]:
    """Per-joint values of the chain parameters (masses and inertias scaled by mass_scale)."""
    js = chain.joints
    values: dict[str, list] = {"joint_type": [1 if j.prismatic else 0 for j in js]}
    for k, c in enumerate("xyz"):
        values[f"axis_{c}"] = [j.axis[k] for j in js]
    for r in range(3):
        for c in range(3):
            values[f"rot_{r + 1}{c + 1}"] = [j.rot[3 * r + c] for j in js]
    for k, c in enumerate("xyz"):
        values[f"origin_{c}"] = [j.origin[k] for j in js]
    values["mass"] = [j.mass * mass_scale for j in js]
    for k, c in enumerate("xyz"):
        values[f"com_{c}"] = [j.com[k] for j in js]
    for name in INERTIA:
        values[f"inertia_{name}"] = [j.inertia[INERTIA_INDEX[name]] * mass_scale for j in js]
    values["rotor_inertia"] = [0.0 for _ in js]
    return values


CHAIN_VECTORS = ("joint_type", "axis_x", "axis_y", "axis_z", *(f"rot_{r}{c}" for r in "123" for c in "123"),
                 "origin_x", "origin_y", "origin_z", "mass", "com_x", "com_y", "com_z",
                 *(f"inertia_{k}" for k in INERTIA), "rotor_inertia")


def chain_values_from_parameters(values: dict[str, object]) -> dict[str, list]:
    """Per-joint chain values from flat FMU parameter names (mass[1], ..., as in a scenario or modelDescription)."""
    n = 0
    while f"mass[{n + 1}]" in values:
        n += 1
    return {k: [float(values[f"{k}[{i}]"]) for i in range(1, n + 1)] for k in CHAIN_VECTORS}


def _chain_variables(chain: Chain, prefix: str = "", mass_scale: float = 1.0) -> list[dict]:
    """Table entries of the chain parameters (starts from chain_values)."""
    values = chain_values(chain, mass_scale)
    out = [{"name": "joint_type", "causality": "parameter", "type": "Int32", "vector": True,
            "start": values["joint_type"], "min": 0, "max": 1,
            "description": prefix + "Joint type (0 revolute, 1 prismatic), from the URDF"}]
    for c in "xyz":
        out.append({"name": f"axis_{c}", "unit": "1", "description": prefix + f"Joint axis, {c} component (frame i)"})
    for r in range(1, 4):
        for c in range(1, 4):
            out.append({"name": f"rot_{r}{c}", "unit": "1",
                        "description": prefix + f"Fixed rotation of frame i in frame i-1, element ({r}, {c})"})
    for c in "xyz":
        out.append({"name": f"origin_{c}", "unit": "m", "description": prefix + f"Origin of frame i in frame i-1, {c}"})
    out.append({"name": "mass", "unit": "kg", "min": 0.0, "description": prefix + "Link (body) mass"})
    for c in "xyz":
        out.append({"name": f"com_{c}", "unit": "m", "description": prefix + f"Centre of mass in frame i, {c}"})
    for name in INERTIA:
        out.append({"name": f"inertia_{name}", "unit": "kg.m2",
                    "description": prefix + f"Inertia about the centre of mass (frame i axes), I_{name}"})
    out.append({"name": "rotor_inertia", "unit": _joint_units(chain, "kg.m2"), "min": 0.0,
                "description": prefix + "Reflected actuator inertia added to M[i][i]"})
    for v in out[1:]:
        v.update(causality="parameter", vector=True, start=values[v["name"]])
    out.append({"name": "g0", "causality": "parameter", "unit": "m/s2", "start": -chain.gravity[2], "min": 0.0,
                "description": prefix + "Gravitational acceleration along -z of the base frame"})
    return out


def _joint_units(chain: Chain, unit: str) -> list[str] | str:
    units = [PRISMATIC_UNIT.get(unit, unit) if j.prismatic else unit for j in chain.joints]
    return unit if len(set(units)) == 1 and units[0] == unit else units


def default_trajectory(chain: Chain) -> dict[str, list | float]:
    """The nominal trajectory (orchestrator.robot.posture.nominal_trajectory; `robot build` adapts it to the robot)."""
    return nominal_trajectory(chain)


def master_trajectory_variables(chain: Chain, traj: dict[str, list | float]) -> list[dict]:
    """Table entries of a generated master's trajectory (traj_offset, traj_a1..a3, traj_omega; starts from traj)
    and of the URDF limits it is checked against (q_min, q_max, qd_max): rigid and flexible masters alike."""
    units = _joint_units(chain, "rad")
    out = []
    for key, text in (("traj_offset", "Offset of q_d(t) per joint"), ("traj_a1", "Amplitude of sin(w t)"),
                      ("traj_a2", "Amplitude of sin(2 w t)"), ("traj_a3", "Amplitude of sin(3 w t)")):
        out.append({"name": key, "causality": "parameter", "vector": True, "unit": units,
                    "start": traj[key], "tunable": True,
                    "description": text + " of q_d(t) = offset + sum_k a_k sin(k w t)"})
    out.append({"name": "traj_omega", "causality": "parameter", "unit": "1/s", "start": traj["traj_omega"],
                "min": 0.0, "tunable": True, "description": "Fundamental angular frequency w of q_d(t)"})
    for key, text, values in (
            ("q_min", "Lower position limit (URDF <limit lower>)", [j.lower if j.lower is not None else -NO_LIMIT
                                                                     for j in chain.joints]),
            ("q_max", "Upper position limit (URDF <limit upper>)", [j.upper if j.upper is not None else NO_LIMIT
                                                                     for j in chain.joints])):
        out.append({"name": key, "causality": "parameter", "vector": True, "unit": units, "start": values,
                    "description": text + "; q_d(t) must stay inside"})
    out.append({"name": "qd_max", "causality": "parameter", "vector": True,
                "unit": _joint_units(chain, "rad/s"), "min": 0.0,
                "start": [j.velocity or 0.0 for j in chain.joints],
                "description": "Velocity limit (URDF <limit velocity>, 0 = none); |q_d'(t)| must stay below"})
    return out


def controller_stop_time(step: float, stable_step_max: float = 0.0) -> float:
    """Default experiment of a slave controller alone (its measurements then stand still). fmpy steps a default
    experiment at stepSize doubled until at most 1000 steps: 1000 step 2^k with the largest k <= 2 whose step
    2^k stays within the controller's stable step (the Panda's 1.5 ms: 1 s at 0.5 ms), else 4000 steps (2 s at
    0.5 ms), long enough for the torque limit and the stuck-measurement monitor (0.2 s) to act."""
    k = 2
    while k > 0 and stable_step_max and step * 2 ** k > stable_step_max:
        k -= 1
    return 1000.0 * step * 2 ** k


def position_bounds(chain: Chain) -> dict[str, list[float]]:
    """min/max per joint of q0 from the URDF position limits (fmubuild: one bound per element, FMI 3 arrays the
    envelope); none when a joint has no limit (continuous)."""
    if any(j.lower is None or j.upper is None for j in chain.joints):
        return {}
    return {"min": [j.lower for j in chain.joints], "max": [j.upper for j in chain.joints]}


def _vector_start(chain: Chain, name: str, gains: dict[str, list[float]], q0: list[float], role: str) -> list:
    js = chain.joints
    n = chain.n
    if name in gains:
        return list(gains[name])
    if name == "tau_max":
        return [j.effort or 0.0 for j in js]
    if name == "stuck_torque":   # residual test: twice the URDF friction plus 1 % of the effort (torque_limit.md)
        return [2.0 * j.friction + 0.01 * (j.effort or 0.0) for j in js]
    if name == "Bv":
        return [j.damping for j in js]
    if name == "Bf1":
        return [j.friction for j in js]
    if name == "w1":
        return [COULOMB_SHAPE if j.friction > 0 else 0.0 for j in js]
    if name == "q0":
        return list(q0)
    if name == "qs_hat0":
        return list(q0)
    return [0.0] * n


def _load_arm2(role: str) -> list[dict]:
    return tomllib.loads((ROOT / "fmus" / f"Arm2{role}" / "variables.toml").read_text())["variable"]


def role_table(chain: Chain, name: str, role: str, gains: dict[str, list[float]], q0: list[float],
               step: float, mass_scale: float = 1.0, stable_step_max: float = 0.0, traj: dict | None = None,
               scalars: dict | None = None) -> dict:
    """The variable table of one role (dict in the layout of fmus/*/variables.toml); traj: the master's trajectory
    (default: the nominal one), scalars: start values of scalar parameters (n_substeps)."""
    variables = []
    for raw in _load_arm2(role):
        if raw["name"] in ARM2_ROBOT:
            continue
        v = dict(raw)
        if v.get("vector"):
            if "start" in v:
                v["start"] = _vector_start(chain, v["name"], gains, q0, role)
            if "unit" in v:
                v["unit"] = _joint_units(chain, v["unit"] if isinstance(v["unit"], str) else v["unit"][0])
        elif v["name"] in (scalars or {}):
            v["start"] = scalars[v["name"]]
        if v["name"] == "q0":
            v.update(position_bounds(chain))
        variables.append(v)
    variables += _chain_variables(chain, "Controller's model: " if role == "SlaveController" else "",
                                  1.0 if role == "MasterRobot" else mass_scale)
    if role == "MasterRobot":
        variables += master_trajectory_variables(chain, traj or default_trajectory(chain))
    declare_initial_dependencies(variables, ARM2_ROBOT, RIGID_INITIAL_DEPENDENCIES.get(role, {}))
    fmu_name = f"{name}{role}"
    role_text = {"MasterRobot": "Master robot under a sampled joint PID tracking offset + sum a_k sin(k w t)",
                 "SlavePlant": "Slave robot: rigid plant (13) with friction (14), torque held over the step, RK4",
                 "SlaveController": "Coordination controller (2), (4), (6), (8) from position measurements only"}[role]
    return {"fmu": {"name": fmu_name,
                    "description": f"{role_text}; {chain.n}-joint serial chain '{chain.robot}' from a URDF "
                                   f"({chain.base} -> {chain.tip}).",
                    "joints": chain.n, "default_step": step,
                    "stop_time": controller_stop_time(step, stable_step_max) if role == "SlaveController" else 20.0,
                    "sources": SOURCES,
                    "documentation": "README.md",
                    **({"stable_step_max": stable_step_max} if role == "SlaveController" and stable_step_max else {})},
            "variable": variables}


# InitialUnknowns of the generated tables (tests/fmu/test_model_structure.py probes them): the hand-written
# lists, where they name only knowns the generated table has; these outputs get their own (trajectory
# offset + sum a_k sin(k w t) of joint i instead of the arm2 q_d(t)).
_TRAJECTORY = ["traj_offset[i]", "traj_a1[i]", "traj_a2[i]", "traj_a3[i]", "traj_omega"]
RIGID_INITIAL_DEPENDENCIES = {"MasterRobot": {
    "q_ref": _TRAJECTORY,
    "tau": ["Kp[i]", "Kd[i]", "tau_max[i]", "q0[i]", "qd0[i]", "encoder_resolution[i]", *_TRAJECTORY]}}


def declare_initial_dependencies(variables: list[dict], removed: set[str], own: dict[str, list]) -> None:
    """Sets initial_depends_on of every output of a generated table: `own` where given, else the hand-written
    template's list with the exclusions ("!name") of removed robot parameters dropped; a template list that
    depends on a removed parameter (which the chain parameters replace) is an error of this table, not silently
    narrowed."""
    present = {v["name"] for v in variables}
    for v in variables:
        if v["causality"] != "output":
            continue
        if v["name"] in own:
            v["initial_depends_on"] = list(own[v["name"]])
            continue
        deps = v.get("initial_depends_on")
        if deps is None:
            continue
        base = [d.removeprefix("!").split("[")[0] for d in deps]
        lost = [d for d, b in zip(deps, base) if b in removed and b not in present and not d.startswith("!")]
        if lost:
            raise ValueError(f"{v['name']}: the template's initial_depends_on names {lost}, which the generated "
                             "table replaces: give the output its own list")
        v["initial_depends_on"] = [d for d, b in zip(deps, base) if b in present or d == "*"]


BINDING = {"MasterRobot": ('#include "chain_family.h"\n#include "chain_master_trajectory.h"\n'
                           '#include "rigid_master_role.h"\n', '#include "rigid_plant_state.h"\n'),
           "SlavePlant": ('#include "chain_family.h"\n#include "rigid_slave_plant_role.h"\n',
                          '#include "rigid_plant_state.h"\n'),
           "SlaveController": ('#include "chain_family.h"\n#include "rigid_slave_controller_role.h"\n',
                               '#include "rigid_controller_state.h"\n')}


def _toml_value(x) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        if not math.isfinite(x):
            raise ValueError(f"non-finite value {x} in a generated table")
        return repr(float(x))
    if isinstance(x, str):
        return '"' + x.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(x, (list, tuple)):
        return "[" + ", ".join(_toml_value(e) for e in x) + "]"
    raise TypeError(f"cannot write {type(x).__name__} to TOML")


def table_toml(table: dict) -> str:
    lines = ["# Generated by `orchestrator robot build` from a URDF: do not edit (regenerate instead).", "[fmu]"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in table["fmu"].items()]
    for v in table["variable"]:
        lines += ["", "[[variable]]"] + [f"{k} = {_toml_value(x)}" for k, x in v.items()]
    return "\n".join(lines) + "\n"


def readme(chain: Chain, role: str, flexible: bool = False) -> str:
    rows = "\n".join(f"  {i + 1}. {j.name}: {j.kind}, axis {tuple(round(a, 6) for a in j.axis)}, body mass "
                     f"{j.mass:.6g} kg, limits {j.lower}..{j.upper}, velocity {j.velocity}, effort {j.effort}, "
                     f"damping {j.damping}, friction {j.friction}" for i, j in enumerate(chain.joints))
    locked = f"Locked at 0 and merged: {', '.join(chain.locked)}.\n" if chain.locked else ""
    return (f"{role} of the robot '{chain.robot}' generated from {Path(chain.file).name} by `orchestrator robot "
            f"build`: serial chain {chain.base} -> {chain.tip}, {chain.n} joints (fixed joints merged).\n"
            f"{locked}{rows}\n"
            f"Same interface and equations as the hand-written {'Flex2' if flexible else 'Arm2'} FMUs (see their "
            f"README); the chain parameters follow fmus/shared/{'chain_flex_family.h' if flexible else 'chain_family.h'}"
            " and src_c/rigid/serial_chain.h.\n"
            + ("Torque limit tau_max = the URDF <limit effort> of each joint (0 where it has none: no limit); "
               "stuck_timeout 0.2 s" + ("" if flexible else "; residual test stuck_torque = 2 x URDF <dynamics "
                                         "friction> + 1 % of the effort") +
               ": fmus/shared/torque_limit.md.\n" if role == "SlaveController" else ""))


def write_role(directory: Path, fmu_name: str, table: dict, binding: tuple[str, str], text: str) -> Path:
    """<directory>/<fmu_name>/{variables.toml, binding.c, binding.h, README.md}."""
    folder = directory / fmu_name
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "variables.toml").write_text(table_toml(table))
    source, header = binding
    (folder / "binding.c").write_text(f"/* {fmu_name}: generated by `orchestrator robot build`. */\n"
                                      f'#include "fmi/fmu_model.h"\n{source}')
    (folder / "binding.h").write_text(f"/* Private state of {fmu_name} (generated). */\n{header}")
    (folder / "README.md").write_text(text)
    return folder


def write_tables(chain: Chain, name: str, directory: Path, gains: dict[str, dict[str, list[float]]],
                 q0_master: list[float], q0_slave: list[float], step: float,
                 slave_mass_scale: float = 1.0, stable_step_max: float = 0.0, traj: dict | None = None,
                 scalars: dict[str, dict] | None = None) -> dict[str, Path]:
    """Writes <directory>/<Name><Role>/{variables.toml, binding.c, binding.h, README.md}; returns the folders.
    scalars: per role, start values of scalar parameters."""
    folders = {}
    for role in ROLES:
        q0 = q0_master if role == "MasterRobot" else q0_slave
        table = role_table(chain, name, role, gains.get(role, {}), q0, step, slave_mass_scale, stable_step_max,
                           traj, (scalars or {}).get(role))
        folders[role] = write_role(directory, f"{name}{role}", table, BINDING[role], readme(chain, role))
    return folders
