"""Cost per doStep of the rigid controllers' stuck-measurement residual test (benchmarks/residual_cost.c,
fmus/shared/stuck_residual.h): CPU time while q_s moves, while it stands still, and of one window end.

    .venv/bin/python benchmarks/residual_cost.py      # prints one JSON line; not a test
"""
import pathlib
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[1]


def main() -> int:
    sources = [str(ROOT / "src_c" / p) for p in ("rigid/robots.c", "rigid/serial_chain.c", "sensors/encoder.c")]
    with tempfile.TemporaryDirectory() as tmp:
        binary = pathlib.Path(tmp) / "residual_cost"
        subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-Wno-unused-parameter",
                        f"-I{ROOT / 'src_c'}", f"-I{ROOT / 'fmus' / 'shared'}", "-o", str(binary),
                        str(ROOT / "benchmarks" / "residual_cost.c"), *sources, "-lm"], check=True)
        return subprocess.run([str(binary)]).returncode


if __name__ == "__main__":
    sys.exit(main())
