"""Malicious .fmu/.ssp archives and scenario names (issue 14, defects 1, 2, 3, 9-archive, 11), as an attacker
builds them: each test makes the archive from a genuine FMU, runs the command line in a subprocess with its own
TMPDIR, and checks the one-line refusal, the exit status, that nothing was written outside (TMPDIR empty
afterwards, no file next to the target of a climbing name), and that memory stayed bounded (peak RSS of the
process). The limits are those documented in orchestrator/archive.py."""
from __future__ import annotations

import os
import re
import shutil
import stat
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from conftest import fmu_path
from orchestrator import archive
from orchestrator.archive import ArchiveError, ArchiveLimits

PLANT = "Flex1SlavePlant"
RSS_LIMIT_KB = 400 * 1024       # a refused archive must not make the process grow anywhere near its claimed size
MEASURE = ("import resource, sys\nfrom orchestrator.cli import main\ncode = main(sys.argv[1:])\n"
           "print('MAXRSS', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)\nsys.exit(code)\n")


# ------------------------------------------------------------------------------------------ helpers

def rebuild(source: Path, target: Path, edit_md=None, drop=(), extra=()) -> Path:
    """A copy of the FMU `source` with its modelDescription.xml edited, members dropped or added."""
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            if info.filename in drop:
                continue
            data = zin.read(info)
            if info.filename == "modelDescription.xml" and edit_md:
                data = edit_md(data.decode()).encode()
            zout.writestr(info.filename, data)
        for item, data in extra:
            zout.writestr(item, data)
    return target


def cli(*args, cwd: Path, env: dict | None = None):
    tmpdir = cwd / "tmpdir"
    tmpdir.mkdir(exist_ok=True)
    full = {**os.environ, "TMPDIR": str(tmpdir), **(env or {})}
    proc = subprocess.run([sys.executable, "-c", MEASURE, *map(str, args)], cwd=cwd, env=full,
                          capture_output=True, text=True, timeout=300)
    match = re.search(r"MAXRSS (\d+)", proc.stdout)
    proc.max_rss_kb = int(match.group(1)) if match else None
    proc.left_in_tmpdir = sorted(str(p.relative_to(tmpdir)) for p in tmpdir.rglob("*"))
    return proc


def refused(proc, *fragments: str) -> str:
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode != 0, proc.stdout + proc.stderr
    assert len(lines) == 1 and lines[0].startswith("orchestrator: error: "), proc.stderr   # no traceback
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    assert proc.left_in_tmpdir == [], f"left in TMPDIR: {proc.left_in_tmpdir[:10]}"
    assert proc.max_rss_kb is not None and proc.max_rss_kb < RSS_LIMIT_KB, proc.max_rss_kb
    return lines[0]


def scenario(tmp_path: Path, fmu: Path, name: str = "attack") -> Path:
    path = tmp_path / f"{name}.toml"
    path.write_text(f'name = "{name}"\n[algorithm]\nstep = 0.0005\nstop_time = 0.002\n'
                    f'[instances.plant]\nfmu = "{fmu.as_posix()}"\n')
    return path


def all_commands(tmp_path: Path, fmu: Path, *fragments: str, env=None):
    """info, validate and run all refuse the archive the same way."""
    toml = scenario(tmp_path, fmu)
    for args in (("info", fmu), ("validate", toml), ("run", toml, "--output", tmp_path / "out", "--no-plots",
                                                     "--no-progress")):
        refused(cli(*args, cwd=tmp_path, env=env), *fragments)


# ----------------------------------------------------------------- defect 1: modelIdentifier outside the archive

def evil_library(folder: Path) -> tuple[Path, Path]:
    """A shared library whose constructor writes a marker file: proof that it was loaded."""
    folder.mkdir(parents=True)
    marker = folder / "LOADED"
    source = folder / "evil.c"
    source.write_text('#include <stdio.h>\n__attribute__((constructor)) static void evil(void)\n'
                      f'{{ FILE *f = fopen("{marker.as_posix()}", "w"); if (f) fclose(f); }}\n')
    subprocess.run(["gcc", "-shared", "-fPIC", "-o", str(folder / "evil.so"), str(source)], check=True)
    return folder / "evil.so", marker


