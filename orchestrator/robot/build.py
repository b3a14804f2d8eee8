"""`orchestrator robot build ROBOT.urdf --name Panda`: a URDF -> the three FMUs (master robot, slave plant, slave
controller, rigid: (2), (4), (6), (8)) and a scenario skeleton.

Trajectory: orchestrator.robot.posture.design_trajectory (the whole period within a share of the effort limits, inside
the position and velocity limits). Gains: orchestrator.tuning.design_arm_gains (rigid: master PID and slave
controller on the linearization along the trajectory, to a predicted ultimate error) or design_flex_gains (§7,
--flexible). The slave is a copy
of the master with every link mass and inertia scaled by slave_mass_scale (default 1.15), the controller's own
model = the slave's true parameters. Nothing is written when the URDF is rejected."""
from __future__ import annotations

import dataclasses
import math
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from ..errors import RobotError
from ..tuning import (ArmDesign, FlexDesign, FlexGains, FlexReport, design_arm_gains, design_flex_gains,
                      format_arm_design, format_flex_design, format_flex_report, rk4_substeps)
from .cartesian import NOT_FLEXIBLE, cartesian_master_table, write_cartesian_master
from .chainlib import ChainModel
from .flex import FLEX_BINDING, flex_default_trajectory, flex_role_table, load_flex_params
from .posture import FRACTION, TorqueUse, amplitudes, design_trajectory, samples
from .tables import ROLES, chain_values, default_trajectory, readme, write_role, write_tables
from .urdf import Chain, load_chain

ROOT = Path(__file__).resolve().parents[2]
# -O3: the robot FMUs' loops (RK4 stages, observers) inline and unroll; the same IEEE operations as -O2 (no
# reassociation, FMA contraction off on every platform: fmubuild.platform_flags), bit for bit the same results.
DEFAULT_CFLAGS = "-std=c99 -O3 -fPIC -Wall -Wextra -Wpedantic -Werror -fvisibility=hidden"
SLAVE_OFFSET = 0.05   # slave start = master start + 0.05 rad (0.01 m) per joint, inside the limits
HOST_PLATFORM = "x86_64-linux"
# The cross compilers of the other platforms, as the Makefile's MINGW_CC and ARM_CC (make system-deps installs them).
CROSS_COMPILERS = (("x86_64-windows", "x86_64-w64-mingw32-gcc"), ("aarch64-linux", "aarch64-linux-gnu-gcc"))


def installed_platforms(cc: str = "gcc") -> tuple[tuple[str, str], ...]:
    """x86_64-linux with cc, plus every platform whose cross compiler is on PATH (what `make fmus` builds)."""
    return ((HOST_PLATFORM, cc),) + tuple((p, c) for p, c in CROSS_COMPILERS if shutil.which(c))


@dataclasses.dataclass(frozen=True)
class BuildOptions:
    name: str
    joints: tuple[str, ...] | None = None
    tip: str | None = None
    fmi: tuple[int, ...] = (2, 3)
    step: float = 0.0005
    slave_mass_scale: float = 1.15
    dist: Path = ROOT / "fmus" / "dist"
    tables: Path = ROOT / "build" / "robots"
    scenario: Path | None = None          # default scenarios/<name>.toml; never overwritten without force
    force: bool = False
    flexible: bool = False                # flexible-joint family (17)-(24) instead of the rigid (2)-(8)
    flex_params: Path | None = None       # K, J, B per joint (orchestrator.robot.flex)
    flex_gains: str = "design"            # flexible: "design" (root placement, design_flex_gains) or "paper" (§8)
    trajectory: str = "joint"             # master's q_d: "joint" harmonics or "cartesian" tip path (rigid only)
    cc: str = "gcc"
    cflags: str = DEFAULT_CFLAGS
    ldflags: str = ""
    platforms: tuple[tuple[str, str], ...] = ()   # (FMI 3 platform tuple, C compiler); () = x86_64-linux with cc
                                                  # (the CLI passes installed_platforms() unless --platform/--host-only)
    fmi3_scalar: bool = False             # also the scalar FMI 3 build into <dist>/fmi3-scalar (fmubuild --fmi3-scalar)
    traj: dict | None = None              # the user's traj_offset, traj_a1..a3 (lists), traj_omega (kept, checked)
    torque_fraction: float = FRACTION     # share of each effort limit the trajectory may need


