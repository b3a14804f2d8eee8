"""Cost per frame of the FMI-LS-BUS FMUs (issue 20): the plain C importer tests/c/host/lsbus_host.c runs
CanEncoderTx -> CanEncoderRx directly and through CanBusSimulation (one frame per 0.5 ms step, 500 kbit/s), and
benchmarks/lsbus_bus_cost.c times the bus model alone. Needs `make fmus host`. Prints microseconds per frame."""
from __future__ import annotations

import pathlib
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tests.lsbus.test_lsbus_hosts import HOST, _unpacked, arguments  # noqa: E402  (the hosts' argument list)
import tests.lsbus.test_lsbus_hosts as hosts  # noqa: E402

STEPS = 100000


def main() -> None:
    hosts.STEPS = STEPS
    with tempfile.TemporaryDirectory() as tmp:
        u = _unpacked(pathlib.Path(tmp))
        for bus in (False, True):
            out = subprocess.run([str(HOST), *arguments(u, "x86_64-linux", bus)], capture_output=True, text=True,
                                 check=True)
            us = float(out.stderr.split("us_per_step")[1])
            print(f"{'Tx -> CanBusSimulation -> Rx' if bus else 'Tx -> Rx directly':30s} {us:7.3f} us per frame "
                  f"(both nodes{' and the bus FMU' if bus else ''}, events included)")
        binary = pathlib.Path(tmp) / "lsbus_bus_cost"
        subprocess.run(["gcc", "-std=c99", "-O2", f"-I{ROOT / 'src_c'}", "-o", str(binary),
                        str(ROOT / "benchmarks" / "lsbus_bus_cost.c"), str(ROOT / "src_c" / "lsbus" / "can_bus.c"),
                        str(ROOT / "src_c" / "lsbus" / "lsbus_ops.c"), "-lm"], check=True)
        print(subprocess.run([str(binary)], capture_output=True, text=True, check=True).stdout.strip())


if __name__ == "__main__":
    main()