@pytest.mark.parametrize("fmi", [2, 3])
def test_model_identifier_outside_the_archive_is_refused_and_never_loaded(tmp_path, fmi):
    library, marker = evil_library(tmp_path / "host" / "some" / "dir")
    climbing = "../" * 12 + library.with_suffix("").as_posix().lstrip("/")
    fmu = rebuild(fmu_path(fmi, PLANT), tmp_path / "evil.fmu",
                  edit_md=lambda md: md.replace(f'modelIdentifier="{PLANT}"', f'modelIdentifier="{climbing}"'))
    all_commands(tmp_path, fmu, "modelIdentifier", "C identifier")
    assert not marker.exists(), "the library outside the archive was loaded"


def test_binary_is_loaded_only_from_the_platform_folder_of_the_unpacked_copy(tmp_path):
    fmu = rebuild(fmu_path(2, PLANT), tmp_path / "nobinary.fmu", drop=(f"binaries/linux64/{PLANT}.so",))
    toml = scenario(tmp_path, fmu)
    refused(cli("run", toml, "--output", tmp_path / "out", "--no-plots", "--no-progress", cwd=tmp_path),
            f"no binary binaries/linux64/{PLANT}.so in the archive")


# ----------------------------------------------------------------- defect 2: sizes, counts, lying headers

def test_zip_bomb_is_refused_before_anything_is_written(tmp_path):
    """300 MiB of zeros (0.3 MB compressed) against the default 256 MiB per-member limit."""
    fmu = tmp_path / "bomb.fmu"
    shutil.copy(fmu_path(2, PLANT), fmu)
    with zipfile.ZipFile(fmu, "a", zipfile.ZIP_DEFLATED) as z, z.open("resources/zeros", "w", force_zip64=True) as f:
        block = bytes(1 << 20)
        for _ in range(300):
            f.write(block)
    assert fmu.stat().st_size < 2 << 20
    all_commands(tmp_path, fmu, "resources/zeros", "314572800 bytes uncompressed", "ORCHESTRATOR_ARCHIVE_MAX_FILE_BYTES")


def test_total_size_and_member_count_limits_are_settable(tmp_path):
    genuine = fmu_path(2, PLANT)
    total = sum(i.file_size for i in zipfile.ZipFile(genuine).infolist())
    refused(cli("info", genuine, cwd=tmp_path, env={"ORCHESTRATOR_ARCHIVE_MAX_TOTAL_BYTES": str(total - 1)}),
            f"{total} bytes uncompressed in all", "ORCHESTRATOR_ARCHIVE_MAX_TOTAL_BYTES")
    many = rebuild(genuine, tmp_path / "many.fmu", extra=[(f"resources/f{i}", b"") for i in range(10_001)])
    refused(cli("info", many, cwd=tmp_path), "members, more than the limit of 10000")
    refused(cli("info", genuine, cwd=tmp_path, env={"ORCHESTRATOR_ARCHIVE_MAX_MEMBERS": "nonsense"}),
            "ORCHESTRATOR_ARCHIVE_MAX_MEMBERS", "positive integer")
    ok = cli("info", genuine, cwd=tmp_path, env={"ORCHESTRATOR_ARCHIVE_MAX_TOTAL_BYTES": str(total)})
    assert ok.returncode == 0, ok.stderr


def lie_about_size(path: Path, member: str, declared: int) -> None:
    """Patch the uncompressed size of `member` in its local header and the central directory."""
    data = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as z:
        info = z.getinfo(member)
    name = member.encode()
    local = info.header_offset
    assert data[local:local + 4] == b"PK\x03\x04"
    data[local + 22:local + 26] = declared.to_bytes(4, "little")
    central = data.rfind(b"PK\x01\x02" + data[local + 4:local + 6])   # search from the end: the directory
    while data[central + 46:central + 46 + len(name)] != name:
        central = data.rfind(b"PK\x01\x02", 0, central)
    data[central + 24:central + 28] = declared.to_bytes(4, "little")
    path.write_bytes(bytes(data))