@dataclasses.dataclass(frozen=True)
class BuildResult:
    chain: Chain
    fmus: tuple[Path, ...]
    scenario: Path | None
    scenario_written: bool
    seconds: float
    spectral_radius: float
    torque_use: TorqueUse | None = None
    design: ArmDesign | None = None       # rigid: the gains' predicted errors and margins
    flex_report: FlexReport | None = None
    warnings: tuple[str, ...] = ()
    flex_design: FlexDesign | None = None     # flexible: the root placement, predicted errors, torques, margin

    def report(self, step: float) -> str:
        """The lines `robot build` prints about the trajectory and the gains."""
        lines = []
        if self.torque_use is not None:
            i = self.torque_use.worst
            j = self.chain.joints[i]
            lines.append(f"trajectory: worst torque use {100 * self.torque_use.use[i]:.1f} % of the effort limit at "
                         f"joint '{j.name}' ({self.torque_use.needed[i]:.4g} of {j.effort or 0:g}, "
                         f"{self.torque_use.robot[i]})")
        names = [j.name for j in self.chain.joints]
        if self.design is not None:
            lines.append(format_arm_design(self.design, names, step, SERVO_PERIOD))
        if self.flex_report is not None:
            lines.append(format_flex_report(self.flex_report))
        if self.flex_design is not None:
            lines.append(format_flex_design(self.flex_design, names, step))
        return "\n".join(lines)


def _slave_start(chain: Chain, q0: list[float]) -> list[float]:
    out = []
    for j, q in zip(chain.joints, q0):
        d = 0.01 if j.prismatic else SLAVE_OFFSET
        if j.upper is not None and q + d > j.upper:
            d = -d
        out.append(q + d)
    return out


SERVO_PERIOD = 5e-4     # the master's servo_period and the plants' max_step (fmubuild's defaults)
CONFIGURATIONS = 6      # points of one period where the loops are linearized


def _models(chain: Chain, options: BuildOptions) -> dict[str, ChainModel]:
    return {"master": ChainModel(chain_values(chain), -chain.gravity[2]),
            "slave": ChainModel(chain_values(chain, options.slave_mass_scale), -chain.gravity[2])}


def _design(chain: Chain, options: BuildOptions, models: dict[str, ChainModel], traj: dict, q0_slave: list[float]):
    """Slave and master gains designed along the trajectory (orchestrator.tuning.design_arm_gains), and the RK4 steps
    per internal step (n_substeps) of the master and the slave plant that keep their own fastest mode resolved."""
    _, q, _, _ = samples(traj, CONFIGURATIONS)
    lin = {k: [(m.mass_matrix(x), m.gravity_jacobian(x)) for x in q] for k, m in models.items()}
    bv = [j.damping for j in chain.joints]
    plant = rk4_substeps(lin["slave"], bv, SERVO_PERIOD)
    master = rk4_substeps(lin["master"], bv, SERVO_PERIOD)
    design = design_arm_gains(lin["slave"], lin["master"], options.step, SERVO_PERIOD, float(traj["traj_omega"]),
                              [traj[k] for k in ("traj_a1", "traj_a2", "traj_a3")], amplitudes(traj), bv,
                              [j.friction for j in chain.joints], [j.name for j in chain.joints],
                              plant_substeps=math.ceil(options.step / SERVO_PERIOD - 1e-9) * plant,
                              master_substeps=master)
    gains = {"MasterRobot": {k: list(v) for k, v in design.pid.items()},
             "SlaveController": {**{k: list(getattr(design.slave, k)) for k in ("Kp", "Kd", "Lp1", "Lp2")},
                                 # the observer starts at the first measured error, as the slave at q_s(0)
                                 "e_hat0": [float(x) for x in np.subtract(q0_slave, traj["traj_offset"])]}}
    return design, gains, {"MasterRobot": {"n_substeps": master}, "SlavePlant": {"n_substeps": plant},
                           "SlaveController": {"n_substeps": design.controller_substeps}}


