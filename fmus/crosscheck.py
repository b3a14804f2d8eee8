#!/usr/bin/env python3
"""Writes the FMUs in the layout of the FMI Cross-Check repository (`make cross-check`):

    OUT/fmus/<2.0|3.0>/cs/<platform>/robosync/<version>/<Model>/
        <Model>.fmu  <Model>_ref.csv  <Model>_ref.opt  [<Model>_in.csv]  ReadMe.txt

Hand-written FMUs and the robots `make robots` generated from URDFs (build/robots). The reference results come from
our own orchestrator: each master robot and slave plant alone (default inputs),
each slave controller inside its family's loop (scenarios/<family>.toml), with the controller's inputs recorded
as <Model>_in.csv so that an importer can drive the controller alone. Every communication point is recorded
(StepSize = the FMU's default step); a controller's outputs at t are computed from its inputs at t (direct
feedthrough), as in the loop.

    python fmus/crosscheck.py --out build/cross-check [--stop-time 2]
"""
from __future__ import annotations

import argparse
import csv
import pathlib
import re
import shutil
import sys
import tempfile
import tomllib

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "fmus"))

import fmubuild  # noqa: E402

FMI_FOLDER = {2: "2.0", 3: "3.0"}
TOOL = "robosync"


def version() -> str:
    import orchestrator
    return orchestrator.__version__


def platforms_of(fmu: pathlib.Path) -> list[str]:
    """The binaries/ folders of an archive (the cross-check platform names are the FMI ones)."""
    import zipfile
    with zipfile.ZipFile(fmu) as archive:
        return sorted({n.split("/")[1] for n in archive.namelist() if n.startswith("binaries/") and n.count("/") == 2})


def _scenario_text(name: str, fmu: pathlib.Path, table, stop_time: float) -> str:
    outputs = [f'"fmu.{v.name}"' for v in table.variables if v.causality == "output" and v.type == "Float64"]
    return "\n".join([f'name = "{name}_alone"', f'description = "{name} alone (cross-check reference)"',
                      "[algorithm]", 'kind = "gauss-seidel"', f"step = {table.default_step!r}", "start_time = 0.0",
                      f"stop_time = {stop_time!r}", "[instances.fmu]", f'fmu = "{fmu.as_posix()}"', "[recording]",
                      f"variables = [{', '.join(outputs)}]", ""])


def _run(scenario_path: pathlib.Path, out: pathlib.Path, stop_time: float, fmi_folder: str | None = None):
    """Runs a scenario with the orchestrator (optionally with its FMUs taken from fmus/dist/<fmi_folder>)."""
    from orchestrator.execution import run_scenario
    from orchestrator.scenario import load_scenario
    scenario = load_scenario(scenario_path)
    scenario.write_csv = scenario.write_plots = False
    scenario.record_interval, scenario.stop_time = None, stop_time
    if fmi_folder:
        for spec in scenario.instances.values():
            spec.fmu = ROOT / "fmus" / "dist" / fmi_folder / spec.fmu.name
    result, memory, _ = run_scenario(scenario, out, [])
    if not result.completed:
        raise SystemExit(f"crosscheck: {scenario_path.name}: {result.error}")
    return scenario, memory


def _write_csv(path: pathlib.Path, memory, columns: list[tuple[str, str]]) -> None:
    """columns: (name in the file, recorded name). First column time; every row a communication point."""
    with path.open("w", newline="") as f:
        writer = csv.writer(f, quoting=csv.QUOTE_NONNUMERIC)
        writer.writerow(["time", *(c for c, _ in columns)])
        data = [memory[r] for _, r in columns]
        for i, t in enumerate(memory.time):
            writer.writerow([float(t), *(float(d[i]) for d in data)])


def _readme(name: str, table, fmi: int, alone: bool, family: str) -> str:
    how = ("alone, with its inputs at their start values" if alone else
           f"inside the {family} loop (scenarios/{family}.toml: master robot, slave plant, this controller); "
           f"its inputs at every communication point are in {name}_in.csv")
    return "\n".join([
        f"{name}: {table.description}", "",
        f"FMI {fmi}.0 Co-Simulation, exported by {TOOL} {version()} (fmus/fmubuild.py); binaries for "
        "x86_64-linux, x86_64-windows and aarch64-linux, and sources/.",
        f"Reference results ({name}_ref.csv): computed by the {TOOL} orchestrator (on fmpy), {how}. Every",
        f"communication point of the default step {table.default_step} s is listed; the outputs at t follow the",
        "inputs at t (direct feedthrough, Gauss-Seidel order). Documentation: documentation/index.html.", ""])


