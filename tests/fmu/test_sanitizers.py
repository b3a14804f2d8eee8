"""Every FMU binary driven by the plain C importer tests/c/host/fmu_host.c, both FMI versions.

- build/asan/fmi{2,3}/*.fmu (AddressSanitizer + UBSan builds) under build/host/fmu_host_asan, modes run,
  cycles 50 and abuse: exit 0 and no sanitizer report;
- fmus/dist/fmi{2,3}/*.fmu under valgrind with build/host/fmu_host, cycles 100 (generated robots: 20, Cartesian masters 10) and abuse:
  no memory error, no definite or indirect leak;
- the plain host's `run` outputs equal fmpy's (FMU2Slave / FMU3Slave low-level calls) bit for bit;
- self-tests: a deliberately lost FMU state is reported by LeakSanitizer and by valgrind (so a silently
  disabled leak checker cannot pass the leak tests).

Nothing here depends on machine speed: the timeouts only stop a hung process.
Everything the host needs (library, GUID, value references, step size, values) is read from
modelDescription.xml with fmpy; the FMU list is fmus/*/variables.toml plus any archive found in the dist folders."""
from __future__ import annotations

import dataclasses
import os
import pathlib
import shutil
import struct
import subprocess
import zipfile

import pytest
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from tests.fmu import fmus

ROOT = fmus.ROOT
DIST = ROOT / "fmus" / "dist"
ASAN_DIST = ROOT / "build" / "asan"
HOST = ROOT / "build" / "host" / "fmu_host"
HOST_ASAN = ROOT / "build" / "host" / "fmu_host_asan"
BUILD_HINT = "run `make asan-fmus host`"

RUN_STEPS = 200          # steps of `run` (and of the fmpy comparison)
CYCLE_STEPS = 10         # steps per cycle of `cycles`
ASAN_CYCLES = 50
# Every cycle runs the same code (instantiate, initialize, steps, FMU state get/set/serialize, free): valgrind
# reports an error or a leak at its first cycle, and fmu_host checks allocateMemory == freeMemory at the end, so
# 100 cycles prove what 1000 did (the Cft4Flex master: 37 s under valgrind at 1000 cycles, 4 s at 100).
VALGRIND_CYCLES = 100
GENERATED_VALGRIND_CYCLES = 20    # URDF robots (fmus.VALGRIND_ROBOTS): same code every cycle, 6-10x the cost per step
CARTESIAN_VALGRIND_CYCLES = 10    # a Cartesian master's initialization: 501 IK solves (100 cycles: 52 s)
# The hand-written Cft4 master checks its Cartesian trajectory by 501 IK solves at each initialization too
# (Cft4MasterRobot/binding.c check_trajectory: 100 cycles took 12 s under valgrind, its steps a small part of it).
IK_CHECKED_MASTERS = {"Cft4MasterRobot"}
TIMEOUT = 900            # seconds: only there to stop a hung process, never a speed requirement

SANITIZER_MARKERS = ("ERROR: AddressSanitizer", "ERROR: LeakSanitizer", "runtime error:")
ASAN_ENV = {"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=1",
            "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1"}
VALGRIND = ["valgrind", "--leak-check=full", "--errors-for-leak-kinds=definite,indirect", "--error-exitcode=3"]


def archives(dist: pathlib.Path, left_out: set[str] = fmus.NOT_IN_SUITE,
             expected: list[tuple[str, int]] = ()) -> list[tuple[str, int]]:
    """Every FMU expected from fmus/*/variables.toml (and `expected`), plus any other archive present in dist."""
    found = {(p.stem, int(p.parent.name[3:])) for p in dist.glob("fmi[23]/*.fmu") if p.stem not in left_out}
    return sorted(set(fmus.ARCHIVES) | set(expected) | found)


ASAN_ARCHIVES = archives(ASAN_DIST, fmus.NOT_IN_ASAN, fmus.ASAN_EXTRA_ARCHIVES)
DIST_ARCHIVES = archives(DIST)
VALGRIND_ARCHIVES = archives(DIST, fmus.NOT_IN_VALGRIND, fmus.VALGRIND_EXTRA_ARCHIVES)