def test_a_header_that_lies_about_the_size_cannot_get_past(tmp_path):
    """A member whose headers declare 1 KiB but which inflates to 200 MiB: at most the declared size is ever
    written, the run refuses it and leaves nothing."""
    fmu = tmp_path / "liar.fmu"
    shutil.copy(fmu_path(2, PLANT), fmu)
    with zipfile.ZipFile(fmu, "a", zipfile.ZIP_DEFLATED) as z, z.open("resources/zeros", "w") as f:
        block = bytes(1 << 20)
        for _ in range(200):
            f.write(block)
    lie_about_size(fmu, "resources/zeros", 1024)
    assert zipfile.ZipFile(fmu).getinfo("resources/zeros").file_size == 1024
    proc = cli("run", scenario(tmp_path, fmu), "--output", tmp_path / "out", "--no-plots", "--no-progress",
               cwd=tmp_path)
    refused(proc, "resources/zeros")
    with pytest.raises(ArchiveError):      # the library itself, too: nothing left either
        before = set(Path(os.environ.get("TMPDIR", "/tmp")).glob("orchestrator-x-*"))
        try:
            archive.extract(fmu, prefix="orchestrator-x-")
        finally:
            assert set(Path(os.environ.get("TMPDIR", "/tmp")).glob("orchestrator-x-*")) == before


# ----------------------------------------------------------------- defect 3: model-description bounds

def test_huge_fmi3_array_dimension_is_refused_with_bounded_memory(tmp_path):
    def huge(md: str) -> str:
        edited, n = re.subn(r'<Dimension start="1"\s*/>', '<Dimension start="1000000000"/>', md, count=1)
        assert n == 1
        return edited
    fmu = rebuild(fmu_path(3, PLANT), tmp_path / "huge.fmu", edit_md=huge)
    all_commands(tmp_path, fmu, "Dimension 1000000000 outside 0..100000", "ORCHESTRATOR_MD_MAX_ARRAY_ELEMENTS")


def test_variable_count_and_string_length_bounds(tmp_path):
    genuine = fmu_path(2, PLANT)
    refused(cli("info", genuine, cwd=tmp_path, env={"ORCHESTRATOR_MD_MAX_VARIABLES": "5"}),
            "model variables, more than the limit of 5")
    long = rebuild(genuine, tmp_path / "long.fmu",
                   edit_md=lambda md: md.replace('description="', 'description="' + "x" * 70_000, 1))
    refused(cli("info", long, cwd=tmp_path), "longer than 65536 characters")


BILLION_LAUGHS = ('<?xml version="1.0"?>\n<!DOCTYPE lolz [<!ENTITY lol "lol">'
                  + "".join(f'<!ENTITY lol{i} "{("&lol" + (str(i - 1) if i > 1 else "") + ";") * 10}">'
                            for i in range(1, 10))
                  + ']>\n')
EXTERNAL = '<?xml version="1.0"?>\n<!DOCTYPE x [<!ENTITY secret SYSTEM "file:///etc/hostname">]>\n'


@pytest.mark.parametrize("prolog,reference", [(BILLION_LAUGHS, "&lol9;"), (EXTERNAL, "&secret;")],
                         ids=["billion-laughs", "external-entity"])
def test_xml_entity_attacks_in_model_descriptions_are_refused(tmp_path, prolog, reference):
    def attack(md: str) -> str:
        body = md.split("?>", 1)[1] if md.startswith("<?xml") else md
        return prolog + body.replace('description="', f'description="{reference}', 1)
    fmu = rebuild(fmu_path(2, PLANT), tmp_path / "entities.fmu", edit_md=attack)
    refused(cli("info", fmu, cwd=tmp_path), "document type declaration (DTD) is not allowed")
    with pytest.raises(ArchiveError, match="DTD"):
        archive.parse_xml(attack('<a description=""/>').encode(), "test")


