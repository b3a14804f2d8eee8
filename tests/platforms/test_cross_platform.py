"""Every platform of the archives tested, not only built: the plain C importers (tests/c/host/fmu_host.c,
benchmarks/c_loop.c) cross-compiled for Windows (run under wine) and for ARM Linux (under qemu-aarch64 with the
aarch64 sysroot) load and step the archives' win64 / aarch64-linux binaries, and must give the outputs of the
x86_64-linux binary driven by the same program built natively:
  - every FMU alone (FMI 2 and FMI 3), hand-written and generated (the Panda of `make robots`), inputs held at
    fixed values, 2000 steps of 0.5 ms (the Flex2 / Cft4Flex controllers: 200);
  - the flex1 loop (FMI 2: master, slave plant, slave controller wired by c_loop) over 2 s.
All binaries are built with -ffp-contract=off (the same IEEE operations on every platform); what remains is the C
library's sin/cos/exp. Tolerance: 1e-10 relative to max(1, |value|). Measured: aarch64 bit-identical (glibc on
both); Windows (mingw-w64's libm): the flex1 loop bit-identical, the rigid and 1-joint FMUs alone within one ulp,
the Cft4Flex master alone 9.1e-12 (libm differences through its feedback linearization over 2000 steps), the
generated PandaSlavePlant 3.2e-11 (sin/cos of seven joints' kinematics).

The Windows runs are batched into one wine invocation (wine starts in seconds); WINEPREFIX is build/wine."""
from __future__ import annotations

import os
import pathlib
import shutil
import subprocess
import sys

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description

from ..fmu.fmus import NAMES, ROOT, archive, nonlinear_flex_controller, open_loop_inputs

# Hand-written and generated (the suite's robot, Panda: tests/fmu/fmus.py SUITE_ROBOTS) archives.
ARCHIVES = [(name, fmi) for name in NAMES for fmi in (2, 3)]
# Every FMU runs alone with held inputs. The flexible-joint controllers of n > 1 chains (Flex2, Cft4Flex) run away
# open loop (no plant; tests/fmu/fmus.py) within about a second: they run 200 steps (0.1 s) with the
# measurements 1e-4 apart at their observers' start.
ALONE = list(ARCHIVES)
FLEX_STEPS = 200

HOST = ROOT / "build" / "host" / "fmu_host"
LOOP = ROOT / "build" / "bench" / "c_loop"
CROSS = ROOT / "build" / "cross"
SYSROOT = "/usr/aarch64-linux-gnu"
TOLERANCE = 1e-10
H, STEPS = 5e-4, 2000
BINARY = {("x86_64-linux", 2): ("linux64", ".so"), ("x86_64-linux", 3): ("x86_64-linux", ".so"),
          ("x86_64-windows", 2): ("win64", ".dll"), ("x86_64-windows", 3): ("x86_64-windows", ".dll"),
          ("aarch64-linux", 2): ("aarch64-linux", ".so"), ("aarch64-linux", 3): ("aarch64-linux", ".so")}


def _require(path: pathlib.Path, how: str) -> None:
    if not path.exists():
        pytest.fail(f"{path} is missing: {how}")


def _wine() -> str:
    wine = shutil.which("wine") or shutil.which("wine64")
    if wine is None:
        pytest.fail("wine is not installed: run `make system-deps` (Debian package wine64)")
    return wine


def windows_path(path: pathlib.Path) -> str:
    return "Z:" + str(path).replace("/", "\\")


def library(unzipped: pathlib.Path, platform: str, fmi: int, model: str) -> pathlib.Path:
    folder, suffix = BINARY[(platform, fmi)]
    return unzipped / "binaries" / folder / f"{model}{suffix}"