def _flex_tables(chain: Chain, options: BuildOptions, q0_master: list[float], q0_slave: list[float], traj: dict,
                 use: TorqueUse | None = None):
    """The flexible family's tables: rotors start where the springs hold the links at rest,
    theta(0) = q(0) + K^-1 g(q(0)) (master with its masses, slave with its own), observers at the slave's start;
    the slave controller's gains from design_flex_gains (§7, root placement) for the master's single harmonic, the
    slave's M(q) along it and each joint's K, J, B and effort limit."""
    flex = load_flex_params(chain, options.flex_params)
    source = str(options.flex_params) if options.flex_params else (
        "the URDF's <dynamics K> with the TOML next to it" if Path(chain.file).with_suffix(".flex.toml").is_file()
        else "the URDF's <dynamics K>")
    K = np.array(flex["K"])
    g_master = ChainModel(chain_values(chain), -chain.gravity[2]).gravity(q0_master)
    g_slave = ChainModel(chain_values(chain, options.slave_mass_scale), -chain.gravity[2]).gravity(q0_slave)
    theta_master = list(np.array(q0_master) + g_master / K)
    theta_slave = list(np.array(q0_slave) + g_slave / K)
    starts = {"MasterRobot": {"q0": q0_master, "theta0": theta_master},
              "SlavePlant": {"q0": q0_slave, "theta0": theta_slave},
              "SlaveController": {"q_hat0": q0_slave, "theta_hat0": theta_slave,
                                  "tau_max": [j.effort or 0.0 for j in chain.joints]}}   # URDF <limit effort>
    ftraj = flex_default_trajectory(chain, traj)
    _, q, _, _ = samples(ftraj, CONFIGURATIONS)
    slave = _models(chain, options)["slave"]
    design = design_flex_gains(amplitudes(ftraj), float(ftraj["traj_omega"]), options.step,
                               [slave.mass_matrix(x) for x in q], K, flex["J"], flex["B"],
                               [j.effort or 0.0 for j in chain.joints], np.subtract(q0_slave, q0_master),
                               None if use is None else use.needed, [j.name for j in chain.joints],
                               fixed=FlexGains.from_parameters({}) if options.flex_gains == "paper" else None)
    gains = design.gains
    fast = _flex_fastest_mode(chain, options, K, flex, ftraj)
    internal = max(1, math.ceil(fast * SERVO_PERIOD))         # RK4 |lambda| dt <= 1 (the plants' own modes)
    scalars = {"SlaveController": {**{f"k{i}": k for i, k in enumerate(gains.k)},
                                   **{f"gamma{i + 1}": x for i, x in enumerate(gains.gamma)},
                                   "n_substeps": max(1, math.ceil(fast * options.step))},
               "MasterRobot": {"n_substeps": internal}, "SlavePlant": {"n_substeps": internal}}
    folders = {}
    for role in ROLES:
        table = flex_role_table(chain, options.name, role, flex, starts[role], options.step,
                                options.slave_mass_scale, ftraj, scalars.get(role))
        text = (readme(chain, role, flexible=True) +
                f"Flexible joints (1)-(3): K = {flex['K']}, J = {flex['J']}, B = {flex['B']} (from {source}).\n")
        folders[role] = write_role(options.tables / options.name, f"{options.name}{role}", table, FLEX_BINDING[role],
                                   text)
    return folders, source, design


def _flex_fastest_mode(chain: Chain, options: BuildOptions, K: np.ndarray, flex: dict, traj: dict) -> float:
    """Largest |eigenvalue| of the linearized elastic-joint plant (1)-(2) along the trajectory, master and slave:
    x = [q, theta, q', theta'], M q'' = K (theta - q) - G q, J theta'' = K (q - theta) - B theta'. A light link on a
    stiff spring (a wrist of 1e-4 kg m^2 on 5e3 N m/rad: 7e3 1/s) needs RK4 substeps."""
    n = chain.n
    Kd, J, B = np.diag(K), np.diag(flex["J"]), np.diag(flex["B"])
    Jinv = np.linalg.inv(J)
    Z, I = np.zeros((n, n)), np.eye(n)
    fastest = 0.0
    _, q, _, _ = samples(traj, CONFIGURATIONS)
    for model in _models(chain, options).values():
        for x in q:
            Minv = np.linalg.inv(model.mass_matrix(x))
            A = np.block([[Z, Z, I, Z], [Z, Z, Z, I],
                          [-Minv @ (Kd + model.gravity_jacobian(x)), Minv @ Kd, Z, Z],
                          [Jinv @ Kd, -Jinv @ Kd, Z, -Jinv @ B]])
            fastest = max(fastest, float(np.max(np.abs(np.linalg.eigvals(A)))))
    return fastest


def _fmi_headers() -> str:
    import fmpy      # on first use (start-up time of the command line)
    return str(Path(fmpy.__file__).parent / "c-code")


def scenario_name(name: str) -> str:
    """Panda -> panda, UR5 -> ur5, PandaFlex -> panda_flex."""
    return re.sub(r"(?<=[a-z0-9])(?=[A-Z][a-z])", "_", name).lower()


FLEX_RECORDING = '''[recording]
interval = 0.001
variables = ["master.q_ref", "master.q", "master.tau", "slave.q", "slave.theta", "controller.e", "controller.tau",
             "controller.e_hat", "controller.q_hat", "controller.theta_hat"]
'''


