"""Generated per-robot chain code (orchestrator/robot/codegen.py, issue 24 item 1) against the generic recursions
of src_c/rigid/serial_chain.c and src_c/flex/flexible_chain.c, the reference: kinematics, RNEA with and without
gravity, C q' + g, C q', g, M, forward dynamics (articulated bodies against Cholesky of M), the RNEA on jets
(N, N', N'') and the flexible feedback terms (11), (12), (10), at 100 random states per robot: every family's
FMU model at its start values, Panda and UR5 from their URDFs (PandaFlex and PandaCart run the Panda chain).
And: every hand-written robot FMU runs on generated code at its start values (the exact-match dispatch)."""
from __future__ import annotations

import json
import pathlib
import re
import subprocess
import sys

import pytest

from orchestrator.robot import codegen
from orchestrator.robot.examples import example_urdf
from orchestrator.robot.tables import chain_values
from orchestrator.robot.urdf import load_chain

ROOT = pathlib.Path(__file__).resolve().parents[2]
SRC = ROOT / "src_c"
TOOLS = ROOT / "tests" / "c" / "tools"
RELATIVE = 1e-12
sys.path.insert(0, str(ROOT / "fmus"))
import fmubuild  # noqa: E402

FAMILY_FMUS = sorted(p.name for p in (ROOT / "fmus").iterdir()
                     if (p / "binding.c").exists() and codegen.FAMILY_HEADER.search((p / "binding.c").read_text()))


def _fmu_model(name: str) -> codegen.Model:
    table = fmubuild.load_table(ROOT / "fmus" / name)
    return codegen.model_of_table({v.name: v.start for v in table.variables if v.start is not None}, table.folder)


def _models() -> list[tuple[str, codegen.Model]]:
    models = [(name.lower(), _fmu_model(name)) for name in FAMILY_FMUS]
    for robot, kwargs in (("panda", {"tip": "panda_link8"}), ("ur5", {})):
        chain = load_chain(example_urdf(robot), **kwargs)
        models.append((robot, codegen.model_chain(chain_values(chain), 9.81)))
        models.append((robot + "_slave", codegen.model_chain(chain_values(chain, 1.15), 9.81)))
    return models


def _check_binary(out: pathlib.Path, models, **options) -> pathlib.Path:
    (out / "gen.c").write_text(codegen.generate(models, **options))
    binary = out / "check"
    subprocess.run(["cc", "-std=c99", "-O1", "-Wall", "-Wextra", "-Wpedantic", "-Werror", f"-I{SRC}", "-o", str(binary),
                    str(TOOLS / "codegen_check.c"), str(out / "gen.c"), str(SRC / "rigid" / "serial_chain.c"),
                    str(SRC / "flex" / "flexible_chain.c"), str(SRC / "numerics" / "rk4.c"), "-lm"],
                   check=True, capture_output=True, text=True)
    return binary


def _worst(binary: pathlib.Path, names: list[str]) -> dict[str, float]:
    lines = subprocess.run([str(binary), "100"], check=True, capture_output=True, text=True).stdout.split("\n")
    worst: dict[str, float] = {}
    for line in filter(None, lines):
        index, function, err = line.split()
        worst[f"{names[int(index)]}.{function}"] = float(err)
    return worst


@pytest.fixture(scope="module")
def check_binary(tmp_path_factory):
    out = tmp_path_factory.mktemp("codegen")
    models = _models()
    unique = []   # generate() drops repeated models: the names of the ones it kept, in order
    for name, m in models:
        if m not in [u for _, u in unique]:
            unique.append((name, m))
    return _check_binary(out, models), [name for name, _ in unique]


def test_generated_code_equals_generic_chain(check_binary):
    binary, names = check_binary
    worst = _worst(binary, names)
    assert len(worst) == 13 * len(names)
    print({k: f"{v:.1e}" for k, v in worst.items() if v > 1e-15})
    bad = {k: v for k, v in worst.items() if not v <= RELATIVE}
    assert not bad, bad
    # all but the two other algorithms (composite bodies, articulated bodies) keep the generic's operation order
    inexact = {k: v for k, v in worst.items() if v != 0.0 and k.split(".")[1] not in ("crba", "aba")}
    assert not inexact, inexact


