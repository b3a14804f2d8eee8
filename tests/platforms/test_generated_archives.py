"""The FMUs `make robots` generates from URDFs (every robot in build/robots: Panda, UR5, PandaFlex) are packaged like
the hand-written ones: FMI 2, FMI 3 and the scalar FMI 3 build, each with the x86_64-linux, x86_64-windows and
aarch64-linux binaries under the names of its FMI version, and `fmpy validate` reports no problem. (They are run
under wine and qemu in test_cross_platform.py, the suite's Panda, and their scalar build in test_fmi3_scalar.py.)"""
from __future__ import annotations

import zipfile

import pytest
from fmpy.validation import validate_fmu

from ..fmu.fmus import GENERATED, ROOT

NAMES = sorted(p.parent.name for p in GENERATED)
FOLDERS = {"fmi2": ("linux64/{}.so", "win64/{}.dll", "aarch64-linux/{}.so"),
           "fmi3": ("x86_64-linux/{}.so", "x86_64-windows/{}.dll", "aarch64-linux/{}.so"),
           "fmi3-scalar": ("x86_64-linux/{}.so", "x86_64-windows/{}.dll", "aarch64-linux/{}.so")}


def test_every_robot_is_generated():
    assert {"Panda", "UR5", "PandaFlex"} <= {p.parent.parent.name for p in GENERATED}, "run `make robots`"


@pytest.mark.parametrize("folder", sorted(FOLDERS))
@pytest.mark.parametrize("name", NAMES)
def test_generated_archive_has_every_platform_and_validates(name, folder):
    path = ROOT / "fmus" / "dist" / folder / f"{name}.fmu"
    if not path.is_file():
        pytest.fail(f"{path.relative_to(ROOT)} is missing: run `make robots`")
    with zipfile.ZipFile(path) as archive:
        names = set(archive.namelist())
    for binary in FOLDERS[folder]:
        assert f"binaries/{binary.format(name)}" in names, (folder, name, binary)
    assert any(n.startswith("sources/") and n.endswith(".c") for n in names)
    assert validate_fmu(str(path)) == []


def test_a_bad_platform_is_a_clear_error(tmp_path, capsys):
    """`robot build --platform` names the option and the known tuples; nothing is built."""
    from orchestrator.cli import main
    from tests.robot import urdfs
    urdf = urdfs.write(tmp_path / "chain.urdf", urdfs.prismatic_chain())
    code = main(["robot", "build", str(urdf), "--name", "Bad", "--dist", str(tmp_path / "dist"),
                 "--scenario", str(tmp_path / "bad.toml"), "--platform", "riscv64-linux=gcc"])
    err = capsys.readouterr().err
    assert code != 0 and "--platform 'riscv64-linux=gcc'" in err and "aarch64-linux" in err, err
    assert not (tmp_path / "dist").exists() and not (tmp_path / "bad.toml").exists()