def table_folders() -> dict[str, pathlib.Path]:
    """Every FMU's table folder: the hand-written fmus/<Name>/ and the robots `make robots` generated
    (build/robots/<Robot>/<Name>/)."""
    tables = sorted((ROOT / "fmus").glob("*/variables.toml")) + sorted((ROOT / "build" / "robots").glob("*/*/variables.toml"))
    return {p.parent.name: p.parent for p in tables
            if "fmi3_only = true" not in p.read_text()}   # LS-BUS FMUs: no FMI 2 build, nothing to run alone


def write_layout(out: pathlib.Path, stop_time: float) -> list[pathlib.Path]:
    folders = table_folders()
    names = sorted(folders)
    written = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        for fmi in (2, 3):
            folder = f"fmi{fmi}"
            loops = {}
            for name in names:
                table = fmubuild.load_table(folders[name])
                fmu = ROOT / "fmus" / "dist" / folder / f"{name}.fmu"
                if not fmu.is_file():
                    raise SystemExit(f"crosscheck: {fmu.relative_to(ROOT)} is missing: run `make fmus`")
                family = next((name.removesuffix(r) for r in ("MasterRobot", "SlavePlant", "SlaveController")
                               if name.endswith(r)), None)
                alone = not name.endswith("SlaveController")
                outputs = [v for v in table.variables if v.causality == "output" and v.type == "Float64"]
                columns = [(e, f"fmu.{e}") for v in outputs for e in v.element_names()]
                inputs, key = [], ""
                if alone:
                    scenario_path = tmp / f"{name}-{fmi}.toml"
                    scenario_path.write_text(_scenario_text(name, fmu, table, stop_time))
                    _, memory = _run(scenario_path, tmp / f"run-{name}-{fmi}", stop_time)
                else:
                    key = re.sub(r"(?<=[0-9a-z])(?=[A-Z])", "_", family or "").lower()   # Cft4Flex -> cft4_flex
                    if not (ROOT / "scenarios" / f"{key}.toml").is_file():
                        print(f"crosscheck: {name}: no loop scenario scenarios/{key}.toml: left out")
                        continue
                    if key not in loops:
                        loops[key] = _loop(key, folder, tmp, stop_time, folders[name])
                    memory = loops[key]
                    columns = [(e, f"controller.{e}") for v in outputs for e in v.element_names()]
                    inputs = [(e, f"controller.{e}") for v in table.variables
                              if v.causality == "input" and v.type == "Float64" for e in v.element_names()]
                for platform in platforms_of(fmu):
                    target = out / "fmus" / FMI_FOLDER[fmi] / "cs" / platform / TOOL / version() / name
                    target.mkdir(parents=True, exist_ok=True)
                    shutil.copy2(fmu, target / f"{name}.fmu")
                    _write_csv(target / f"{name}_ref.csv", memory, columns)
                    if inputs:
                        _write_csv(target / f"{name}_in.csv", memory, inputs)
                    (target / f"{name}_ref.opt").write_text(
                        f"StartTime, 0.0\nStopTime, {stop_time!r}\nStepSize, {table.default_step!r}\nRelTol, 1e-06\n")
                    (target / "ReadMe.txt").write_text(_readme(name, table, fmi, alone, key if not alone else ""))
                    written.append(target)
    return written


def _loop(family: str, folder: str, tmp: pathlib.Path, stop_time: float, controller_table: pathlib.Path):
    """The family loop, recording every output and input of the controller."""
    source = ROOT / "scenarios" / f"{family}.toml"
    data = tomllib.loads(source.read_text())
    controller = fmubuild.load_table(controller_table)
    recorded = [f"controller.{v.name}" for v in controller.variables
                if v.causality in ("input", "output") and v.type == "Float64"]
    lines = source.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.strip() == "[recording]")
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("[")), len(lines))
    lines[start:end] = ["[recording]", f"variables = [{', '.join(f'{chr(34)}{r}{chr(34)}' for r in recorded)}]"]
    text = "\n".join(lines).replace('fmu = "../fmus/', f'fmu = "{(ROOT / "fmus").as_posix()}/')
    path = tmp / f"{family}-{folder}.toml"
    path.write_text(text)
    if data["algorithm"].get("step") != controller.default_step:
        raise SystemExit(f"crosscheck: {source.name} step differs from the controller's default step")
    _, memory = _run(path, tmp / f"loop-{family}-{folder}", stop_time, fmi_folder=folder)
    return memory


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=pathlib.Path, required=True)
    parser.add_argument("--stop-time", type=float, default=2.0)
    args = parser.parse_args(argv)
    written = write_layout(args.out, args.stop_time)
    print(f"cross-check layout: {len(written)} model folders under {args.out / 'fmus'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
