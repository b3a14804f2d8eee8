"""Each Flex1 FMU alone against independent solutions written here from equations.md (not calling our C)."""
import pathlib
import shutil
import tempfile
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from tests.fmu import fmus
from tests.fmu.loop import Fmu

H = 5e-4
G0 = 9.81


def plant_rhs(p, tau):
    """(1)-(3), 1-DOF of §8: M q'' + K (q - th) + 1/2 m g0 l sin q = 0, J th'' + K (th - q) + B th' = tau."""
    def f(t, x):
        q, qd, th, thd = x
        return [qd, -(K := p["K"]) * (q - th) / p["M"] - 0.5 * p["m"] * G0 * p["l"] * np.sin(q) / p["M"],
                thd, (tau(t) - K * (th - q) - p["B"] * thd) / p["J"]]
    return f


def run_alone(name, fmi, params, inputs, stop, record):
    """Steps one FMU with constant inputs; returns {output: array over the record times}."""
    with tempfile.TemporaryDirectory() as tmp:
        f = Fmu(fmus.archive(name, fmi), "alone", pathlib.Path(tmp))
        for key, value in {**params, **inputs}.items():
            f.set(key, value)
        f.enter_init()
        f.slave.exitInitializationMode()
        n = int(round(stop / H))
        every = int(round(record / H))
        out = {k: [] for k in ("q[1]", "qd[1]", "theta[1]", "thetad[1]")}
        for k in range(n + 1):
            if k % every == 0:
                for key in out:
                    out[key].append(f.get(key))
            if k < n:
                f.slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        f.free()
    return {k: np.array(v) for k, v in out.items()}


SLAVE = {"M": 0.4, "K": 100.0, "B": 5.0, "m": 1.0, "l": 1.0, "J": 0.02}


@pytest.mark.parametrize("fmi", [2, 3])
def test_slave_plant_matches_scipy(fmi):
    tau = 0.7
    got = run_alone("Flex1SlavePlant", fmi, {}, {"tau[1]": tau}, stop=10.0, record=0.1)
    times = np.arange(len(got["q[1]"])) * 0.1
    ref = solve_ivp(plant_rhs(SLAVE, lambda t: tau), (0, 10), [0.5, 0.0, 0.51, 0.0], t_eval=times,
                    rtol=1e-12, atol=1e-12, method="DOP853")
    # RK4 at h = 0.5 ms on a system with omega ~ sqrt(K/J) = 70 rad/s: global error well below 1e-7
    for i, key in enumerate(("q[1]", "qd[1]", "theta[1]", "thetad[1]")):
        assert np.max(np.abs(got[key] - ref.y[i])) < 1e-7 * max(1.0, np.max(np.abs(ref.y[i]))), key


@pytest.mark.parametrize("fmi", [2, 3])
def test_slave_plant_conserves_energy_without_torque_and_damping(fmi):
    p = dict(SLAVE, B=0.0)
    got = run_alone("Flex1SlavePlant", fmi, {"B": 0.0, "theta0[1]": 0.9}, {"tau[1]": 0.0}, stop=10.0, record=0.05)
    q, qd, th, thd = (got[k] for k in ("q[1]", "qd[1]", "theta[1]", "thetad[1]"))
    energy = 0.5 * p["M"] * qd ** 2 + 0.5 * p["J"] * thd ** 2 + 0.5 * p["K"] * (q - th) ** 2 \
        - 0.5 * p["m"] * G0 * p["l"] * np.cos(q)
    swing = 0.5 * p["K"] * (0.9 - 0.5) ** 2          # energy that moves between the forms
    assert np.ptp(energy) < 1e-6 * swing              # stated tolerance: 1e-6 of the exchanged energy over 10 s


