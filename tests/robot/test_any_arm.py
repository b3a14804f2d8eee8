"""Issue 25: any arm coordinates out of the box. Four serial arms of example-robot-data besides Panda and UR5
(Unitree Z1 and SO-101 with their grippers locked, Kinova Jaco j2s6s200, UFactory xArm7) and seeded random chains
(n = 2...7; flexible: n = 2, 4, 7; link masses over two orders of magnitude, friction from none to large, different
effort limits), built
with default options: the trajectory fits its share of the effort limits, the master is stable, the slave's
ultimate max |e| (last period, 5 s, of a 7.5 s run; 10 s flexible) is at most 10 % of every joint's amplitude, the
torques stay inside the limits, doubling the slave's Kp lowers the worst joint's error (flexible: k0 of (20)
doubled); the same for --flexible (K, J, B from a TOML; gains by root placement of lambda(s),
tuning.design_flex_gains). Each robot is built once (FMI 2, host only) into a
temporary folder."""
from __future__ import annotations

import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from orchestrator.errors import RobotError
from orchestrator.robot.build import BuildOptions, _design, _models, _slave_start, build_robot
from orchestrator.robot.examples import example_urdf
from orchestrator.robot.posture import amplitudes, design_trajectory
from orchestrator.robot.urdf import load_chain
from tests.robot import urdfs

ROBOTS = Path(example_urdf("panda")).parents[2]
ARMS = {"Z1": ("z1_description/urdf/z1.urdf", {"tip": "link06"}),
        "So101": ("so_arm_description/urdf/so101.urdf", {"tip": "gripper_link"}),
        "Jaco": ("kinova_description/robots/kinova.urdf", {}),
        "Xarm7": ("xarm_description/urdf/xarm7.urdf", {})}
PERIOD = 5.0                # of the trajectory's fundamental (2 pi 0.2 rad/s)
RIGID_STOP, FLEX_STOP = 7.5, 10.0   # flexible: k0 doubled moves the slowest root of lambda(s) to -0.3 w (-0.8 1/s)
FLEX = '[default]\nK = 5000.0\nJ = 0.1\nB = 1.0\n'
SO101 = pytest.mark.xdist_group("any_arm_so101")    # the tests that reuse the So101 build run on one worker


def random_chain(n: int, seed: int) -> list[str]:
    """A serial chain of n revolute joints: masses 0.1...10 kg (log-uniform), inertias m (0.02...0.15 m)^2,
    link lengths 0.05...0.4 m, axes z or y with a random tilt, friction 0, 0.05, 0.5 or 2 N m and damping 0...1
    N m s/rad, each effort limit 4...10 x the joint's static torque bound sum_{k >= i} m_k g r_ik."""
    rng = np.random.default_rng(seed)
    masses = 10 ** rng.uniform(-1, 1, n)
    lengths = rng.uniform(0.05, 0.4, n)
    parts = [urdfs.link("base", None)]
    for i in range(n):
        r = rng.uniform(0.02, 0.15)
        m = masses[i]
        parts.append(urdfs.link(f"l{i + 1}", float(m), inertia=f'ixx="{m * r * r:.6g}" ixy="0" ixz="0" '
                                f'iyy="{m * r * r * 0.8:.6g}" iyz="0" izz="{m * r * r * 0.6:.6g}"',
                                origin=f'<origin xyz="{0.5 * lengths[i]:.4g} 0 0" rpy="0 0 0"/>'))
    for i in range(n):
        reach = sum(masses[k] * 9.81 * sum(lengths[i:k + 1]) for k in range(i, n))
        effort = max(1.0, reach * rng.uniform(4, 10))
        friction = [0.0, 0.05, 0.5, 2.0][rng.integers(4)] * min(1.0, effort / 20)
        damping = [0.0, 0.1, 1.0][rng.integers(3)]
        axis = "0 0 1" if i % 2 == 0 else "0 1 0"
        xyz = "0 0 0.1" if i == 0 else f"{lengths[i - 1]:.4g} 0 0"
        parts.append(f'<joint name="j{i + 1}" type="revolute"><parent link="{"base" if i == 0 else f"l{i}"}"/>'
                     f'<child link="l{i + 1}"/><origin xyz="{xyz}" rpy="{rng.uniform(-0.3, 0.3):.3f} 0 0"/>'
                     f'<axis xyz="{axis}"/><limit lower="-2.5" upper="2.5" effort="{effort:.4g}" velocity="3"/>'
                     f'<dynamics damping="{damping}" friction="{friction:.4g}"/></joint>')
    return parts


