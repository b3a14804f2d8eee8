"""Cost per communication step of the flexible-joint numerics (benchmarks/flex_cost.c), n = 1, 2, 4.

    .venv/bin/python benchmarks/flex_cost.py      # prints one JSON line per robot; not a test
"""
import pathlib
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[1]


def main() -> int:
    sources = sorted(str(p) for d in ("flex", "rigid", "sensors", "numerics") for p in (ROOT / "src_c" / d).glob("*.c"))
    with tempfile.TemporaryDirectory() as tmp:
        binary = pathlib.Path(tmp) / "flex_cost"
        subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Wpedantic", "-Werror", f"-I{ROOT / 'src_c'}",
                        "-o", str(binary), str(ROOT / "benchmarks" / "flex_cost.c"), *sources, "-lm"], check=True)
        return subprocess.run([str(binary)]).returncode


if __name__ == "__main__":
    sys.exit(main())
