"""Fixtures of the flexible-chain tests: a ctypes library of src_c/flex built from source."""
import ctypes
import subprocess

import pytest

from tests.fmu import fmus

ROOT = fmus.ROOT


@pytest.fixture(scope="session")
def flex_lib(tmp_path_factory) -> ctypes.CDLL:
    lib = tmp_path_factory.mktemp("flexlib") / "libflexchain.so"
    sources = sorted(str(p) for d in ("flex", "rigid", "sensors", "numerics") for p in (ROOT / "src_c" / d).glob("*.c"))
    subprocess.run(["gcc", "-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-Wpedantic", "-Werror",
                    f"-I{ROOT / 'src_c'}", "-o", str(lib), str(ROOT / "tests" / "c" / "tools" / "flex_chain_shim.c"),
                    *sources, "-lm"], check=True)
    return ctypes.CDLL(str(lib))