def _build(tmp: Path, name: str, urdf: Path, flexible: bool = False, **kw):
    flex = None
    if flexible:
        flex = tmp / f"{name}.flex.toml"
        flex.write_text(FLEX)
    options = BuildOptions(name=name, fmi=(2,), dist=tmp / "dist", tables=tmp / "tables",
                           scenario=tmp / f"{name}.toml", force=True, flexible=flexible, flex_params=flex, **kw)
    return build_robot(urdf, options)


def _run(scenario: Path, out: Path, overrides=(), stop: float = RIGID_STOP):
    from orchestrator.execution import run_scenario
    from orchestrator.scenario import load_scenario
    sc = load_scenario(scenario)
    sc.write_csv = sc.write_plots = False
    sc.stop_time = stop
    result, memory, _ = run_scenario(sc, out, list(overrides))
    assert result.completed, result.error
    return memory


def _measure(memory, n: int, effort, stop: float = RIGID_STOP) -> dict:
    """Per joint over the last period: max |e|, amplitude of q_ref, max |tau| of the controller and the master,
    max |q_ref - q| of the master."""
    t = memory.time
    last = t >= stop - PERIOD - 1e-9
    out = {k: [] for k in ("e", "amplitude", "tau", "master_tau", "master_error")}
    for i in range(1, n + 1):
        e = np.asarray(memory[f"controller.e[{i}]"])
        assert np.all(np.isfinite(e)), i
        ref = np.asarray(memory[f"master.q_ref[{i}]"])
        out["e"].append(float(np.max(np.abs(e[last]))))
        out["amplitude"].append(float(np.max(np.abs(ref - ref[0]))))
        out["tau"].append(float(np.max(np.abs(np.asarray(memory[f"controller.tau[{i}]"])[last]))))
        out["master_tau"].append(float(np.max(np.abs(np.asarray(memory[f"master.tau[{i}]"])[last]))))
        out["master_error"].append(float(np.max(np.abs(ref - np.asarray(memory[f"master.q[{i}]"]))[last])))
    return {k: np.array(v) for k, v in out.items()}


def _slave_kp(tmp: Path, name: str) -> list[float]:
    table = tomllib.loads((tmp / "tables" / name / f"{name}SlaveController" / "variables.toml").read_text())
    return next(v["start"] for v in table["variable"] if v["name"] == "Kp")


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("any_arm")


def _check_loop(workdir: Path, name: str, result, double: bool = True, share: float = 0.10) -> dict:
    n = result.chain.n
    effort = np.array([j.effort for j in result.chain.joints])
    stop = RIGID_STOP if result.design is not None else FLEX_STOP
    base = _measure(_run(result.scenario, workdir / f"out_{name}", stop=stop), n, effort, stop)
    ratio = base["e"] / base["amplitude"]
    print(f"{name}: ultimate max|e| / amplitude [%]:", [f"{100 * r:.2f}" for r in ratio])
    predicted = result.design.prediction.ultimate if result.design is not None else \
        np.asarray(result.flex_design.report.ultimate_amplitudes)
    print(f"{name}: predicted ultimate |e| / amplitude [%]:", [f"{100 * x:.2f}" for x in predicted / base["amplitude"]])
    assert np.all(ratio <= share), ratio
    assert np.all(base["tau"] < effort) and np.all(base["master_tau"] < effort), (base["tau"], base["master_tau"])
    assert np.all(base["master_error"] < base["amplitude"]), base["master_error"]     # the master tracks q_d
    if double == "k0":     # flexible: k0 of (20) doubled (its stability limit is 3.3 x the design's, tuning.FLEX_ROOTS)
        k0 = next(v["start"] for v in tomllib.loads((workdir / "tables" / name / f"{name}SlaveController" /
                                                     "variables.toml").read_text())["variable"] if v["name"] == "k0")
        high = _measure(_run(result.scenario, workdir / f"out_{name}_k0", [f"controller.k0={2 * k0!r}"], stop), n,
                        effort, stop)
        worst = int(np.argmax(ratio))
        print(f"{name}: k0 doubled, worst joint {worst + 1}: {base['e'][worst]:.4g} -> {high['e'][worst]:.4g}")
        assert high["e"][worst] < base["e"][worst]
    elif double:
        kp = _slave_kp(workdir, name)
        high = _measure(_run(result.scenario, workdir / f"out_{name}_2kp",
                             [f"controller.Kp[{i + 1}]={2 * k!r}" for i, k in enumerate(kp)]), n, effort)
        worst = int(np.argmax(ratio))
        print(f"{name}: Kp doubled, worst joint {worst + 1}: {base['e'][worst]:.4g} -> {high['e'][worst]:.4g}")
        assert high["e"][worst] < base["e"][worst]
    return base