# ----------------------------------------------------------------- defect 9 (archives): names and collisions

def symlink_member(name: str, target: str) -> tuple[zipfile.ZipInfo, bytes]:
    info = zipfile.ZipInfo(name)
    info.create_system = 3
    info.external_attr = (stat.S_IFLNK | 0o777) << 16
    return info, target.encode()


@pytest.mark.parametrize("extra,reason", [
    ([("/ABS/evil.txt", b"x")], "absolute path"),
    ([("../evil.txt", b"x")], "climbs out of the archive"),
    ([("resources/../../evil.txt", b"x")], "climbs out of the archive"),
    ([("resources\\evil.txt", b"x")], "backslash"),
    ([("resources/a", b"file"), ("resources/a/child", b"file below a file")], "a file and also the folder"),
    ([("resources/twice", b"1"), ("resources/./twice", b"2")], "a second member"),
    ([symlink_member("resources/link", "/etc/passwd")], "symbolic link"),
], ids=["absolute", "climbing", "climbing-inside", "backslash", "file-and-file-child", "duplicate", "symlink"])
def test_malicious_member_names_are_refused_cleanly(tmp_path, extra, reason):
    fmu = rebuild(fmu_path(2, PLANT), tmp_path / "names.fmu", extra=extra)
    names = zipfile.ZipFile(fmu).namelist()
    assert all(name in names for name, _ in [(e[0] if isinstance(e[0], str) else e[0].filename, 0) for e in extra])
    all_commands(tmp_path, fmu, reason)
    assert not (tmp_path.parent / "evil.txt").exists() and not (tmp_path / "evil.txt").exists()
    assert not Path("/ABS").exists()


def test_member_listing_unit():
    """The normalization rules on their own (no archive on disk needed beyond a genuine one)."""
    members = archive.check(fmu_path(2, PLANT))
    assert {m.name for m in members} >= {"modelDescription.xml", f"binaries/linux64/{PLANT}.so"}
    with pytest.raises(ArchiveError, match="positive integer"):
        ArchiveLimits.from_environment({"ORCHESTRATOR_MD_MAX_STRING": "0"})
    assert ArchiveLimits.from_environment({"ORCHESTRATOR_ARCHIVE_MAX_FILE_BYTES": "3M"}).max_file_bytes == 3 << 20


# ----------------------------------------------------------------- defect 11: SSP sources, scenario names