def test_rigid_fmu_code_runs_forward_dynamics_on_link_frame_kinematics(tmp_path):
    """The rigid FMUs' code (RIGID_FMU, M by composite bodies) has the link-frame kinematics that
    rigid_forward_dynamics runs on: its q, R, p are the generic chain's bit for bit, and q'' over it (no world
    pose) agrees with the generic chain's to RELATIVE."""
    models = [(name, m) for name, m in _models() if name in ("panda", "ur5")]
    worst = _worst(_check_binary(tmp_path, models, functions=codegen.RIGID_FMU, crba_mass_matrix=True),
                   [name for name, _ in models])
    assert all(f"static void {name}_local_kinematics(" in (tmp_path / "gen.c").read_text() for name, _ in models)
    for name, _ in models:
        assert worst[f"{name}.local_kinematics"] == 0.0
        assert worst[f"{name}.aba"] <= RELATIVE   # index 7: rigid_forward_dynamics, here CRBA + Cholesky
    assert "_local_kinematics(" not in codegen.generate(models, functions=codegen.RIGID_FMU)   # beside Jacobian M


def test_generated_code_folds_constants():
    """A planar arm about z: no product with the zero entries of the axes, inertias or offsets survives."""
    arm2 = _fmu_model("Arm2SlavePlant")
    text = codegen.generate([("arm2", arm2)])
    assert " * 0.0" not in text and "0.0 * " not in text
    body = text.split("static void arm2_gravity(")[1].split("}")[0]
    assert body.count("cos(") + body.count("sin(") <= 4   # sin/cos of q1, q2 only
    assert body.count(" = ") < 40   # two terms of g = dU/dq, a few products each


ROBOT_TABLES = sorted(p.parent for p in (ROOT / "build" / "robots").glob("*/*/variables.toml"))


@pytest.mark.parametrize("folder", [ROOT / "fmus" / n for n in FAMILY_FMUS] + ROBOT_TABLES,
                         ids=FAMILY_FMUS + [p.name for p in ROBOT_TABLES])
def test_fmu_runs_generated_code_at_its_start_values(folder, tmp_path):
    """The model an FMU builds at its start values is the one its generated code was made for (hand-written
    families, and the URDF robots' tables of `make robots` when built)."""
    table = fmubuild.load_table(folder)
    sources = fmubuild.stage_sources(table, 2, tmp_path)
    family = re.search(r'#include "(\w+_family)\.h"', (tmp_path / "binding.c").read_text()).group(1)
    flex = ["-DFLEX"] if family in ("flex1_family", "flex2_family", "cft4flex_family", "chain_flex_family") else []
    c_files = [str(tmp_path / s) for s in sources if s.endswith(".c") and not s.startswith("fmi/") and s != "binding.c"]
    import fmpy
    headers = pathlib.Path(fmpy.__file__).parent / "c-code"
    subprocess.run(["cc", "-std=c99", "-O0", f"-I{tmp_path}", f"-I{headers}", f'-DFAMILY="{family}.h"', *flex,
                    "-o", str(tmp_path / "attach"), str(TOOLS / "attach_check.c"), *c_files, "-lm"],
                   check=True, capture_output=True, text=True)
    assert subprocess.run([str(tmp_path / "attach")], capture_output=True, text=True).stdout.strip() == "1"