@pytest.mark.parametrize("name", [pytest.param(a, marks=SO101) if a == "So101" else a for a in ARMS])
def test_example_arm_coordinates_with_default_options(workdir, name):
    file, kw = ARMS[name]
    result = _build(workdir, name, ROBOTS / file, **kw)
    assert max(result.torque_use.use) <= 0.5
    assert result.design.prediction.stable_step >= 1.5 * 5e-4 and result.design.pid_stable_step >= 1.5 * 5e-4
    _check_loop(workdir, name, result)


@pytest.mark.parametrize("name", [pytest.param(a, marks=SO101) if a == "So101" else a for a in ARMS])
def test_example_arm_flexible_synchronizes(workdir, name):
    file, kw = ARMS[name]
    result = _build(workdir, name + "Flex", ROBOTS / file, flexible=True, **kw)
    assert result.flex_report.hurwitz and not result.flex_design.warnings
    assert result.flex_design.stable_step >= 1.5 * 5e-4
    _check_loop(workdir, name + "Flex", result, double="k0")


@pytest.mark.parametrize("n", range(2, 8))
def test_random_chain_design_meets_the_target(tmp_path, n):
    """The design alone for chains of every length: the trajectory fits, both sampled loops keep the step margin, and
    every joint's predicted ultimate |e| is within the 3 % target of its amplitude or the joint is named in a warning
    (the prediction bounds the friction's share by the l1 norm: conservative)."""
    urdf = urdfs.write(tmp_path / f"r{n}.urdf", random_chain(n, 100 + n))
    chain = load_chain(urdf)
    options = BuildOptions(name="R")
    models = _models(chain, options)
    traj, use = design_trajectory(chain, models)
    assert np.max(use.use) <= 0.5
    design, _, _ = _design(chain, options, models, traj, _slave_start(chain, traj["traj_offset"]))
    assert design.prediction.stable_step >= 1.5 * 5e-4 and design.pid_stable_step >= 1.5 * 5e-4
    target = design.target * amplitudes(traj)
    for i, j in enumerate(chain.joints):
        assert design.prediction.ultimate[i] <= target[i] or any(f"'{j.name}'" in w for w in design.warnings)
    assert np.all(design.prediction.ultimate <= 0.15 * amplitudes(traj)), design.prediction.ultimate


@pytest.mark.parametrize("n", range(2, 8))
def test_random_chain_coordinates_through_fmus(workdir, n):
    urdf = urdfs.write(workdir / f"random{n}.urdf", random_chain(n, 100 + n))
    result = _build(workdir, f"Random{n}", urdf)
    _check_loop(workdir, f"Random{n}", result)


@pytest.mark.parametrize("n", (2, 4, 7))
def test_random_chain_flexible_synchronizes(workdir, n):
    urdf = urdfs.write(workdir / f"random{n}f.urdf", random_chain(n, 100 + n))
    result = _build(workdir, f"Random{n}Flex", urdf, flexible=True)
    assert result.flex_report.hurwitz and not result.flex_design.warnings
    _check_loop(workdir, f"Random{n}Flex", result, double="k0")


def test_user_trajectory_that_cannot_fit_names_the_joint_and_the_torque(tmp_path, capsys):
    """--traj-a1/--traj-a2/--traj-omega kept as given: 0.1 rad at 20 rad/s needs 97 N m on the Z1's joint 2 (the
    slave's inverse dynamics) against 30 = 50 % of its 60 N m; the CLI exits non-zero before writing anything."""
    from orchestrator.cli import main
    file, kw = ARMS["Z1"]
    code = main(["robot", "build", str(ROBOTS / file), "--name", "Bad", "--tip", kw["tip"], "--traj-a1",
                 ",".join(["0.1"] * 6), "--traj-a2", ",".join(["0"] * 6), "--traj-omega", "20", "--fmi", "2",
                 "--host-only", "--dist", str(tmp_path / "dist"), "--tables", str(tmp_path / "tables"),
                 "--scenario", str(tmp_path / "bad.toml")])
    err = capsys.readouterr().err
    assert code != 0
    assert re.search(r"the --traj-\* options do not fit: joint 'joint2': the trajectory needs 9\d\.\d+ N m \(slave, "
                     r"at t = [0-9.]+ s\) against 50% of its effort limit 60 = 30", err), err
    assert not (tmp_path / "tables").exists() and not (tmp_path / "bad.toml").exists()
    with pytest.raises(RobotError, match="--traj-offset: 2 values for 6 joints"):
        _build(tmp_path, "Bad", ROBOTS / file, traj={"traj_offset": [0.0, 0.0]}, **kw)