def fmu_folder_text(dist: Path, fmi: int, scenario: Path) -> str:
    """<dist>/fmi<fmi> as the skeleton names it: relative to the scenario file's own folder (where the scenario
    loader resolves FMU paths), '/'-separated, escaped for a TOML string; absolute only where no relative path
    exists (another drive)."""
    target = (Path(dist) / f"fmi{fmi}").resolve()
    try:
        text = Path(os.path.relpath(target, Path(scenario).parent.resolve())).as_posix()
    except ValueError:
        text = target.as_posix()
    return text.replace("\\", "\\\\").replace('"', '\\"')


def flex_scenario_text(chain: Chain, name: str, fmi: int, step: float, scale: float, flex_source: str,
                       fmus: str | None = None, gains: str = "design") -> str:
    text = scenario_text(chain, name, fmi, step, scale, fmus=fmus)
    head, _, rest = text.partition("name = ")
    head = (f"# Flexible-joint synchronization (seed \"flexible_joint_synchronization\") on the {chain.n}-joint robot\n"
            f"# '{chain.robot}' with elastic joints, generated from {Path(chain.file).name} by `orchestrator robot build "
            f"--name {name} --flexible`\n# (chain {chain.base} -> {chain.tip}; K, J, B: {flex_source}). Master: feedback "
            f"linearization (9)-(12) and tracking (15);\n# slave = the same robot with link masses and inertias x "
            f"{scale:g}; slave controller (17)-(24) with "
            f"{'the gains of §8' if gains == 'paper' else 'gains by root placement of lambda(s) (§7)'}.\n")
    rest = rest.replace("rigid master-slave", "flexible-joint").replace("coordinated with the master",
                                                                           "synchronized with the master")
    body = "name = " + rest
    start = body.index("[recording]")
    end = body.index("[metrics]")
    return head + body[:start] + FLEX_RECORDING + "\n" + body[end:]


def scenario_text(chain: Chain, name: str, fmi: int, step: float, scale: float, trajectory: str = "joint",
                  fmus: str | None = None) -> str:
    """The skeleton; fmus: the FMU folder relative to the scenario's folder (default ../fmus/dist/fmi<fmi>)."""
    text = _rigid_scenario_text(chain, name, fmi, step, scale, fmus or f"../fmus/dist/fmi{fmi}")
    if trajectory == "cartesian":
        text = text.replace("by `orchestrator robot build --name {name}`".format(name=name),
                            f"by `orchestrator robot build --name {name} --trajectory cartesian`").replace(
            "tracking q_d = offset + sum a_k sin(k w t);",
            "tracking the inverse kinematics\n# of the tip path x_d = c + sum a_k sin(k w t);")
    return text


def _rigid_scenario_text(chain: Chain, name: str, fmi: int, step: float, scale: float, fmus: str) -> str:
    n = chain.n
    return f'''# Rigid master-slave coordination (seed "rigid_master_slave_coordination") on the {n}-joint robot
# '{chain.robot}' generated from {Path(chain.file).name} by `orchestrator robot build --name {name}`
# (chain {chain.base} -> {chain.tip}). Master under its sampled joint PID tracking q_d = offset + sum a_k sin(k w t);
# slave = the same robot with link masses and inertias x {scale:g}; slave controller (2), (4), (6), (8) with its
# model = the slave's parameters and the gains proposed by `orchestrator tune` at the step below.
name = "{scenario_name(name)}"
description = "{name}: generated {n}-joint robot, slave coordinated with the master from position measurements only"

[algorithm]
kind = "gauss-seidel"
step = {step!r}
start_time = 0.0
stop_time = 20.0

[instances.master]
fmu = "{fmus}/{name}MasterRobot.fmu"

[instances.slave]
fmu = "{fmus}/{name}SlavePlant.fmu"

[instances.controller]
fmu = "{fmus}/{name}SlaveController.fmu"

[[connections]]
from = "master.q"
to = "controller.q_m"

[[connections]]
from = "slave.q"
to = "controller.q_s"

[[connections]]
from = "controller.tau"
to = "slave.tau"

[recording]
interval = 0.001
variables = ["master.q_ref", "master.q", "master.tau", "slave.q", "controller.e", "controller.tau",
             "controller.e_hat", "controller.qs_hat"]

[metrics]
error = "controller.e"
torque = "controller.tau"
'''


