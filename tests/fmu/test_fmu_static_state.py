"""No state shared between instances (issue 24): the native loop steps the instances of one FMU on several
threads at once, which FMI allows, so no FMU may keep mutable static or global data (a warning-once flag, a
lookup cache filled on first use, a counter). Checked on the built binaries themselves: their writable data
sections (.data, .bss, thread-local ones) hold nothing but what the C toolchain puts there for every shared
library. Read-only tables (.rodata, .data.rel.ro) are fine. tests/native/test_thread_sanitizer.py runs a fleet
of instances on threads under ThreadSanitizer."""
from __future__ import annotations

import re
import subprocess
import zipfile

import pytest

from .fmus import ROOT

WRITABLE = (".data", ".bss", ".tdata", ".tbss")
TOOLCHAIN = {"completed.0", "__dso_handle", "__TMC_END__"}      # crtstuff.c / crtbegin: in every shared library
ARCHIVES = sorted((ROOT / "fmus" / "dist").glob("fmi[23]/*.fmu"))
LINUX_BINARY = re.compile(r"binaries/(linux64|x86_64-linux)/[^/]+\.so$")


def writable_symbols(path) -> list[str]:
    sections = subprocess.run(["readelf", "-S", "-W", str(path)], capture_output=True, text=True, check=True).stdout
    index = {int(m.group(1)): m.group(2) for m in re.finditer(r"^\s*\[\s*(\d+)\]\s+(\S+)", sections, re.M)}
    symbols = subprocess.run(["readelf", "-s", "-W", str(path)], capture_output=True, text=True, check=True).stdout
    found = []
    for line in symbols.splitlines():
        fields = line.split()
        if len(fields) >= 8 and fields[6].isdigit() and index.get(int(fields[6])) in WRITABLE:
            found.append(f"{fields[7]} ({index[int(fields[6])]}, {fields[2]} bytes)")
    return found


def test_the_fmus_are_built():
    assert len([p for p in ARCHIVES if p.parent.name == "fmi2"]) >= 15, "run `make fmus` first"


@pytest.mark.parametrize("archive", ARCHIVES, ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_an_fmu_binary_keeps_no_mutable_static_data(tmp_path, archive):
    with zipfile.ZipFile(archive) as z:
        names = [n for n in z.namelist() if LINUX_BINARY.search(n)]
        assert names, f"{archive.name}: no x86_64 Linux binary"
        binary = z.extract(names[0], tmp_path)
    own = [s for s in writable_symbols(binary) if s.split()[0] not in TOOLCHAIN]
    assert own == [], f"{archive.name}: mutable static data shared by its instances: {own}"


def test_the_check_sees_a_warning_once_flag(tmp_path):
    """The check itself, on a library with the kind of state it looks for (and a read-only table it allows)."""
    source = tmp_path / "flag.c"
    source.write_text("static const double table[3] = {1, 2, 3};\nstatic int warned;\n"
                      "double f(int i) { if (!warned) warned = 1; return table[i % 3]; }\n")
    library = tmp_path / "libflag.so"
    subprocess.run(["gcc", "-O2", "-fPIC", "-shared", "-o", str(library), str(source)], check=True)
    own = [s for s in writable_symbols(library) if s.split()[0] not in TOOLCHAIN]
    assert [s.split()[0] for s in own] == ["warned"], own
