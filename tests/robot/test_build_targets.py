"""`orchestrator robot build` on a small URDF chain: without --platform it builds a binary for x86_64-linux and for
every platform whose cross compiler is on PATH (as `make fmus`), --host-only for x86_64-linux alone; the scenario
skeleton names its FMUs relative to its own folder, so `orchestrator run` of it works as written for any --dist
and --scenario (issues 21 item 5, 25 item 4)."""
from __future__ import annotations

import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

from orchestrator.cli import main
from tests.robot import urdfs

ROLES = ("MasterRobot", "SlavePlant", "SlaveController")
# FMI 2 binaries/ folders (FMI 2.0.4: linux64, win64, the FMI 3 tuple elsewhere) and the cross compilers, written
# out here as in the Makefile's MINGW_CC / ARM_CC, not taken from the code under test.
FMI2_FOLDERS = {"x86_64-linux": "linux64/{}.so", "x86_64-windows": "win64/{}.dll",
                "aarch64-linux": "aarch64-linux/{}.so"}
CROSS = {"x86_64-windows": "x86_64-w64-mingw32-gcc", "aarch64-linux": "aarch64-linux-gnu-gcc"}


@pytest.fixture(scope="module")
def urdf(tmp_path_factory):
    return urdfs.write(tmp_path_factory.mktemp("urdf") / "bot.urdf", urdfs.prismatic_chain())


def build(urdf, cwd: Path, dist: str, scenario: str, *extra: str, capsys, monkeypatch) -> str:
    """`robot build` run from cwd with --dist and --scenario as given there (relative paths); its stdout."""
    monkeypatch.chdir(cwd)
    argv = ["robot", "build", str(urdf), "--name", "Bot", "--joints", "j1,j2,j3", "--fmi", "2",
            "--dist", dist, "--scenario", scenario, "--tables", str(cwd / "tables"), *extra]
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == 0, err
    return out


def binaries(path: Path) -> set[str]:
    with zipfile.ZipFile(path) as archive:
        return {n for n in archive.namelist() if n.startswith("binaries/") and not n.endswith("/")}


def run_skeleton(scenario: Path, cwd: Path) -> subprocess.CompletedProcess:
    """`orchestrator run` of the skeleton as written, from an unrelated working directory."""
    return subprocess.run([sys.executable, "-m", "orchestrator", "run", str(scenario), "--stop-time", "0.01",
                           "--output", str(cwd / "results"), "--no-plots", "--no-progress"],
                          cwd=cwd, capture_output=True, text=True, timeout=300)


def test_default_build_has_every_installed_platform_and_its_skeleton_runs(urdf, tmp_path, capsys, monkeypatch):
    """Skeleton above the dist folder (dist two levels down); every archive holds the binaries of exactly the
    platforms whose compilers shutil.which finds; the output names them."""
    expected = ["x86_64-linux"] + [p for p, cc in CROSS.items() if shutil.which(cc)]
    out = build(urdf, tmp_path, "out/fmus", "bot.toml", capsys=capsys, monkeypatch=monkeypatch)
    assert f"platforms: {', '.join(expected)}" in out, out
    for p, cc in CROSS.items():
        assert (f"{p} (no {cc})" in out) == (p not in expected), out
    for role in ROLES:
        name = f"Bot{role}"
        assert binaries(tmp_path / "out" / "fmus" / "fmi2" / f"{name}.fmu") == \
            {"binaries/" + FMI2_FOLDERS[p].format(name) for p in expected}
    scenario = tmp_path / "bot.toml"
    fmus = [spec["fmu"] for spec in tomllib.loads(scenario.read_text())["instances"].values()]
    assert fmus == [f"out/fmus/fmi2/Bot{role}.fmu" for role in ROLES]
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    proc = run_skeleton(scenario, elsewhere)
    assert proc.returncode == 0, proc.stderr


def test_host_only_and_a_skeleton_deeper_than_the_dist(urdf, tmp_path, capsys, monkeypatch):
    """--host-only: the x86_64-linux binary alone. Skeleton three levels below tmp_path, dist beside them."""
    out = build(urdf, tmp_path, "dist", "a/b/c/bot.toml", "--host-only", capsys=capsys, monkeypatch=monkeypatch)
    assert "platforms: x86_64-linux\n" in out and "not built" not in out, out
    for role in ROLES:
        assert binaries(tmp_path / "dist" / "fmi2" / f"Bot{role}.fmu") == {f"binaries/linux64/Bot{role}.so"}
    scenario = tmp_path / "a" / "b" / "c" / "bot.toml"
    fmus = [spec["fmu"] for spec in tomllib.loads(scenario.read_text())["instances"].values()]
    assert fmus == [f"../../../dist/fmi2/Bot{role}.fmu" for role in ROLES]
    proc = run_skeleton(scenario, tmp_path / "a")
    assert proc.returncode == 0, proc.stderr


def test_platform_and_host_only_exclude_each_other(urdf, tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main(["robot", "build", str(urdf), "--name", "Bot", "--dist", str(tmp_path / "d"), "--host-only",
              "--platform", "x86_64-linux=gcc"])
    assert info.value.code != 0 and "--host-only" in capsys.readouterr().err
    assert not (tmp_path / "d").exists()


@pytest.mark.parametrize("dist, scenario, expected", [
    ("fmus/dist", "scenarios/x.toml", "../fmus/dist/fmi2"),      # the repository layout
    ("d", "x.toml", "d/fmi2"),
    ("a/b/d", "a/c/x.toml", "../b/d/fmi2"),
    ("d", "s/t/u/v/x.toml", "../../../../d/fmi2"),
    ("s/d", "s/x.toml", "d/fmi2"),
])
def test_fmu_folder_is_relative_to_the_scenario_folder(tmp_path, dist, scenario, expected):
    from orchestrator.robot.build import fmu_folder_text
    assert fmu_folder_text(tmp_path / dist, 2, tmp_path / scenario) == expected
    # and it names the folder: resolved from the scenario's folder it is <dist>/fmi2
    assert ((tmp_path / scenario).parent / expected).resolve() == (tmp_path / dist / "fmi2").resolve()