@pytest.mark.parametrize("fmi", [2, 3])
def test_master_link_obeys_the_linear_error_dynamics_of_q4_equals_v(fmi):
    """With tau of (9) the link obeys q'''' = v exactly, so with (15) e = q - q_d obeys the linear ODE
    e'''' + k3m e''' + k2m e'' + k1m e' + k0m e = 0; its solution is expm(A t) e(0)."""
    mp = {"M": 0.5, "K": 75.0, "B": 2.0, "m": 1.4, "l": 1.0, "J": 0.04}
    k0, k1, k2, k3 = 1.0, 3.0, 6.0, 3.0
    got = run_alone("Flex1MasterRobot", fmi, {}, {}, stop=10.0, record=0.1)
    times = np.arange(len(got["q[1]"])) * 0.1
    q0, qd0, th0, thd0 = 1.0, 0.0, 1.1, 0.0
    # e(0), e'(0), e''(0), e'''(0) from the plant equations (11), (12) and q_d = 1 + 0.5 sin t
    qdd0 = -(0.5 * mp["m"] * G0 * mp["l"] * np.sin(q0) + mp["K"] * (q0 - th0)) / mp["M"]
    qddd0 = -(0.5 * mp["m"] * G0 * mp["l"] * np.cos(q0) * qd0 + mp["K"] * (qd0 - thd0)) / mp["M"]
    e0 = np.array([q0 - 1.0, qd0 - 0.5, qdd0 - 0.0, qddd0 + 0.5])
    A = np.array([[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [-k0, -k1, -k2, -k3]], dtype=float)
    e_exact = np.array([(expm(A * t) @ e0)[0] for t in times])
    e_fmu = got["q[1]"] - (1.0 + 0.5 * np.sin(times))
    assert np.max(np.abs(e_fmu - e_exact)) < 1e-7


# fmpy rebuilds one archive of each FMU, FMI 2 and FMI 3 in turn (both FMI adapters, both ways of listing sources:
# modelDescription.xml and buildDescription.xml, each by about half of the FMUs); the other archive of the FMU is
# shown to carry the same sources (test below), so that the rebuild covers it without compiling everything again
# (each rebuild compiles every source at -O3: ~3 s of CPU, 36 of them took a tenth of the suite).
REBUILT = [(name, 2 + k % 2) for k, name in enumerate(fmus.NAMES)]
OTHER = [(name, 5 - fmi) for name, fmi in REBUILT]
ADAPTERS = {2: "fmi/fmi2Functions.c", 3: "fmi/fmi3Functions.c"}


def _listed_sources(unzipped: pathlib.Path) -> list[str]:
    return list(read_model_description(str(unzipped)).buildConfigurations[0].sourceFileSets[0].sourceFiles)


@pytest.mark.parametrize("name,fmi", OTHER, ids=[f"{n}-fmi{f}" for n, f in OTHER])
def test_the_archive_not_rebuilt_carries_the_rebuilt_ones_sources(name, fmi, tmp_path):
    """Same listed sources but the FMI adapter, every file of sources/ byte for byte the same but the adapter and
    FMI 3's buildDescription.xml."""
    trees = {}
    for version in (fmi, 5 - fmi):
        trees[version] = tmp_path / f"fmi{version}"
        with zipfile.ZipFile(fmus.archive(name, version)) as z:
            z.extractall(trees[version])
    listed = {v: _listed_sources(trees[v]) for v in trees}
    assert ADAPTERS[fmi] in listed[fmi] and ADAPTERS[5 - fmi] in listed[5 - fmi]
    assert [f for f in listed[fmi] if f != ADAPTERS[fmi]] == [f for f in listed[5 - fmi] if f != ADAPTERS[5 - fmi]]
    files = {v: {p.relative_to(trees[v] / "sources").as_posix(): p.read_bytes()
                 for p in (trees[v] / "sources").rglob("*") if p.is_file()} for v in trees}
    own = {ADAPTERS[2], ADAPTERS[3], "buildDescription.xml"}
    assert {k: d for k, d in files[fmi].items() if k not in own} == \
        {k: d for k, d in files[5 - fmi].items() if k not in own}
    assert set(listed[fmi]) <= set(files[fmi])


@pytest.mark.parametrize("name,fmi", REBUILT, ids=[f"{n}-fmi{f}" for n, f in REBUILT])
def test_source_fmu_rebuilds_to_a_binary_with_the_same_results(name, fmi):
    from fmpy.build import build_platform_binary
    from tests.fmu.test_other_importers import fmpy_reference, outputs
    expected = fmpy_reference(name, fmi)
    with tempfile.TemporaryDirectory() as tmp:
        unzip = pathlib.Path(tmp).resolve() / "unzipped"      # fmpy needs an absolute directory
        with zipfile.ZipFile(fmus.archive(name, fmi)) as z:
            z.extractall(unzip)
        shutil.rmtree(unzip / "binaries")
        build_platform_binary(str(unzip))
        rebuilt = pathlib.Path(tmp) / f"{name}.fmu"
        with zipfile.ZipFile(rebuilt, "w") as z:
            for path in unzip.rglob("*"):
                if path.is_file():
                    z.write(path, path.relative_to(unzip).as_posix())
        binaries = list((unzip / "binaries").rglob(f"{name}.so"))
        assert binaries, "fmpy's build produced no binary"
        got = fmpy_reference(name, fmi, path=rebuilt)
    assert got.keys() == set(outputs(name))
    for key in got:
        assert got[key] == pytest.approx(expected[key], rel=1e-12, abs=1e-14), key
