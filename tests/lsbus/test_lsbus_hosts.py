"""The LS-BUS FMUs under the plain C importer tests/c/host/lsbus_host.c (Tx -> Rx directly and through
CanBusSimulation, with one FMU-state round trip of the receiver): their sanitizer builds (build/asan/fmi3-lsbus,
AddressSanitizer + UBSan), valgrind on the dist binaries, and the Windows (wine) and ARM Linux (qemu) binaries of
the archives, which must print what the x86_64-linux binaries print. What they print is known without running:
every frame received (one in the initial event, then one per step; through the bus the last is still on the bus
at the end), no fault counter set, and the last count is the input of the last delivered step, 7 k - 3."""
from __future__ import annotations

import os
import pathlib
import shutil
import subprocess
import zipfile

import pytest
from fmpy import read_model_description

from tests.fmu.fmus import ROOT, lsbus_archive

HOST = ROOT / "build" / "host" / "lsbus_host"
HOST_ASAN = ROOT / "build" / "host" / "lsbus_host_asan"
CROSS = ROOT / "build" / "cross"
SUFFIX = {"x86_64-linux": ".so", "x86_64-windows": ".dll", "aarch64-linux": ".so"}
STEPS, H = 400, 0.0005
ASAN_ENV = {"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=1", "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1"}


def _unpacked(tmp: pathlib.Path, dist: pathlib.Path | None = None) -> dict:
    out = {}
    for name in ("CanEncoderTx", "CanEncoderRx", "CanBusSimulation"):
        path = lsbus_archive(name, dist)
        if not path.is_file():
            pytest.fail(f"{path} missing: run `make fmus asan-fmus`")
        folder = tmp / name
        with zipfile.ZipFile(path) as z:
            z.extractall(folder)
        md = read_model_description(str(path))
        out[name] = (folder, md.guid, {v.name: v.valueReference for v in md.modelVariables})
    return out


def arguments(u: dict, platform: str, bus: bool, path=lambda p: str(p)) -> list[str]:
    def lib(name):
        return path(u[name][0] / "binaries" / platform / f"{name}{SUFFIX[platform]}")
    tx, rx, bs = u["CanEncoderTx"], u["CanEncoderRx"], u["CanBusSimulation"]
    args = [str(STEPS), repr(H), lib("CanEncoderTx"), tx[1], str(tx[2]["count"]), str(tx[2]["period"]),
            str(tx[2]["CanBus.Rx_Data"]), lib("CanEncoderRx"), rx[1], str(rx[2]["received"]), str(rx[2]["count"]),
            str(rx[2]["CanBus.Rx_Data"])]
    if bus:
        args += [lib("CanBusSimulation"), bs[1], str(bs[2]["Node1.Rx_Data"])]
    return args


def expected(bus: bool) -> str:
    steps = STEPS - 1 if bus else STEPS             # through the bus the last frame is still in flight
    received = 1 + steps                            # + the frame of the initial event (count's start value)
    return (f"received {received} corrupted 0 lost 0 duplicated 0 reordered 0 implausible 0 foreign 0 "
            f"auth_errors 0 last {7 * (steps - 1) - 3}")


def run(command: list[str], env=None) -> subprocess.CompletedProcess:
    result = subprocess.run(command, capture_output=True, text=True, timeout=600, env={**os.environ, **(env or {})})
    assert result.returncode == 0, result.stdout + result.stderr
    return result


@pytest.mark.parametrize("bus", [False, True], ids=["direct", "bus"])
def test_native_host(tmp_path, bus):
    if not HOST.exists():
        pytest.fail(f"{HOST} missing: run `make host`")
    result = run([str(HOST), *arguments(_unpacked(tmp_path), "x86_64-linux", bus)])
    assert result.stdout.strip() == expected(bus)


@pytest.mark.parametrize("bus", [False, True], ids=["direct", "bus"])
def test_sanitizer_builds(tmp_path, bus):
    if not HOST_ASAN.exists():
        pytest.fail(f"{HOST_ASAN} missing: run `make host`")
    u = _unpacked(tmp_path, ROOT / "build" / "asan")
    result = run([str(HOST_ASAN), *arguments(u, "x86_64-linux", bus)], env=ASAN_ENV)
    assert result.stdout.strip() == expected(bus)
    assert not any(m in result.stderr for m in ("ERROR: AddressSanitizer", "ERROR: LeakSanitizer", "runtime error:"))


def test_valgrind(tmp_path):
    if shutil.which("valgrind") is None:
        pytest.fail("valgrind is not installed: run `make system-deps`")
    result = run(["valgrind", "--leak-check=full", "--errors-for-leak-kinds=definite,indirect", "--error-exitcode=3",
                  str(HOST), *arguments(_unpacked(tmp_path), "x86_64-linux", True)])
    assert result.stdout.strip() == expected(True)


def _archive_has(u: dict, platform: str) -> bool:
    return all((u[n][0] / "binaries" / platform).is_dir() for n in u)


def test_windows_binaries_under_wine(tmp_path):
    u = _unpacked(tmp_path)
    wine = shutil.which("wine") or shutil.which("wine64")
    if not _archive_has(u, "x86_64-windows") or wine is None:
        pytest.fail("no x86_64-windows binaries or no wine: run `make system-deps fmus`")
    host = CROSS / "lsbus_host.exe"
    if not host.exists():
        pytest.fail(f"{host} missing: run `make cross-hosts`")
    (ROOT / "build" / "wine").mkdir(parents=True, exist_ok=True)
    env = {"WINEPREFIX": str(ROOT / "build" / "wine"), "WINEDEBUG": "-all"}
    to_windows = lambda p: "Z:" + str(p).replace("/", "\\")
    for bus in (False, True):
        result = run([wine, str(host), *arguments(u, "x86_64-windows", bus, to_windows)], env=env)
        assert result.stdout.strip().replace("\r", "") == expected(bus)


def test_arm_binaries_under_qemu(tmp_path):
    u = _unpacked(tmp_path)
    qemu = shutil.which("qemu-aarch64")
    if not _archive_has(u, "aarch64-linux") or qemu is None:
        pytest.fail("no aarch64-linux binaries or no qemu-aarch64: run `make system-deps fmus`")
    host = CROSS / "lsbus_host-aarch64"
    if not host.exists():
        pytest.fail(f"{host} missing: run `make cross-hosts`")
    for bus in (False, True):
        result = run([qemu, "-L", "/usr/aarch64-linux-gnu", str(host), *arguments(u, "aarch64-linux", bus)])
        assert result.stdout.strip() == expected(bus)
