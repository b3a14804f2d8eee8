"""Build hooks (everything else is in pyproject.toml): stage the built artefacts into the package.

The wheel and the sdist carry, below `orchestrator/_data/`, the repository's layout of what `make fmus native`
built and the shipped scenarios: `fmus/dist/fmi{2,3}/*.fmu` (every platform binary inside them),
`scenarios/*.toml` and `build/native/libstepper.so`. Nothing staged is ever written into the source tree:
the wheel gets it in its build directory, the sdist in its release tree (from which the wheel is then built).
The wheel is tagged for this platform, because of the native stepping library.
"""
from __future__ import annotations

import shutil
from pathlib import Path

from setuptools import Distribution, setup
from setuptools.command.bdist_wheel import bdist_wheel
from setuptools.command.build_py import build_py
from setuptools.command.sdist import sdist

ROOT = Path(__file__).resolve().parent
STAGED = Path("orchestrator") / "_data"
ARTEFACTS = (("fmus/dist", "fmi*/*.fmu"), ("scenarios", "*.toml"), ("build/native", "libstepper.so"))


def _artefacts(root: Path) -> list[Path]:
    """Relative paths of the artefacts below `root`; a clear error naming what is missing."""
    found, missing = [], []
    for directory, pattern in ARTEFACTS:
        files = sorted((root / directory).glob(pattern))
        if not files:
            missing.append(f"{directory}/{pattern}")
        found += [f.relative_to(root) for f in files]
    if missing:
        raise SystemExit(f"setup.py: nothing built at {', '.join(missing)}: run `make dist` "
                         f"(or `make fmus native` first)")
    return found


def _stage(root: Path, target: Path) -> None:
    files = _artefacts(root)
    shutil.rmtree(target, ignore_errors=True)       # nothing left over from an earlier build
    for relative in files:
        destination = target / relative
        destination.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(root / relative, destination)


class StagingBuildPy(build_py):
    """Copies the artefacts into the wheel's build directory (not in an editable install)."""

    def run(self) -> None:
        super().run()
        if self.editable_mode:
            return
        if (ROOT / STAGED).is_dir():          # building from an sdist: package data already staged
            return
        _stage(ROOT, Path(self.build_lib) / STAGED)


class StagingSdist(sdist):
    """Copies the artefacts into the sdist's release tree."""

    def make_release_tree(self, base_dir, files) -> None:
        super().make_release_tree(base_dir, files)
        if not (ROOT / STAGED).is_dir():
            _stage(ROOT, Path(base_dir) / STAGED)


class PlatformDistribution(Distribution):
    """Installed as platform-specific (platlib): it ships a native library loaded with ctypes."""

    def has_ext_modules(self) -> bool:
        return True


class PlatformWheel(bdist_wheel):
    """py3-none-<platform>: any Python 3 (no extension module), this platform (the native library)."""

    def get_tag(self) -> tuple[str, str, str]:
        return "py3", "none", super().get_tag()[2]


setup(distclass=PlatformDistribution,
      cmdclass={"build_py": StagingBuildPy, "sdist": StagingSdist, "bdist_wheel": PlatformWheel})