@SO101
def test_absurd_gains_fail_with_the_divergence_message(workdir):
    """Slave Kp x 1e6 (the sampled loop far past its stable step): the run stops with the plant's divergence message
    naming the variable."""
    from orchestrator.execution import run_scenario
    from orchestrator.scenario import load_scenario
    name = "So101"
    if not (workdir / f"{name}.toml").is_file():
        file, kw = ARMS[name]
        _build(workdir, name, ROBOTS / file, **kw)
    sc = load_scenario(workdir / f"{name}.toml")
    sc.write_csv = sc.write_plots = False
    sc.stop_time = 0.5
    kp = _slave_kp(workdir, name)
    result, _, _ = run_scenario(sc, workdir / "out_diverge", [f"controller.Kp[{i + 1}]={1e6 * k!r}"
                                                               for i, k in enumerate(kp)])
    assert not result.completed
    assert re.search(r"the solution diverged: (output )?\w+\[\d\]", str(result.error)), result.error


@SO101
def test_tune_prints_the_predicted_ultimate_error_and_the_margin(workdir, capsys):
    """`tune` of a generated scenario: per joint the predicted ultimate |e| of the FMU's gains (the numbers the build
    printed), the sampled loop's step margin; `--propose` gives the same gains with the controller's n_substeps."""
    from orchestrator.cli import main
    name = "So101"
    if not (workdir / f"{name}.toml").is_file():
        file, kw = ARMS[name]
        _build(workdir, name, ROBOTS / file, **kw)
    assert main(["tune", str(workdir / f"{name}.toml")]) == 0
    out = capsys.readouterr().out
    predicted = [float(x) for x in re.findall(r"joint \d: ([0-9.e-]+) rad = ", out)]
    assert len(predicted) == 5 and all(0 < p < 0.03 * 0.22 for p in predicted), out
    assert re.search(r"sampled loop stable up to h = [0-9.e-]+ s \(margin x[0-9.]+ of the step", out)
    assert main(["tune", str(workdir / f"{name}.toml"), "--propose"]) == 0
    proposed = capsys.readouterr().out
    kp = _slave_kp(workdir, name)
    for i, k in enumerate(kp):
        assert f"--set controller.Kp[{i + 1}]={k:.6g}" in proposed


def test_tune_prints_the_flexible_prediction_and_proposes_the_design(workdir, capsys):
    """`tune` of a generated flexible scenario: per joint the predicted ultimate |e| the build printed (its
    design), the sampled error loop's margin; `--propose` gives the FMU's own k0..k3, gamma1..gamma4 (the same
    design from the controller's parameters)."""
    from orchestrator.cli import main
    name = "Z1Flex"
    file, kw = ARMS["Z1"]
    result = _build(workdir, name, ROBOTS / file, flexible=True, **kw) if not (workdir / f"{name}.toml").is_file() \
        else None
    assert main(["tune", str(workdir / f"{name}.toml")]) == 0
    out = capsys.readouterr().out
    predicted = [float(x) for x in re.findall(r"joint \d: ([0-9.e-]+) rad = ", out)]
    assert len(predicted) == 6 and all(0 < p < 0.03 * 0.2 for p in predicted), out
    if result is not None:
        assert np.allclose(predicted, result.flex_design.report.ultimate_amplitudes, rtol=1e-3)
    assert re.search(r"sampled error loop \(20\)-\(21\) stable up to h = [0-9.e-]+ s \(margin x[0-9.]+ of the "
                     r"step", out)
    assert main(["tune", str(workdir / f"{name}.toml"), "--propose"]) == 0
    proposed = capsys.readouterr().out
    table = tomllib.loads((workdir / "tables" / name / f"{name}SlaveController" / "variables.toml").read_text())
    for v in table["variable"]:
        if re.fullmatch(r"k[0-3]|gamma[1-4]", v["name"]):
            assert f"--set controller.{v['name']}={v['start']:.6g}" in proposed, v["name"]
