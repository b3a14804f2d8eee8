"""Runs the C unit tests of the pure numerics (tests/c/test_*.c, built by `make ctests`)."""
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
SOURCES = sorted((ROOT / "tests" / "c").glob("test_*.c"))


@pytest.mark.parametrize("source", SOURCES, ids=[s.stem for s in SOURCES])
def test_c_unit(source):
    binary = ROOT / "build" / "ctests" / source.stem
    assert binary.exists(), f"{binary} missing: run `make ctests`"
    result = subprocess.run([str(binary)], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr


def test_c_unit_tests_exist():
    assert SOURCES, "no C unit tests found in tests/c"
