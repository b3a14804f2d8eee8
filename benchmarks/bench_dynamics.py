"""`make bench-dynamics`: pinocchio's rnea, crba, aba, computeRNEADerivatives next to our generated and generic
chain code on Panda, UR5 (from their URDFs) and the Arm2 and Cft4 chains (written as URDF from our tables), one
C++ program (benchmarks/dynamics_bench.cpp), same compiler flags (-O2 -DNDEBUG), median of 101 batches of 2000
calls. Writes benchmarks/results.json ("dynamics") and prints a table. Not a test: measure on a quiet machine."""
from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys
import sysconfig
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "fmus"))
import fmubuild  # noqa: E402
from orchestrator.robot import codegen  # noqa: E402
from orchestrator.robot.examples import example_urdf  # noqa: E402
from orchestrator.robot.tables import chain_values  # noqa: E402
from orchestrator.robot.urdf import load_chain  # noqa: E402

OUT = ROOT / "build" / "bench" / "dynamics"
FLAGS = ["-O2", "-DNDEBUG"]
PIN_DEFINES = ["-DBOOST_MPL_LIMIT_LIST_SIZE=30", "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30",
               "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "-DBOOST_FUSION_INVOKE_MAX_ARITY=12"]


def robots():
    """(name, our model, URDF path, locked joints): Panda and UR5 as published, Arm2 and Cft4 written from our tables."""
    out = []
    for robot, kwargs in (("Panda", {"tip": "panda_link8"}), ("UR5", {})):
        path = example_urdf(robot.lower())
        chain = load_chain(path, **kwargs)
        out.append((robot, codegen.model_chain(chain_values(chain), 9.81), path, chain.locked))
    OUT.mkdir(parents=True, exist_ok=True)
    for robot, fmu in (("Arm2", "Arm2SlavePlant"), ("Cft4", "Cft4SlavePlant")):
        table = fmubuild.load_table(ROOT / "fmus" / fmu)
        model = codegen.model_of_table({v.name: v.start for v in table.variables if v.start is not None}, table.folder)
        path = OUT / f"{robot}.urdf"
        path.write_text(codegen.model_urdf(model, robot))
        out.append((robot, model, path, ()))
    return out


def pinocchio_text(name: str, model: codegen.Model, urdf: pathlib.Path, locked) -> pathlib.Path:
    import numpy as np
    import pinocchio as pin
    full = pin.buildModelFromUrdf(str(urdf))
    if locked:
        full = pin.buildReducedModel(full, [full.getJointId(n) for n in locked], pin.neutral(full))
    full.gravity.linear = np.array(model.gravity)
    full.armature = np.array([j.rotor_inertia for j in model.joints])
    path = OUT / f"{name}.pinocchio.txt"
    full.saveToText(str(path))
    return path


def build(models) -> pathlib.Path:
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "robots_code.c").write_text(codegen.generate([(name.lower(), m) for name, m, _, _ in models]))
    prefix = pathlib.Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix"
    objects = []
    for src in (OUT / "robots_code.c", ROOT / "src_c" / "rigid" / "serial_chain.c"):
        obj = OUT / (src.stem + ".o")
        subprocess.run(["gcc", "-std=c99", *FLAGS, f"-I{ROOT / 'src_c'}", "-c", str(src), "-o", str(obj)], check=True)
        objects.append(str(obj))
    binary = OUT / "dynamics_bench"
    subprocess.run(["g++", "-std=c++17", "-w", *FLAGS, *PIN_DEFINES, f"-I{ROOT / 'src_c'}", f"-I{prefix / 'include'}",
                    "-I/usr/include/eigen3", "-o", str(binary), str(ROOT / "benchmarks" / "dynamics_bench.cpp"),
                    *objects, f"-L{prefix / 'lib'}", f"-Wl,-rpath,{prefix / 'lib'}", "-lpinocchio_default",
                    "-lboost_serialization", "-lm"], check=True)
    return binary


def main() -> int:
    models = robots()
    t0 = time.time()
    binary = build(models)
    build_s = time.time() - t0
    results = {"load_before": os.getloadavg()[0], "flags": " ".join(FLAGS), "unit": "ns per call", "robots": {}}
    for index, (name, m, urdf, locked) in enumerate(models):
        args = [str(binary), str(pinocchio_text(name, m, urdf, locked)), str(index), *map(repr, m.gravity), *(repr(j.rotor_inertia) for j in m.joints)]
        results["robots"][name] = json.loads(subprocess.run(args, check=True, capture_output=True, text=True).stdout)
    results["load_after"] = os.getloadavg()[0]
    results["build_seconds"] = round(build_s, 1)
    path = ROOT / "benchmarks" / "results.json"
    old = json.loads(path.read_text()) if path.exists() else {}
    old["dynamics"] = results
    path.write_text(json.dumps(old, indent=2) + "\n")
    print(f"load average {results['load_before']:.2f} -> {results['load_after']:.2f}; ns per call (median)")
    print("| robot | n | pin rnea | gen rnea | generic rnea | pin aba | gen aba | generic fd | pin crba | gen M "
          "| generic M | pin dRNEA |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, r in results["robots"].items():
        p, g, c = r["pinocchio"], r["generated"], r["generic"]
        print(f"| {name} | {r['n']} | {p['rnea']:.0f} | {g['rnea']:.0f} | {c['rnea']:.0f} | {p['aba']:.0f} | "
              f"{g['aba']:.0f} | {c['aba']:.0f} | {p['crba']:.0f} | {g['crba']:.0f} | {c['crba']:.0f} | "
              f"{p['rnea_derivatives']:.0f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