@pytest.mark.parametrize("scenario", ["flex2", "cft4", "arm2"])
def test_fmus_on_generated_code_give_the_generic_chains_results(scenario, tmp_path, monkeypatch):
    """The shipped FMUs (generated code) against the same FMUs built on the generic chain alone (a generated file
    with no robot: rigid_chain_code_attach leaves every model on the generic chain), 1 s of the scenario. The
    flexible FMUs keep the generic chain's operation order: bit for bit the same results. The rigid ones take M by
    composite bodies (another operation order): every recorded output within 1e-10 of the generic chain's."""
    import fmpy
    import numpy as np
    import tomllib

    def generic_only(table, staging):
        (staging / "rigid_chain_code.c").write_text(codegen.generate([]))
        return ["rigid_chain_code.c"]
    monkeypatch.setattr(fmubuild, "chain_code_source", generic_only)
    spec = tomllib.loads((ROOT / "scenarios" / f"{scenario}.toml").read_text())
    sets = []
    for instance, entry in spec["instances"].items():
        name = pathlib.Path(entry["fmu"]).stem
        assert (ROOT / "fmus" / "dist" / "fmi2" / f"{name}.fmu").exists(), "run `make fmus` first"
        out = tmp_path / f"{name}.fmu"
        fmubuild.build(name, 2, out, {fmubuild.HOST_PLATFORM: "gcc"}, "-std=c99 -O2 -fPIC -fvisibility=hidden", "",
                       str(pathlib.Path(fmpy.__file__).parent / "c-code"))
        sets += ["--set", f"instances.{instance}.fmu={out}"]
    results = []
    for tag, extra in (("generated", []), ("generic", sets)):
        subprocess.run([sys.executable, "-m", "orchestrator", "run", str(ROOT / "scenarios" / f"{scenario}.toml"),
                        "--stop-time", "1", "--no-plots", "-q", "--no-progress", "--output", str(tmp_path / tag),
                        *extra], check=True, capture_output=True, text=True, cwd=ROOT)
        results.append((tmp_path / tag / "results.csv").read_text())
    summary = json.loads((tmp_path / "generic" / "summary.json").read_text())
    assert all(pathlib.Path(f["file"]).parent == tmp_path for f in summary["fmus"])   # the generic builds ran
    if scenario.startswith("flex"):
        assert results[0] == results[1]
        return
    generated, generic = (np.loadtxt(r.splitlines()[1:], delimiter=",") for r in results)
    assert results[0].splitlines()[0] == results[1].splitlines()[0] and generated.shape == generic.shape
    assert np.abs(generated - generic).max() <= 1e-10


def test_controller_caches_follow_parameters_set_after_outputs(tmp_path):
    """The Panda controller caches the generated code of its model and the frame M_s(q_s) of its outputs
    (chain_code.h, rigid_slave_controller_role.h): outputs read in initialization mode at the start values, then
    the link masses changed (the model leaves the generated code's), must give what an instance that never saw the
    start values gives, and differ from the start values' outputs."""
    import fmpy
    from fmpy.fmi2 import FMU2Slave
    fmu = ROOT / "fmus" / "dist" / "fmi2" / "PandaSlaveController.fmu"
    if not fmu.exists():
        pytest.skip("run `make robots` first")
    md = fmpy.read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    masses = [float(v.start) for v in md.modelVariables if v.name.startswith("mass[")]
    unzipped = fmpy.extract(str(fmu), unzipdir=str(tmp_path / "fmu"))

    def run(peek_first: bool, scale: float):
        s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=f"c{peek_first}{scale}")
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.setReal([vr[f"q_s[{i}]"] for i in range(1, 8)], [0.3, -0.4, 0.2, -1.9, 0.1, 1.5, 0.6])
        s.setReal([vr[f"q_m[{i}]"] for i in range(1, 8)], [0.31, -0.38, 0.2, -1.9, 0.12, 1.5, 0.6])
        taus = [vr[f"tau[{i}]"] for i in range(1, 8)]
        if peek_first:
            s.getReal(taus)
        s.setReal([vr[f"mass[{i}]"] for i in range(1, 8)], [m * scale for m in masses])
        s.exitInitializationMode()
        out = list(s.getReal(taus))
        for k in range(4):
            s.doStep(currentCommunicationPoint=k * 5e-4, communicationStepSize=5e-4)
            out += list(s.getReal(taus))
        s.terminate()
        s.freeInstance()
        return out
    changed = run(True, 1.3)
    assert changed == run(False, 1.3)
    assert changed != run(False, 1.0)
