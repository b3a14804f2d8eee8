"""fmubuild's object cache (fmus/fmubuild.py `_object`): an object is taken from the cache only when nothing the
compiler reads has changed. Checked on a small staged tree compiled by gcc: the same tree hits; a byte changed in a
header included two levels down (from the staging folder, from the FMI headers' folder, or behind #if 0), in the
source or in the flags compiles anew; a computed #include (a macro) is keyed by the compiler's -E output; and the
object a hit returns is the one compiled from the same bytes (its symbol value read back by running it)."""
from __future__ import annotations

import pathlib
import shutil
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "fmus"))
import fmubuild  # noqa: E402

CC = "gcc"


@pytest.fixture
def tree(tmp_path, monkeypatch):
    """(staging folder, FMI headers folder, cache folder) with main.c -> a.h -> sub/b.h and <fmi_like.h>."""
    if shutil.which(CC) is None:
        pytest.fail("gcc is not installed")
    cache = tmp_path / "cache"
    monkeypatch.setattr(fmubuild, "CACHE", cache)
    staging, headers = tmp_path / "sources", tmp_path / "fmi-headers"
    (staging / "sub").mkdir(parents=True)
    headers.mkdir()
    (staging / "main.c").write_text('#include "a.h"\n#include <fmi_like.h>\nint value(void) { return A + B + F; }\n')
    (staging / "a.h").write_text('#include "sub/b.h"\n#define A 1\n')
    (staging / "sub" / "b.h").write_text('#if 0\n#include "c.h"\n#endif\n#define B 20\n')
    (staging / "sub" / "c.h").write_text("/* never compiled */\n")
    (headers / "fmi_like.h").write_text("#define F 300\n")
    return staging, headers, cache


def _compile(staging, headers, tmp, flags=("-O1", "-fPIC")):
    target = fmubuild.Target(platform="x86_64-linux", cc=CC, flags=tuple(flags), ldflags="",
                             binary=tmp / "unused.so")
    tmp.mkdir(exist_ok=True)
    return fmubuild._object(target, staging / "main.c", [f"-I{staging}", f"-I{headers}"], staging, tmp)


def _value(obj: pathlib.Path, work: pathlib.Path) -> int:
    """What value() of this object returns (linked with a small main and run)."""
    (work / "run.c").write_text('#include <stdio.h>\nint value(void);\nint main(void) { printf("%d", value()); }\n')
    subprocess.run([CC, "-o", str(work / "run"), str(work / "run.c"), str(obj)], check=True)
    return int(subprocess.run([str(work / "run")], capture_output=True, text=True, check=True).stdout)


def _objects(cache: pathlib.Path) -> int:
    return len(list(cache.rglob("*.o")))


def test_the_same_bytes_hit_and_any_changed_byte_compiles_anew(tree, tmp_path):
    staging, headers, cache = tree
    first = _compile(staging, headers, tmp_path / "t1")
    assert _objects(cache) == 1 and _value(first, tmp_path) == 321
    hit = _compile(staging, headers, tmp_path / "t2")
    assert hit.is_relative_to(cache) and _objects(cache) == 1          # from the cache, nothing compiled
    changes = [(staging / "sub" / "b.h", "#define B 20", "#define B 40", 341),      # two levels down
               (headers / "fmi_like.h", "300", "500", 541),                           # the FMI headers' folder
               (staging / "sub" / "c.h", "never", "still never", 541),                # behind #if 0: a new key
               (staging / "main.c", "A + B + F", "A + B + F + 1000", 1541)]          # the source itself
    for count, (path, old, new, expected) in enumerate(changes, start=2):
        path.write_text(path.read_text().replace(old, new))
        obj = _compile(staging, headers, tmp_path / f"c{count}")
        assert _objects(cache) == count, path
        assert _value(obj, tmp_path) == expected, path
    _compile(staging, headers, tmp_path / "flags", flags=("-O2", "-fPIC"))
    assert _objects(cache) == len(changes) + 2                            # another flag: another object


def test_the_key_does_not_depend_on_where_the_tree_is(tree, tmp_path):
    staging, headers, cache = tree
    _compile(staging, headers, tmp_path / "t1")
    moved = tmp_path / "elsewhere" / "sources"
    shutil.copytree(staging, moved)
    assert _compile(moved, headers, tmp_path / "t2").is_relative_to(cache) and _objects(cache) == 1


def test_a_computed_include_is_keyed_by_the_preprocessed_text(tree, tmp_path):
    staging, headers, cache = tree
    (staging / "main.c").write_text('#define HEADER "a.h"\n#include HEADER\n#include <fmi_like.h>\n'
                                    "int value(void) { return A + B + F; }\n")
    assert fmubuild._include_closure(staging / "main.c", [staging, headers]) is None
    assert _value(_compile(staging, headers, tmp_path / "t1"), tmp_path) == 321
    (staging / "sub" / "b.h").write_text("#define B 70\n")                # reached only through the macro
    assert _value(_compile(staging, headers, tmp_path / "t2"), tmp_path) == 371 and _objects(cache) == 2


def test_a_header_folder_in_the_flags_is_keyed_by_the_preprocessed_text(tree, tmp_path):
    staging, headers, cache = tree
    extra = tmp_path / "extra"
    extra.mkdir()
    (extra / "e.h").write_text("#define E 4000\n")
    (staging / "main.c").write_text('#include "a.h"\n#include <fmi_like.h>\n#include <e.h>\n'
                                    "int value(void) { return A + B + F + E; }\n")
    flags = ("-O1", "-fPIC", f"-I{extra}")
    assert _value(_compile(staging, headers, tmp_path / "t1", flags=flags), tmp_path) == 4321
    (extra / "e.h").write_text("#define E 6000\n")
    assert _value(_compile(staging, headers, tmp_path / "t2", flags=flags), tmp_path) == 6321 and _objects(cache) == 2