def host_arguments(md, fmi: int, name: str | None = None) -> list[str]:
    """fmu_host options: every Float64 input held at start + 0.05 (plants: a torque, controllers: positions away
    from their observers' start; the nonlinear flexible controllers: open_loop_inputs), every Float64 output read."""
    flexible = name is not None and nonlinear_flex_controller(name)
    held = open_loop_inputs(name) if flexible else {}
    args = ["-s", repr(H), "-n", str(FLEX_STEPS if flexible else STEPS)]
    variables = md.modelVariables
    for v in variables:
        if v.type not in ("Real", "Float64") or v.causality not in ("input", "output"):
            continue
        n = int(np.prod([int(d.start) for d in v.dimensions])) if fmi == 3 and v.dimensions else 1
        if v.causality == "input":
            start = [float(x) for x in str(v.start).split()] if v.start is not None else [0.0] * n
            values = [x + 0.05 for x in start]
            if flexible:
                base = v.name.split("[")[0]
                keys = [v.name] if fmi == 2 else [f"{base}[{k + 1}]" for k in range(n)]
                values = [held.get(key, x) for key, x in zip(keys, values)]
            args += ["-i", f"{v.valueReference}=" + ",".join(repr(x) for x in values)]
        else:
            args += ["-o", f"{v.valueReference}:{n}"]
    return args


def parse_outputs(text: str) -> dict[tuple[int, int], float]:
    out = {}
    for line in text.splitlines():
        words = line.split()
        if len(words) == 4 and words[0] == "out":
            out[(int(words[1]), int(words[2]))] = float(words[3])
    return out


def assert_same(reference: dict, other: dict, what: str) -> float:
    assert other.keys() == reference.keys() and reference, what
    worst = max(abs(other[k] - reference[k]) / max(1.0, abs(reference[k])) for k in reference)
    assert worst <= TOLERANCE, f"{what}: worst relative difference {worst:g}"
    return worst


@pytest.fixture(scope="module")
def unpacked(tmp_path_factory):
    root = tmp_path_factory.mktemp("platforms")
    out = {}
    for name, fmi in ARCHIVES:
        path = archive(name, fmi)
        _require(path, "run `make fmus`")
        md = read_model_description(str(path))
        out[(name, fmi)] = (pathlib.Path(fmpy.extract(str(path), unzipdir=str(root / f"{name}-{fmi}"))), md)
    return root, out