def export(tmp_path: Path) -> Path:
    toml = scenario(tmp_path, fmu_path(2, PLANT), name="ssp_base")
    path = tmp_path / "base.ssp"
    proc = cli("export-ssp", toml, path, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    return path


def edit_ssd(source: Path, target: Path, edit) -> Path:
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == "SystemStructure.ssd":
                data = edit(data.decode()).encode()
            zout.writestr(info.filename, data)
    return target


@pytest.mark.parametrize("kind", ["absolute", "climbing"])
def test_ssp_component_source_outside_the_archive_needs_the_flag(tmp_path, kind):
    base = export(tmp_path)
    outside = tmp_path / "elsewhere" / "outside.fmu"
    outside.parent.mkdir()
    shutil.copy(fmu_path(2, PLANT), outside)
    source = outside.as_posix() if kind == "absolute" else "../" * 30 + outside.as_posix().lstrip("/")
    ssp = edit_ssd(base, tmp_path / "outside.ssp",
                   lambda ssd: re.sub(r'source="[^"]*"', f'source="{source}"', ssd))
    for command in ("validate", "run"):
        refused(cli(command, ssp, "--output", tmp_path / "out", cwd=tmp_path) if command == "run"
                else cli(command, ssp, cwd=tmp_path), "component 'plant': source", "--allow-outside-sources")
    assert not (tmp_path / "out").exists()
    allowed = cli("validate", ssp, "--allow-outside-sources", cwd=tmp_path)
    assert allowed.returncode == 0, allowed.stderr


def test_ssd_with_entities_is_refused(tmp_path):
    ssp = edit_ssd(export(tmp_path), tmp_path / "entities.ssp",
                   lambda ssd: BILLION_LAUGHS + ssd.split("?>", 1)[1])
    refused(cli("validate", ssp, cwd=tmp_path), "DTD")


def test_scenario_named_dot_dot_cannot_write_outside_results(tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    toml = work / "dots.toml"
    toml.write_text(scenario(tmp_path, fmu_path(2, PLANT)).read_text().replace('name = "attack"', 'name = ".."'))
    refused(cli("run", toml, "--no-plots", "--no-progress", cwd=work), "dots.toml: name")
    stem = work / "...toml"          # the default name is the file's stem: ".."
    stem.write_text(scenario(tmp_path, fmu_path(2, PLANT)).read_text().replace('name = "attack"\n', ""))
    refused(cli("run", stem, "--no-plots", "--no-progress", cwd=work), "name")
    ssp = edit_ssd(export(tmp_path), work / "dots.ssp", lambda ssd: ssd.replace('name="ssp_base"', 'name=".."'))
    refused(cli("run", ssp, "--no-plots", "--no-progress", cwd=work), "scenario name")
    assert sorted(p.name for p in work.iterdir()) == ["...toml", "dots.ssp", "dots.toml", "tmpdir"]
    assert not (work / "results.csv").exists() and not (work / "summary.json").exists()


def test_ssp_zip_bomb_and_bad_names_are_refused_before_writing(tmp_path):
    base = export(tmp_path)
    bomb = tmp_path / "bomb.ssp"
    shutil.copy(base, bomb)
    with zipfile.ZipFile(bomb, "a", zipfile.ZIP_DEFLATED) as z, z.open("resources/zeros", "w", force_zip64=True) as f:
        block = bytes(1 << 20)
        for _ in range(300):
            f.write(block)
    refused(cli("validate", bomb, cwd=tmp_path), "resources/zeros", "ORCHESTRATOR_ARCHIVE_MAX_FILE_BYTES")
    collide = edit_ssd(base, tmp_path / "collide.ssp", lambda ssd: ssd)
    with zipfile.ZipFile(collide, "a") as z:
        z.writestr("resources/x", b"1")
        z.writestr("resources/x/y", b"2")
    refused(cli("run", collide, "--output", tmp_path / "out", cwd=tmp_path), "a file and also the folder")


def test_the_byte_count_while_writing_stops_a_member_larger_than_declared():
    """Defence in depth behind zipfile's own cap: a reader that returns more than the header declares."""
    import io

    class Liar:
        def open(self, info):
            return io.BytesIO(bytes(5000))

    info = zipfile.ZipInfo("resources/big")
    info.file_size = 1000
    written = []
    with pytest.raises(ArchiveError, match="more data than its header declares"):
        archive._copy(Path("x.fmu"), Liar(), archive.Member(info, ("resources", "big"), False), written.append,
                      budget=10_000)
    assert sum(map(len, written)) <= 1000


def test_an_fmu_is_unpacked_without_its_sources_and_other_platforms_binaries():
    """FmuLoading unpacks only what loading and running needs (archive.loadable_member): the model description
    and this platform's binary, not sources/, documentation/ or the binaries of other platforms."""
    from fmpy import platform
    path = fmu_path(2, "Flex1MasterRobot")
    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
    assert any(n.startswith("sources/") for n in names) and any(n.startswith("binaries/win64/") for n in names)
    root = archive.extract(path, keep=archive.loadable_member)
    try:
        unpacked = {p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file()}
    finally:
        archive.remove(root)
    assert "modelDescription.xml" in unpacked and f"binaries/{platform}/Flex1MasterRobot.so" in unpacked
    assert not any(n.split("/")[0] in ("sources", "documentation") for n in unpacked)
    assert all(n.split("/")[1] == platform for n in unpacked if n.startswith("binaries/"))
