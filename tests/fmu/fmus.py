"""The FMUs under test, discovered from their variable tables (new FMUs join every parametrized test)."""
import pathlib
import tomllib

ROOT = pathlib.Path(__file__).resolve().parents[2]
# Hand-written tables, plus the tables `make robots` generates from URDFs (build/robots/<Robot>/<Name>/) of
# SUITE_ROBOTS: the Panda, the largest (7 joints); the UR5's FMUs come from the same code with other data and are
# checked by tests/robot (pinocchio free fall), which keeps the valgrind runs of this suite modest.
SUITE_ROBOTS = ("Panda",)
GENERATED = sorted((ROOT / "build" / "robots").glob("*/*/variables.toml"))
TABLE_FILES = sorted((ROOT / "fmus").glob("*/variables.toml")) + [p for p in GENERATED
                                                                  if p.parent.parent.name in SUITE_ROBOTS]
TABLES = {p.parent.name: tomllib.loads(p.read_text()) for p in TABLE_FILES}
NOT_IN_SUITE = {p.parent.name for p in GENERATED if p.parent.parent.name not in SUITE_ROBOTS}
NAMES = sorted(TABLES)
ARCHIVES = [(name, fmi) for name in NAMES for fmi in (2, 3)]
ARCHIVE_IDS = [f"{name}-fmi{fmi}" for name, fmi in ARCHIVES]


def archive(name: str, fmi: int, dist: pathlib.Path | None = None) -> pathlib.Path:
    return (dist or ROOT / "fmus" / "dist") / f"fmi{fmi}" / f"{name}.fmu"


def variables(name: str, causality: str | None = None) -> list[dict]:
    return [v for v in TABLES[name]["variable"] if causality is None or v["causality"] == causality]


def joints(name: str) -> int:
    return int(TABLES[name]["fmu"]["joints"])


def scalar_names(name: str, var: dict) -> list[str]:
    return [f"{var['name']}[{i + 1}]" for i in range(joints(name))] if var.get("vector") else [var["name"]]


def float_inputs(name: str) -> list[str]:
    return [s for v in variables(name, "input") if v.get("type", "Float64") == "Float64" for s in scalar_names(name, v)]