def valgrind_cycles(name: str) -> int:
    if name in fmus.CARTESIAN_MASTERS or name in IK_CHECKED_MASTERS:
        return CARTESIAN_VALGRIND_CYCLES
    return GENERATED_VALGRIND_CYCLES if name in fmus.GENERATED_NAMES else VALGRIND_CYCLES


def ids(items):
    return [f"{name}-fmi{fmi}" for name, fmi in items]


def need(path: pathlib.Path) -> pathlib.Path:
    if not path.exists():
        pytest.fail(f"{path.relative_to(ROOT)} is missing: {BUILD_HINT}")
    return path


# ------------------------------------------------------------------------------------- the FMU's interface

FLOAT64 = ("Real", "Float64")


@dataclasses.dataclass
class Interface:
    """What fmu_host needs, read from modelDescription.xml."""
    fmi: int
    unzipdir: pathlib.Path
    library: pathlib.Path
    guid: str
    model_identifier: str
    h: float
    inputs: list[tuple[int, list[float]]]          # Float64 inputs: vr, one value per element
    outputs: list[tuple[int, int]]                 # Float64 outputs: vr, number of values
    bad_param: tuple[int, int, float] | None       # a bounded Float64 parameter: vr, n, a value out of range
    fixed_param: tuple[int, list[float]] | None    # a fixed Float64 parameter: vr, its (valid) start values
    unknown_vr: int

    def options(self, steps: int) -> list[str]:
        args = ["-s", repr(self.h), "-n", str(steps)]
        for vr, values in self.inputs:
            args += ["-i", f"{vr}=" + ",".join(repr(x) for x in values)]
        for vr, n in self.outputs:
            args += ["-o", f"{vr}:{n}"]
        if self.bad_param:
            vr, n, value = self.bad_param
            args += ["-p", f"{vr}:{n}={value!r}"]
        if self.fixed_param:
            vr, values = self.fixed_param
            args += ["-f", f"{vr}=" + ",".join(repr(x) for x in values)]
        args += ["-u", str(self.unknown_vr)]
        return args

    def command(self, host: pathlib.Path, mode: list[str], steps: int, extra: list[str] = ()) -> list[str]:
        return [str(host), *extra, *self.options(steps), str(self.library), str(self.fmi), self.guid, *mode]


def count(v, fmi: int) -> int:
    if fmi == 2 or not v.dimensions:
        return 1
    n = 1
    for d in v.dimensions:
        if d.start is None:
            pytest.fail(f"{v.name}: array dimension given by a structural parameter, not supported by this test")
        n *= int(d.start)
    return n


def start_values(v, n: int) -> list[float]:
    words = str(v.start).split() if v.start is not None else ["0.0"]
    values = [float(w) for w in words]
    return values * n if len(values) == 1 else values


def interface(archive: pathlib.Path, unzip_root: pathlib.Path) -> Interface:
    md = read_model_description(str(archive))
    fmi = 3 if md.fmiVersion.startswith("3") else 2
    unzipdir = unzip_root / f"{archive.stem}-fmi{fmi}"
    if not unzipdir.exists():   # once per archive and module: never overwrite a library that may be loaded
        with zipfile.ZipFile(archive) as z:
            z.extractall(unzipdir)
    ident = md.coSimulation.modelIdentifier
    library = unzipdir / "binaries" / ("linux64" if fmi == 2 else "x86_64-linux") / f"{ident}.so"
    assert library.exists(), f"{archive}: no {library.relative_to(unzipdir)}"
    h = float(md.defaultExperiment.stepSize) if md.defaultExperiment and md.defaultExperiment.stepSize else 1e-3
    inputs, outputs, bad, fixed = [], [], None, None
    position = 0
    for v in md.modelVariables:
        if v.type not in FLOAT64:
            continue
        n = count(v, fmi)
        if v.causality == "input":
            values = []
            for x in start_values(v, n):   # a little off the start value, inside the declared range
                position += 1
                x += 1e-3 * position
                if v.min is not None:
                    x = max(x, float(v.min))
                if v.max is not None:
                    x = min(x, float(v.max))
                values.append(x)
            inputs.append((v.valueReference, values))
        elif v.causality == "output":
            outputs.append((v.valueReference, n))
        elif v.causality == "parameter":
            if bad is None and v.min is not None:
                bad = (v.valueReference, n, float(v.min) - 1.0 - abs(float(v.min)))
            elif bad is None and v.max is not None:
                bad = (v.valueReference, n, float(v.max) + 1.0 + abs(float(v.max)))
            if fixed is None and v.variability == "fixed" and v.start is not None:
                fixed = (v.valueReference, start_values(v, n))
    unknown = 1 + max(v.valueReference for v in md.modelVariables) + max(count(v, fmi) for v in md.modelVariables)
    assert outputs, f"{archive}: no Float64 output to check"
    return Interface(fmi, unzipdir, library, md.guid, ident, h, inputs, outputs, bad, fixed, unknown)


