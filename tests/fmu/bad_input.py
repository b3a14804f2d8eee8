"""Drives one FMU through bad-input cases, each on a fresh instance, and prints one JSON line per case:
{"case": [...], "status": int, "messages": [...]}.

Run in a subprocess by test_fmu_conformance.py, so that a crash shows as a signal instead of killing pytest.
    python -m tests.fmu.bad_input ARCHIVE CASES_JSON       (a list of [CASE, ARG...] lists)"""
import json
import pathlib
import sys
import tempfile

from fmpy.fmi1 import FMICallException

from tests.fmu.loop import Fmu

H = 5e-4


def initialize(f: Fmu) -> None:
    f.enter_init()
    f.slave.exitInitializationMode()


def run_case(f: Fmu, case: str, args: list[str]) -> None:
    if case == "step_before_init":
        f.slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
    elif case == "set_after_terminate":
        initialize(f)
        f.slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
        f.slave.terminate()
        f.set(args[0], 1.0)
    elif case == "set_input":               # a non-finite input in Step Mode
        initialize(f)
        f.set(args[0], float(args[1]))
    elif case == "set_parameter":           # an out-of-range parameter before initialization
        f.set(args[0], float(args[1]))
    elif case == "step_size":
        initialize(f)
        f.slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=float(args[0]))
    elif case == "parameter_then_init":     # accepted value, judged when leaving initialization mode
        f.set(args[0], float(args[1]))
        f.enter_init()
        f.slave.exitInitializationMode()
    else:
        raise SystemExit(f"unknown case {case}")


def run_one(path: pathlib.Path, case: str, args: list[str], tmp: pathlib.Path) -> dict:
    f = Fmu(path, "bad", tmp)
    status = 0
    try:
        run_case(f, case, args)
    except FMICallException as exc:
        status = exc.status
    last = f.messages[-1][0] if f.messages else 0
    if status == 0 and last == 1:        # fmpy raises only above Warning: a Warning shows in the log
        status = 1
    f.slave.freeInstance()
    return {"case": [case, *args], "status": status, "messages": [m for _, m in f.messages]}


def main() -> int:
    path, cases = pathlib.Path(sys.argv[1]), json.loads(sys.argv[2])
    for case, *args in cases:
        with tempfile.TemporaryDirectory() as tmp:
            print(json.dumps(run_one(path, case, [str(a) for a in args], pathlib.Path(tmp))), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
