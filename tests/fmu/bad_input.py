"""Drives one FMU through one bad-input case and prints {"status", "messages"} as JSON.

Run in a subprocess by test_fmu_conformance.py, so that a crash shows as a signal instead of killing pytest.
    python -m tests.fmu.bad_input ARCHIVE CASE [VARIABLE VALUE]"""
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


def main() -> int:
    path, case, args = pathlib.Path(sys.argv[1]), sys.argv[2], sys.argv[3:]
    with tempfile.TemporaryDirectory() as tmp:
        f = Fmu(path, "bad", pathlib.Path(tmp))
        status = 0
        try:
            run_case(f, case, args)
        except FMICallException as exc:
            status = exc.status
        last = f.messages[-1][0] if f.messages else 0
        # fmpy raises only above Warning: a Warning shows in the logged status
        if status == 0 and last == 1:
            status = 1
        print(json.dumps({"status": status, "messages": [m for _, m in f.messages]}))
        f.slave.freeInstance()
    return 0


if __name__ == "__main__":
    sys.exit(main())