@pytest.fixture(scope="module")
def unzip_root(tmp_path_factory) -> pathlib.Path:
    return tmp_path_factory.mktemp("fmu_host")


def asan_interface(name: str, fmi: int, root: pathlib.Path) -> Interface:
    need(HOST_ASAN)
    return interface(need(fmus.archive(name, fmi, ASAN_DIST)), root / "asan")


def dist_interface(name: str, fmi: int, root: pathlib.Path) -> Interface:
    need(HOST)
    return interface(need(fmus.archive(name, fmi, DIST)), root / "dist")


# ------------------------------------------------------------------------------------------ running

def run(command: list[str], env: dict | None = None) -> subprocess.CompletedProcess:
    full_env = dict(os.environ)
    full_env.update(env or {})
    return subprocess.run(command, cwd=ROOT, env=full_env, capture_output=True, text=True, timeout=TIMEOUT)


def describe(result: subprocess.CompletedProcess) -> str:
    return (f"exit {result.returncode}\n$ {' '.join(result.args)}\n--- stdout (end) ---\n{result.stdout[-3000:]}"
            f"\n--- stderr (end) ---\n{result.stderr[-6000:]}")


def assert_clean_sanitizer_run(result: subprocess.CompletedProcess):
    reports = [m for m in SANITIZER_MARKERS if m in result.stderr]
    assert not reports, f"sanitizer report {reports}: {describe(result)}"
    assert result.returncode == 0, describe(result)


def outputs_of(stdout: str) -> list[float]:
    return [float(line.split()[3]) for line in stdout.splitlines() if line.startswith("out ")]


def bits(values: list[float]) -> list[str]:
    return [struct.pack("<d", x).hex() for x in values]


def valgrind() -> str:
    path = shutil.which("valgrind")
    if not path:
        pytest.fail("valgrind is not installed: run `make system-deps` (Debian package valgrind)")
    return path


# -------------------------------------------------------------------------------- AddressSanitizer + UBSan

@pytest.mark.parametrize("name,fmi", ASAN_ARCHIVES, ids=ids(ASAN_ARCHIVES))
def test_asan_run(name, fmi, unzip_root):
    f = asan_interface(name, fmi, unzip_root)
    result = run(f.command(HOST_ASAN, ["run"], RUN_STEPS), ASAN_ENV)
    assert_clean_sanitizer_run(result)
    assert len(outputs_of(result.stdout)) == sum(n for _, n in f.outputs), describe(result)


@pytest.mark.parametrize("name,fmi", ASAN_ARCHIVES, ids=ids(ASAN_ARCHIVES))
def test_asan_cycles(name, fmi, unzip_root):
    f = asan_interface(name, fmi, unzip_root)
    result = run(f.command(HOST_ASAN, ["cycles", str(ASAN_CYCLES)], CYCLE_STEPS), ASAN_ENV)
    assert_clean_sanitizer_run(result)
    assert f"cycles {ASAN_CYCLES} ok" in result.stdout, describe(result)


@pytest.mark.parametrize("name,fmi", ASAN_ARCHIVES, ids=ids(ASAN_ARCHIVES))
def test_asan_abuse(name, fmi, unzip_root):
    f = asan_interface(name, fmi, unzip_root)
    result = run(f.command(HOST_ASAN, ["abuse"], CYCLE_STEPS), ASAN_ENV)
    failed = [line for line in result.stdout.splitlines() if line.startswith("FAIL")]
    assert not failed, "\n".join(failed) + "\n" + describe(result)
    assert_clean_sanitizer_run(result)
    assert ", 0 failed" in result.stdout, describe(result)


