"""The FMUs under test, discovered from their variable tables (new FMUs join every parametrized test)."""
import pathlib
import tomllib

ROOT = pathlib.Path(__file__).resolve().parents[2]
# Hand-written tables, plus the tables `make robots` generates from URDFs (build/robots/<Robot>/<Name>/) of
# SUITE_ROBOTS: the Panda, the largest (7 joints); the UR5's FMUs come from the same code with other data and are
# checked by tests/robot (pinocchio free fall), which keeps the valgrind runs of this suite modest.
SUITE_ROBOTS = ("Panda",)
GENERATED = sorted((ROOT / "build" / "robots").glob("*/*/variables.toml"))
# FMI-LS-BUS FMUs (fmi3_only tables with network terminals: fmus/dist/fmi3-lsbus/): not robots (no q / tau, no
# FMI 2 build); the suites below leave them to their own cases in tests/lsbus/ (conformance, state, sanitizers,
# platforms), which LSBUS_NAMES lists.
LSBUS_TABLE_FILES = sorted(p for p in (ROOT / "fmus").glob("*/variables.toml")
                           if "fmi3_only = true" in p.read_text())
LSBUS_NAMES = [p.parent.name for p in LSBUS_TABLE_FILES]
TABLE_FILES = sorted(p for p in (ROOT / "fmus").glob("*/variables.toml") if p not in LSBUS_TABLE_FILES) + \
    [p for p in GENERATED if p.parent.parent.name in SUITE_ROBOTS]
TABLES = {p.parent.name: tomllib.loads(p.read_text()) for p in TABLE_FILES}
NOT_IN_SUITE = {p.parent.name for p in GENERATED if p.parent.parent.name not in SUITE_ROBOTS}
# Generated robots whose sanitizer builds (build/asan, `make robots`) the AddressSanitizer tests also run and whose
# dist archives valgrind runs, besides the suite's Panda: the UR5 (6 joints, rigid), the elastic-joint PandaFlex
# (flexible chain numerics, controller (17)-(24)) and PandaCart's master (the Cartesian trajectory: inverse
# kinematics; its plant and controller are the Panda's). Valgrind runs the generated robots' FMUs with fewer cycles
# (tests/fmu/test_sanitizers.py): each cycle runs the same code, 1000 cycles took 68 s for PandaFlexMasterRobot
# alone, and a Cartesian master's initialization solves the IK at 501 points of one period.
ASAN_ROBOTS = SUITE_ROBOTS + ("UR5", "PandaCart", "PandaFlex")
VALGRIND_ROBOTS = ASAN_ROBOTS
ONLY_ROLES = {"PandaCart": ("MasterRobot",)}
GENERATED_NAMES = {p.parent.name for p in GENERATED}
CARTESIAN_MASTERS = {p.parent.name for p in GENERATED if "tip_point_x" in p.read_text()}


def _extra_archives(robots: tuple[str, ...]) -> list[tuple[str, int]]:
    def wanted(p: pathlib.Path) -> bool:
        robot = p.parent.parent.name
        roles = ONLY_ROLES.get(robot)
        return robot in robots and robot not in SUITE_ROBOTS and (roles is None or p.parent.name in
                                                                   {robot + r for r in roles})
    return [(p.parent.name, fmi) for p in GENERATED if wanted(p) for fmi in (2, 3)]


ASAN_EXTRA_ARCHIVES = _extra_archives(ASAN_ROBOTS)
NOT_IN_ASAN = NOT_IN_SUITE - {name for name, _ in ASAN_EXTRA_ARCHIVES}
VALGRIND_EXTRA_ARCHIVES = _extra_archives(VALGRIND_ROBOTS)
NOT_IN_VALGRIND = NOT_IN_SUITE - {name for name, _ in VALGRIND_EXTRA_ARCHIVES}
NAMES = sorted(TABLES)
# The FMUs of `make fmus` (hand-written tables): every platform, the scalar FMI 3 build and the cross-check layout.
HANDWRITTEN = sorted(p.parent.name for p in (ROOT / "fmus").glob("*/variables.toml") if p.parent.name not in LSBUS_NAMES)
ARCHIVES = [(name, fmi) for name in NAMES for fmi in (2, 3)]
ARCHIVE_IDS = [f"{name}-fmi{fmi}" for name, fmi in ARCHIVES]


def archive(name: str, fmi: int, dist: pathlib.Path | None = None) -> pathlib.Path:
    return (dist or ROOT / "fmus" / "dist") / f"fmi{fmi}" / f"{name}.fmu"


