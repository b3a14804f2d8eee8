"""Where the built FMUs, the shipped scenarios and the native stepping library are.

Two layouts, one set of relative paths:

- the repository (a clone, `make fmus native`): `fmus/dist/fmi{2,3}/*.fmu`, `scenarios/*.toml` and
  `build/native/libstepper.so` below the repository root;
- an installed wheel (`pip install robosync-*.whl`): the same paths below the package's `_data/`
  directory, staged there when the wheel is built (`setup.py`).

Because the relative layout is the same, the FMU paths inside the scenarios (`../fmus/dist/fmi2/...`)
resolve to the installed FMUs without rewriting. The installed data wins when it is present.
"""
from __future__ import annotations

import shutil
from pathlib import Path

from .errors import OrchestratorError

__all__ = ["ResourceError", "data_root", "is_installed", "scenarios_dir", "fmus_dir", "native_library_path",
           "scenario_names", "fmu_files", "find_scenario", "find_fmu", "copy_fmus"]

_PACKAGE_DATA = Path(__file__).resolve().parent / "_data"
_REPOSITORY = Path(__file__).resolve().parents[1]
SCENARIO_SUFFIXES = (".toml", ".ssp")


class ResourceError(OrchestratorError):
    """A shipped scenario or FMU asked for by name does not exist, or cannot be copied."""

    exit_code = 2


def is_installed() -> bool:
    """True when running from an installed wheel (the package carries its own data)."""
    return (_PACKAGE_DATA / "scenarios").is_dir()


def data_root() -> Path:
    """The directory below which `scenarios/`, `fmus/dist/` and `build/native/` are found."""
    return _PACKAGE_DATA if is_installed() else _REPOSITORY


def scenarios_dir() -> Path:
    """The shipped scenarios (`scenarios/`)."""
    return data_root() / "scenarios"


def fmus_dir() -> Path:
    """The built FMUs: `fmi2/<Name>.fmu` and `fmi3/<Name>.fmu` below this directory."""
    return data_root() / "fmus" / "dist"


def native_library_path() -> Path:
    """The native stepping library (`make native`); it may not exist."""
    return data_root() / "build" / "native" / "libstepper.so"


def scenario_names() -> list[str]:
    """Names of the shipped scenarios (file names without `.toml`), sorted."""
    directory = scenarios_dir()
    return sorted(p.stem for p in directory.glob("*.toml")) if directory.is_dir() else []


def fmu_files() -> list[Path]:
    """Every built FMU (`fmi2/...`, `fmi3/...`), sorted by relative path."""
    directory = fmus_dir()
    return sorted(directory.glob("fmi*/*.fmu")) if directory.is_dir() else []


def find_scenario(argument: str | Path) -> Path:
    """A scenario given on the command line: an existing file, else a shipped scenario's name.

    `flex1` and `flex1.toml` name `scenarios/flex1.toml`. Anything else that does not exist is returned
    unchanged, so the loader reports the missing file as before.
    """
    path = Path(argument)
    if path.exists() or path.parent != Path("."):
        return path
    for candidate in (scenarios_dir() / path.name, scenarios_dir() / f"{path.name}.toml"):
        if candidate.suffix in SCENARIO_SUFFIXES and candidate.is_file():
            return candidate
    return path


def find_fmu(argument: str | Path) -> Path:
    """An FMU given on the command line: an existing file, else a built FMU's name.

    `Flex1SlaveController` names the FMI 2 build, `fmi3/Flex1SlaveController` the FMI 3 one.
    """
    path = Path(argument)
    if path.exists():
        return path
    name = path.name if path.suffix == ".fmu" else f"{path.name}.fmu"
    version = path.parent.name if path.parent != Path(".") else "fmi2"
    candidate = fmus_dir() / version / name
    if len(path.parts) <= 2 and candidate.is_file():
        return candidate
    return path


def copy_fmus(destination: str | Path,
              versions: tuple[str, ...] = ("fmi2", "fmi3", "fmi3-scalar", "fmi3-lsbus")) -> list[Path]:
    """Copy the built FMUs into `destination/fmi2/`, `destination/fmi3/`; returns the copies."""
    files = [f for f in fmu_files() if f.parent.name in versions]
    if not files:
        raise ResourceError(f"no built FMUs in {fmus_dir()} (in a clone: `make fmus`)")
    destination = Path(destination)
    copies = []
    try:
        for source in files:
            target = destination / source.parent.name / source.name
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(source, target)
            copies.append(target)
    except OSError as e:
        raise ResourceError(f"{destination}: cannot copy the FMUs there ({e.strerror or e})") from None
    return copies