@pytest.mark.parametrize("fmi", [2, 3])
def test_leak_sanitizer_sees_a_deliberately_lost_fmu_state(fmi, unzip_root):
    f = asan_interface(fmus.NAMES[0], fmi, unzip_root)
    result = run(f.command(HOST_ASAN, ["cycles", "3"], CYCLE_STEPS, ["-L"]), ASAN_ENV)
    assert result.returncode != 0 and "ERROR: LeakSanitizer" in result.stderr, \
        "LeakSanitizer did not report the lost state (is it disabled here?): " + describe(result)


# ---------------------------------------------------------------------------------------------- valgrind

@pytest.mark.parametrize("name,fmi", VALGRIND_ARCHIVES, ids=ids(VALGRIND_ARCHIVES))
def test_valgrind_cycles(name, fmi, unzip_root):
    tool = valgrind()
    f = dist_interface(name, fmi, unzip_root)
    cycles = valgrind_cycles(name)
    result = run([tool, *VALGRIND[1:], *f.command(HOST, ["cycles", str(cycles)], CYCLE_STEPS, ["-k"])])
    assert result.returncode == 0, describe(result)
    assert f"cycles {cycles} ok" in result.stdout, describe(result)


@pytest.mark.parametrize("name,fmi", VALGRIND_ARCHIVES, ids=ids(VALGRIND_ARCHIVES))
def test_valgrind_abuse(name, fmi, unzip_root):
    tool = valgrind()
    f = dist_interface(name, fmi, unzip_root)
    result = run([tool, *VALGRIND[1:], *f.command(HOST, ["abuse"], CYCLE_STEPS, ["-k"])])
    assert result.returncode == 0, describe(result)
    assert ", 0 failed" in result.stdout, describe(result)


def test_valgrind_sees_a_deliberately_lost_fmu_state(unzip_root):
    tool = valgrind()
    f = dist_interface(fmus.NAMES[0], 3, unzip_root)
    result = run([tool, *VALGRIND[1:], *f.command(HOST, ["cycles", "3"], CYCLE_STEPS, ["-k", "-L"])])
    assert result.returncode == 3 and "definitely lost" in result.stderr, describe(result)


# ------------------------------------------------------------------------------ plain host == fmpy, bit for bit

def fmpy_outputs(f: Interface, steps: int) -> list[float]:
    """The same calls as fmu_host's `run`, through fmpy's low-level classes."""
    cls = FMU3Slave if f.fmi == 3 else FMU2Slave
    slave = cls(guid=f.guid, unzipDirectory=str(f.unzipdir), modelIdentifier=f.model_identifier,
                instanceName="fmpy")
    slave.instantiate()
    try:
        if f.fmi == 2:
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
        else:
            slave.enterInitializationMode(startTime=0.0)
        for vr, values in f.inputs:
            (slave.setReal if f.fmi == 2 else slave.setFloat64)([vr], values)
        slave.exitInitializationMode()
        for k in range(steps):
            slave.doStep(currentCommunicationPoint=0.0 + k * f.h, communicationStepSize=f.h)
        out = []
        for vr, n in f.outputs:
            out += list(slave.getReal([vr]) if f.fmi == 2 else slave.getFloat64([vr], n))
        slave.terminate()
    finally:
        slave.freeInstance()
        slave.freeLibrary()
    return out


@pytest.mark.parametrize("name,fmi", DIST_ARCHIVES, ids=ids(DIST_ARCHIVES))
def test_plain_host_run_equals_fmpy_bit_for_bit(name, fmi, unzip_root):
    f = dist_interface(name, fmi, unzip_root / "compare")
    result = run(f.command(HOST, ["run"], RUN_STEPS))
    assert result.returncode == 0, describe(result)
    host = outputs_of(result.stdout)
    reference = fmpy_outputs(f, RUN_STEPS)
    assert len(host) == len(reference) == sum(n for _, n in f.outputs)
    assert bits(host) == bits(reference), list(zip(host, reference))
