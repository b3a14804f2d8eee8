"""CPU time per doStep of single FMUs (FMI 2 binaries), one dist folder against another, with the plain C host
(tests/c/host/fmu_host.c, `make host`): inputs at their start values, step h, N steps, user CPU time of the host
process (less sensitive to a loaded machine than wall time), best of R runs, the two builds alternating.

    python benchmarks/fmu_step_cost.py --host build/host/fmu_host --before OTHER/fmus/dist/fmi2 \
        --after fmus/dist/fmi2 Flex2SlaveController Flex2SlavePlant ...      # prints a table; not a test
"""
from __future__ import annotations

import argparse
import pathlib
import re
import resource
import subprocess
import sys
import tempfile
import zipfile


def user_seconds(cmd: list[str]) -> float:
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_utime
    subprocess.run(cmd, check=True, capture_output=True)
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_utime - before


def unpack(fmu: pathlib.Path, tmp: pathlib.Path) -> tuple[str, str]:
    with zipfile.ZipFile(fmu) as z:
        z.extractall(tmp)
        guid = re.search(r'guid="([^"]+)"', z.read("modelDescription.xml").decode()).group(1)
    return str(next((tmp / "binaries" / "linux64").glob("*.so"))), guid


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--host", required=True)
    p.add_argument("--before", type=pathlib.Path, required=True)
    p.add_argument("--after", type=pathlib.Path, required=True)
    p.add_argument("--step", type=float, default=5e-4)
    p.add_argument("--steps", type=int, default=20000)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("names", nargs="+")
    a = p.parse_args()
    print("| FMU | before [us/step] | after [us/step] | after/before |\n|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for name in a.names:
            libs = [unpack(d / f"{name}.fmu", pathlib.Path(tmp) / f"{name}.{k}") for k, d in enumerate((a.before, a.after))]
            best = [float("inf")] * 2
            for _ in range(a.repeat):
                for k, (lib, guid) in enumerate(libs):
                    t = user_seconds([a.host, "-s", repr(a.step), "-n", str(a.steps), lib, "2", guid, "run"])
                    best[k] = min(best[k], t / a.steps * 1e6)
            print(f"| {name} | {best[0]:.2f} | {best[1]:.2f} | {best[1] / best[0]:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