def lsbus_archive(name: str, dist: pathlib.Path | None = None) -> pathlib.Path:
    return (dist or ROOT / "fmus" / "dist") / "fmi3-lsbus" / f"{name}.fmu"


def variables(name: str, causality: str | None = None) -> list[dict]:
    return [v for v in TABLES[name]["variable"] if causality is None or v["causality"] == causality]


def joints(name: str) -> int:
    return int(TABLES[name]["fmu"]["joints"])


def scalar_names(name: str, var: dict) -> list[str]:
    return [f"{var['name']}[{i + 1}]" for i in range(joints(name))] if var.get("vector") else [var["name"]]


def float_inputs(name: str) -> list[str]:
    return [s for v in variables(name, "input") if v.get("type", "Float64") == "Float64" for s in scalar_names(name, v)]


def fmubuild():
    """fmus/fmubuild.py as a module: its load_table() gives the tables as built (defaults added)."""
    import importlib.util
    import sys
    if "fmubuild" not in sys.modules:
        spec = importlib.util.spec_from_file_location("fmubuild", ROOT / "fmus" / "fmubuild.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules["fmubuild"] = module
        spec.loader.exec_module(module)
    return sys.modules["fmubuild"]


def built_tables() -> dict:
    """Every FMU's table as fmubuild loads it (name -> fmubuild.FmuTable)."""
    build = fmubuild()
    return {p.parent.name: build.load_table(p.parent) for p in sorted((ROOT / "fmus").glob("*/variables.toml"))
            if p.parent.name not in LSBUS_NAMES}


def _start(name: str, var: str) -> list[float]:
    start = next(v for v in variables(name) if v["name"] == var)["start"]
    return list(start) if isinstance(start, list) else [start] * joints(name)


def nonlinear_flex_controller(name: str) -> bool:
    """A flexible-joint slave controller of a chain with n > 1 (M(q), Coriolis terms): run open loop (measurements
    held constant, no plant) its observers simulate the plant under its own law and run away, within a second when
    the held positions disagree with the observers and gravity pulls; open-loop tests hold it near equilibrium."""
    return any(v["name"] == "gamma1" for v in variables(name)) and joints(name) > 1


def open_loop_inputs(name: str) -> dict[str, float]:
    """Constant inputs for the tests that step one FMU alone: 1.0, 0.5, 0.0, ... in table order (Flex1: q_m = 1,
    q_s = 0.5 as at the start of §8), a 1e-3 scale for the masters' disturbance tau_ext (feedback linearization
    with the paper's slow tracking gains does not reject a disturbance: 1 N.m spins the Flex2 arm up until the
    integration diverges within 1 s), and positions 1e-4 apart at the observers' start for the nonlinear
    flexible controllers."""
    values = {}
    for i, s in enumerate(float_inputs(name)):
        values[s] = (1e-3 if s.startswith("tau_ext") else 1.0) * (1.0 - 0.5 * i)
    if nonlinear_flex_controller(name):
        q_hat0 = _start(name, "q_hat0")
        for j in range(joints(name)):
            values[f"q_m[{j + 1}]"] = q_hat0[j] + 1e-4
            values[f"q_s[{j + 1}]"] = q_hat0[j]
    return values


def open_loop_parameters(name: str) -> dict[str, float]:
    """Parameters set before initialization for the same tests (see nonlinear_flex_controller). Slave controllers:
    stuck_timeout = 0, since held inputs with the torque at its limit are a stuck measurement, and the safe mode
    would freeze the state these tests move (tests/fmu/test_alone.py runs the monitor alone)."""
    monitor_off = {"stuck_timeout": 0.0} if any(v["name"] == "stuck_timeout" for v in variables(name)) else {}
    if monitor_off and not nonlinear_flex_controller(name) and any(v["name"] == "Lp1" for v in variables(name)):
        # rigid: no limit either, or the observers, given the clamped torque, settle within 1 s and the state stops
        monitor_off.update({f"tau_max[{j + 1}]": 0.0 for j in range(joints(name))})
    if not nonlinear_flex_controller(name):
        return monitor_off
    values = {"g0": 0.0, **monitor_off}
    values.update({f"e_hat0[{j + 1}]": 0.0 for j in range(joints(name))})
    values.update({f"theta_hat0[{j + 1}]": q for j, q in enumerate(_start(name, "q_hat0"))})
    return values