def _native(unzipped, md, name, fmi):
    _require(HOST, "run `make host`")
    done = subprocess.run([str(HOST), *host_arguments(md, fmi, name), str(library(unzipped, "x86_64-linux", fmi, name)),
                           str(fmi), md.guid, "run"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return parse_outputs(done.stdout)


def test_every_archive_carries_the_three_platforms(unpacked):
    _, archives = unpacked
    for (name, fmi), (unzipped, _) in archives.items():
        for platform in ("x86_64-linux", "x86_64-windows", "aarch64-linux"):
            assert library(unzipped, platform, fmi, name).is_file(), (name, fmi, platform)


def test_arm_binaries_under_qemu_give_the_x86_64_outputs(unpacked):
    _, archives = unpacked
    arm_host = CROSS / "fmu_host-aarch64"
    _require(arm_host, "run `make cross-hosts`")
    if shutil.which("qemu-aarch64") is None:
        pytest.fail("qemu-aarch64 is not installed: run `make system-deps` (Debian package qemu-user)")
    worst = 0.0
    for (name, fmi), (unzipped, md) in archives.items():
        if (name, fmi) not in ALONE:
            continue
        done = subprocess.run(["qemu-aarch64", "-L", SYSROOT, str(arm_host), *host_arguments(md, fmi, name),
                               str(library(unzipped, "aarch64-linux", fmi, name)), str(fmi), md.guid, "run"],
                              capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, f"{name} FMI {fmi}: {done.stderr}"
        worst = max(worst, assert_same(_native(unzipped, md, name, fmi), parse_outputs(done.stdout),
                                       f"{name} FMI {fmi} aarch64"))
    print(f"aarch64: worst relative difference {worst:g}")


def _loop_plan(directory: pathlib.Path) -> str:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import engines
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    return engines.c_loop_plan(2.0, directory).read_text()


def _loop_for(plan: str, platform: str) -> str:
    """The plan with each fmu line pointing at that platform's binary (Windows: a Z: path)."""
    lines = []
    for line in plan.splitlines():
        words = line.split(" ")
        if words[0] == "fmu":
            so = pathlib.Path(words[1])
            folder, suffix = BINARY[(platform, 2)]
            target = so.parent.parent / folder / (so.stem + suffix)
            words[1] = windows_path(target) if platform.endswith("windows") else str(target)
        lines.append(" ".join(words))
    return "\n".join(lines) + "\n"


def test_arm_flex1_loop_under_qemu_gives_the_x86_64_trajectory(tmp_path):
    arm_loop = CROSS / "c_loop-aarch64"
    _require(arm_loop, "run `make cross-hosts`")
    _require(LOOP, "run `make c-loop`")
    plan = _loop_plan(tmp_path)
    (tmp_path / "x86.txt").write_text(plan)
    (tmp_path / "arm.txt").write_text(_loop_for(plan, "aarch64-linux"))
    done = subprocess.run([str(LOOP), str(tmp_path / "x86.txt"), str(tmp_path / "x86.bin")], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    done = subprocess.run(["qemu-aarch64", "-L", SYSROOT, str(arm_loop), str(tmp_path / "arm.txt"),
                           str(tmp_path / "arm.bin")], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    x86, arm = np.fromfile(tmp_path / "x86.bin"), np.fromfile(tmp_path / "arm.bin")
    assert len(x86) == len(arm) > 1000
    assert np.max(np.abs(arm - x86) / np.maximum(1.0, np.abs(x86))) <= TOLERANCE


def test_windows_binaries_under_wine_give_the_x86_64_outputs(unpacked, tmp_path):
    """One wine invocation runs a batch file: every FMU alone (FMI 2 and 3) and the flex1 loop."""
    wine = _wine()
    host_exe, loop_exe = CROSS / "fmu_host.exe", CROSS / "c_loop.exe"
    _require(host_exe, "run `make cross-hosts`")
    _require(loop_exe, "run `make cross-hosts`")
    _require(LOOP, "run `make c-loop`")
    _, archives = unpacked
    batch = ["@echo off"]
    outputs = {}
    for i, ((name, fmi), (unzipped, md)) in enumerate(archives.items()):
        if (name, fmi) not in ALONE:
            continue
        out = tmp_path / f"fmu{i}.txt"
        outputs[(name, fmi)] = out
        args = " ".join(host_arguments(md, fmi, name))
        batch.append(f'"{windows_path(host_exe)}" {args} "{windows_path(library(unzipped, "x86_64-windows", fmi, name))}" '
                     f'{fmi} {md.guid} run > "{windows_path(out)}"')
    plan = _loop_plan(tmp_path)
    (tmp_path / "x86.txt").write_text(plan)
    (tmp_path / "win.txt").write_text(_loop_for(plan, "x86_64-windows"))
    batch.append(f'"{windows_path(loop_exe)}" "{windows_path(tmp_path / "win.txt")}" '
                 f'"{windows_path(tmp_path / "win.bin")}" > "{windows_path(tmp_path / "loop.txt")}"')
    (tmp_path / "run.bat").write_text("\r\n".join(batch) + "\r\n")
    prefix = ROOT / "build" / "wine"
    prefix.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "WINEPREFIX": str(prefix), "WINEDEBUG": "-all"}
    done = subprocess.run([wine, "cmd", "/c", windows_path(tmp_path / "run.bat")], capture_output=True, text=True,
                          timeout=600, env=env)
    worst, worst_name = 0.0, ""
    for (name, fmi), out in outputs.items():
        unzipped, md = archives[(name, fmi)]
        assert out.is_file(), f"{name} FMI {fmi}: no output ({done.stderr[-2000:]})"
        difference = assert_same(_native(unzipped, md, name, fmi), parse_outputs(out.read_text()),
                                 f"{name} FMI {fmi} x86_64-windows")
        if difference > worst:
            worst, worst_name = difference, f"{name} FMI {fmi}"
    ok = subprocess.run([str(LOOP), str(tmp_path / "x86.txt"), str(tmp_path / "x86.bin")], capture_output=True,
                        text=True, timeout=120)
    assert ok.returncode == 0, ok.stderr
    assert (tmp_path / "win.bin").is_file(), f"flex1 loop under wine: {done.stderr[-2000:]}"
    x86, win = np.fromfile(tmp_path / "x86.bin"), np.fromfile(tmp_path / "win.bin")
    assert len(x86) == len(win) > 1000
    loop_worst = float(np.max(np.abs(win - x86) / np.maximum(1.0, np.abs(x86))))
    assert loop_worst <= TOLERANCE, loop_worst
    print(f"x86_64-windows: worst relative difference {worst:g} alone ({worst_name}), {loop_worst:g} flex1 loop")