def build_robot(urdf: Path, options: BuildOptions) -> BuildResult:
    start = time.perf_counter()
    if not re.fullmatch(r"[A-Z][A-Za-z0-9]{0,39}", options.name):
        raise RobotError(str(urdf), f"--name '{options.name}': a C identifier starting with a capital letter "
                                    "(letters and digits, at most 40)")
    if not options.step > 0 or not np.isfinite(options.step):
        raise RobotError(str(urdf), f"--step {options.step}: must be a positive number of seconds")
    if options.trajectory not in ("joint", "cartesian"):
        raise RobotError(str(urdf), f"--trajectory {options.trajectory}: 'joint' or 'cartesian'")
    if options.flex_gains not in ("design", "paper"):
        raise RobotError(str(urdf), f"--flex-gains {options.flex_gains}: 'design' or 'paper'")
    if options.trajectory == "cartesian" and options.flexible:
        raise RobotError(str(urdf), NOT_FLEXIBLE)
    # every rejection happens before writing. The rigid robots' rotations snapped (cos(pi/2) = 6.1e-17 -> 0: fewer
    # products in the generated code; their scenarios' outputs move by < 1e-11); the flexible loops amplify that
    # 1e-16 change of the dynamics to 3e-8 N m over the PandaFlex scenario: their chain stays as the URDF gives it.
    chain = load_chain(Path(urdf), options.joints, options.tip, snap_rotations=not options.flexible)
    if not 0 < options.torque_fraction <= 1:
        raise RobotError(str(urdf), f"--torque-fraction {options.torque_fraction}: must be in (0, 1]")
    models = _models(chain, options)
    if options.trajectory == "cartesian":     # the tip path holds the nominal posture (orchestrator.robot.cartesian)
        traj, use = default_trajectory(chain), None
    else:
        traj, use = design_trajectory(chain, models, options.traj, options.torque_fraction, str(urdf))
    q0_master = list(traj["traj_offset"])
    q0_slave = _slave_start(chain, q0_master)
    design, flex_report, flex_design, warnings = None, None, None, ()
    if options.flexible:
        folders, flex_source, flex_design = _flex_tables(chain, options, q0_master, q0_slave, traj, use)
        flex_report, warnings = flex_design.report, flex_design.warnings
        rho = flex_design.spectral_radius
    else:
        design, gains, scalars = _design(chain, options, models, traj, q0_slave)
        rho, warnings = design.prediction.spectral_radius, design.warnings
        stable_step = math.floor(design.prediction.stable_step * 1e4) / 1e4
        if options.trajectory == "cartesian":   # checked before anything is written
            cartesian_master_table(chain, options.name, gains["MasterRobot"], q0_master, options.step)
        folders = write_tables(chain, options.name, options.tables / options.name, gains, q0_master, q0_slave,
                               options.step, options.slave_mass_scale, stable_step, traj, scalars)
        if options.trajectory == "cartesian":
            folders["MasterRobot"] = write_cartesian_master(chain, options.name, options.tables / options.name,
                                                            gains["MasterRobot"], q0_master, options.step)
    built = []
    variants = [(fmi, f"fmi{fmi}", []) for fmi in options.fmi]
    if options.fmi3_scalar:
        variants.append((3, "fmi3-scalar", ["--fmi3-scalar"]))
    platform_args = [a for platform, cc in options.platforms for a in ("--platform", f"{platform}={cc}")]
    for fmi, folder, extra in variants:
        for role in ROLES:
            fmu_name = f"{options.name}{role}"
            out = options.dist / folder / f"{fmu_name}.fmu"
            cmd = [sys.executable, str(ROOT / "fmus" / "fmubuild.py"), "--name", fmu_name, "--fmi", str(fmi),
                   "--out", str(out), "--table", str(folders[role]), "--cc", options.cc, "--cflags", options.cflags,
                   f"--ldflags={options.ldflags}", "--fmi-headers", _fmi_headers(), *platform_args, *extra]
            result = subprocess.run(cmd, capture_output=True, text=True)
            if result.returncode != 0:
                raise RobotError(str(urdf), f"building {fmu_name} ({folder}) failed:\n"
                                            f"{(result.stdout + result.stderr).strip()[-2000:]}")
            built.append(out)
    scenario = options.scenario or ROOT / "scenarios" / f"{scenario_name(options.name)}.toml"
    written = options.force or not scenario.exists()
    if written:
        scenario.parent.mkdir(parents=True, exist_ok=True)
        fmus = fmu_folder_text(options.dist, options.fmi[0], scenario)
        scenario.write_text(flex_scenario_text(chain, options.name, options.fmi[0], options.step,
                                               options.slave_mass_scale, flex_source, fmus, options.flex_gains)
                            if options.flexible else
                            scenario_text(chain, options.name, options.fmi[0], options.step,
                                          options.slave_mass_scale, options.trajectory, fmus))
    return BuildResult(chain, tuple(built), scenario, written, time.perf_counter() - start, rho, use, design,
                       flex_report, tuple(warnings), flex_design)
