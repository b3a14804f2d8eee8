"""Untrusted archives (.fmu, .ssp) and the descriptions inside them, read within limits.

An FMU or SSP archive is code and data from someone else. Everything here refuses, with a one-line reason,
before anything is written or allocated in proportion to what the archive claims:

- member names: normalized (`a/./b` -> `a/b`); refused when absolute (`/x`, `C:x`), climbing (`..`), holding a
  backslash or a control character, or colliding (the same name twice, or a file `a` next to `a/b`);
- member types: regular files and directories only (no symlinks, devices, FIFOs); no encrypted members;
- sizes: the member count, each member's and the total uncompressed size are checked against `ArchiveLimits`
  from the central directory *before* writing, and again while writing (a header that lies about a size
  cannot get past: the bytes actually written are counted);
- unpacking goes into a private temporary directory (mode 0700) that is removed on every path, error or not;
- `modelIdentifier` must be a C identifier, so the binary can only be `binaries/<platform>/<id>.so` of the
  unpacked copy (`binary_path`); paths an archive names (SSP component sources) must stay inside it
  (`confined`);
- XML (modelDescription.xml, SystemStructure.ssd): size-bounded, and a document with a DTD (the vehicle of
  entity expansion and external-entity attacks) is refused; parsed without network access or entity
  resolution;
- model descriptions: the number of variables, array dimensions (FMI 3), the scalar count after expanding
  arrays and string lengths are bounded (`check_model_description`).

Defaults (`ArchiveLimits()`), each settable by an environment variable (integer, optional K/M/G suffix):

| limit                      | default   | environment variable                  |
|----------------------------|-----------|---------------------------------------|
| members per archive        | 10000     | ORCHESTRATOR_ARCHIVE_MAX_MEMBERS      |
| bytes per member           | 256 MiB   | ORCHESTRATOR_ARCHIVE_MAX_FILE_BYTES   |
| bytes per archive (total)  | 1 GiB     | ORCHESTRATOR_ARCHIVE_MAX_TOTAL_BYTES  |
| bytes of an XML document   | 16 MiB    | ORCHESTRATOR_XML_MAX_BYTES            |
| model variables            | 100000    | ORCHESTRATOR_MD_MAX_VARIABLES         |
| elements of one array      | 100000    | ORCHESTRATOR_MD_MAX_ARRAY_ELEMENTS    |
| scalars (arrays expanded)  | 1000000   | ORCHESTRATOR_MD_MAX_SCALARS           |
| characters of a string     | 65536     | ORCHESTRATOR_MD_MAX_STRING            |
"""
from __future__ import annotations

import os
import re
import shutil
import stat
import tempfile
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path

from .errors import OrchestratorError

KIB, MIB, GIB = 1 << 10, 1 << 20, 1 << 30
CHUNK = 1 * MIB                  # bytes copied at a time: memory stays bounded whatever the member size
MODEL_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,199}")
_CONTROL = re.compile(r"[\x00-\x1f\x7f]")


class ArchiveError(OrchestratorError):
    """An archive (or a description inside it) is refused: `where` names the archive (and member), `reason` why."""

    exit_code = 4

    def __init__(self, where: str | Path, reason: str):
        self.where, self.reason = str(where), reason
        super().__init__(f"{where}: {reason}")


@dataclass(frozen=True)
class ArchiveLimits:
    """Bounds for unpacking an archive and reading its descriptions (see the module docstring)."""
    max_members: int = 10_000
    max_file_bytes: int = 256 * MIB
    max_total_bytes: int = 1 * GIB
    max_xml_bytes: int = 16 * MIB
    max_variables: int = 100_000
    max_array_elements: int = 100_000
    max_scalars: int = 1_000_000
    max_string: int = 65_536

    @classmethod
    def from_environment(cls, environ=None) -> "ArchiveLimits":
        environ = os.environ if environ is None else environ
        values = {}
        for f in fields(cls):
            name = ENVIRONMENT[f.name]
            if name in environ:
                values[f.name] = _parse_size(name, environ[name])
        return cls(**values)


ENVIRONMENT = {"max_members": "ORCHESTRATOR_ARCHIVE_MAX_MEMBERS",
               "max_file_bytes": "ORCHESTRATOR_ARCHIVE_MAX_FILE_BYTES",
               "max_total_bytes": "ORCHESTRATOR_ARCHIVE_MAX_TOTAL_BYTES",
               "max_xml_bytes": "ORCHESTRATOR_XML_MAX_BYTES",
               "max_variables": "ORCHESTRATOR_MD_MAX_VARIABLES",
               "max_array_elements": "ORCHESTRATOR_MD_MAX_ARRAY_ELEMENTS",
               "max_scalars": "ORCHESTRATOR_MD_MAX_SCALARS",
               "max_string": "ORCHESTRATOR_MD_MAX_STRING"}


def _parse_size(name: str, text: str) -> int:
    match = re.fullmatch(r"\s*(\d{1,15})\s*([KMG]?)i?B?\s*", text, re.IGNORECASE)
    if not match or int(match.group(1)) < 1:
        raise ArchiveError(f"environment variable {name}={text!r}", "must be a positive integer (optional K, M or G)")
    return int(match.group(1)) * {"": 1, "K": KIB, "M": MIB, "G": GIB}[match.group(2).upper()]


def limits() -> ArchiveLimits:
    """The limits in force: defaults, overridden by the environment variables."""
    return ArchiveLimits.from_environment()


# ---------------------------------------------------------------- member listing

@dataclass(frozen=True)
class Member:
    info: zipfile.ZipInfo
    parts: tuple[str, ...]       # normalized path components
    is_dir: bool

    @property
    def name(self) -> str:
        return "/".join(self.parts)


def _normalized(archive: Path, name: str) -> tuple[str, ...]:
    def refuse(reason: str):
        raise ArchiveError(archive, f"member {name!r} refused: {reason}")
    if not name:
        refuse("empty name")
    if "\\" in name:
        refuse("backslash in the name (all separators must be '/')")
    if _CONTROL.search(name):
        refuse("control character in the name")
    if name.startswith("/") or ":" in name:
        refuse("absolute path (leading '/' or a drive/device letter)")
    parts = tuple(p for p in name.split("/") if p not in ("", "."))
    if ".." in parts:
        refuse("the path climbs out of the archive ('..')")
    if len(name) > 1024 or any(len(p.encode("utf-8")) > 255 for p in parts):
        refuse("name too long")
    return parts


def _kind_problem(info: zipfile.ZipInfo) -> str | None:
    mode = (info.external_attr >> 16) & 0xFFFF
    kind = stat.S_IFMT(mode)
    if info.create_system == 3 and kind not in (0, stat.S_IFREG, stat.S_IFDIR):
        return "a symbolic link" if kind == stat.S_IFLNK else f"a special file (mode {oct(mode)})"
    if info.flag_bits & 0x1:
        return "encrypted"
    return None


def members(archive: Path, zf: zipfile.ZipFile, bounds: ArchiveLimits) -> list[Member]:
    """The checked member list: names, kinds, collisions, count and declared sizes (nothing is read yet)."""
    infos = zf.infolist()
    if len(infos) > bounds.max_members:
        raise ArchiveError(archive, f"{len(infos)} members, more than the limit of {bounds.max_members} "
                           f"({ENVIRONMENT['max_members']})")
    result: list[Member] = []
    files: dict[tuple[str, ...], str] = {}
    directories: dict[tuple[str, ...], str] = {}
    total = 0
    for info in infos:
        parts = _normalized(archive, info.filename)
        problem = _kind_problem(info)
        if problem:
            raise ArchiveError(archive, f"member {info.filename!r} refused: {problem}")
        is_dir = info.filename.endswith("/")
        if not parts:
            if is_dir:
                continue                      # "./" names the archive root itself
            raise ArchiveError(archive, f"member {info.filename!r} refused: empty name")
        if not is_dir:
            if parts in files:
                raise ArchiveError(archive, f"member {info.filename!r} refused: a second member with the name "
                                   f"{files[parts]!r}")
            files[parts] = info.filename
            if info.file_size > bounds.max_file_bytes:
                raise ArchiveError(archive, f"member {info.filename!r} is {info.file_size} bytes uncompressed, "
                                   f"more than the limit of {bounds.max_file_bytes} "
                                   f"({ENVIRONMENT['max_file_bytes']})")
            total += info.file_size
        for depth in range(1, len(parts) + (1 if is_dir else 0)):
            directories.setdefault(parts[:depth], info.filename)
        result.append(Member(info, parts, is_dir))
    if total > bounds.max_total_bytes:
        raise ArchiveError(archive, f"{total} bytes uncompressed in all, more than the limit of "
                           f"{bounds.max_total_bytes} ({ENVIRONMENT['max_total_bytes']})")
    for parts, name in files.items():
        if parts in directories:
            raise ArchiveError(archive, f"member {name!r} refused: it is a file and also the folder of "
                               f"{directories[parts]!r}")
    return result


def _open(archive: Path) -> zipfile.ZipFile:
    try:
        return zipfile.ZipFile(archive)
    except FileNotFoundError:
        raise ArchiveError(archive, "not found") from None
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, ValueError, EOFError) as e:
        raise ArchiveError(archive, f"not a valid zip archive ({e})") from None


def check(archive: str | Path, bounds: ArchiveLimits | None = None) -> list[Member]:
    """Check the member list of an archive without unpacking it."""
    archive = Path(archive)
    with _open(archive) as zf:
        return members(archive, zf, bounds or limits())


# ---------------------------------------------------------------- reading and unpacking

def _copy(archive: Path, zf: zipfile.ZipFile, member: Member, sink, budget: int) -> int:
    """Stream one member into `sink`; at most min(its declared size, budget) bytes, else ArchiveError."""
    allowed = min(member.info.file_size, budget)
    written = 0
    try:
        with zf.open(member.info) as source:
            while True:
                chunk = source.read(CHUNK)
                if not chunk:
                    break
                written += len(chunk)
                if written > allowed:
                    raise ArchiveError(archive, f"member {member.info.filename!r} holds more data than its header "
                                       f"declares or the size limits allow (stopped at {allowed} bytes)")
                sink(chunk)
    except (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError, RuntimeError, ValueError) as e:
        raise ArchiveError(archive, f"member {member.info.filename!r} cannot be read ({e})") from None
    if written != member.info.file_size:
        raise ArchiveError(archive, f"member {member.info.filename!r} holds {written} bytes, its header declares "
                           f"{member.info.file_size}")
    return written


def read_member(archive: str | Path, name: str, max_bytes: int | None = None,
                bounds: ArchiveLimits | None = None) -> bytes:
    """The bytes of one member (checked listing; at most `max_bytes`, default the XML limit)."""
    archive = Path(archive)
    bounds = bounds or limits()
    max_bytes = bounds.max_xml_bytes if max_bytes is None else max_bytes
    with _open(archive) as zf:
        wanted = tuple(p for p in name.split("/") if p)
        for member in members(archive, zf, bounds):
            if member.parts == wanted and not member.is_dir:
                if member.info.file_size > max_bytes:
                    raise ArchiveError(archive, f"{name} is {member.info.file_size} bytes, more than the limit of "
                                       f"{max_bytes} ({ENVIRONMENT['max_xml_bytes']})")
                data = bytearray()
                _copy(archive, zf, member, data.extend, max_bytes)
                return bytes(data)
    raise ArchiveError(archive, f"no {name} in the archive")


def extract(archive: str | Path, prefix: str = "orchestrator-", bounds: ArchiveLimits | None = None,
            keep: Callable[[tuple[str, ...]], bool] | None = None) -> Path:
    """Unpack into a new private temporary directory and return it; the caller removes it (`remove`).
    `keep(parts)`: unpack only the members it accepts (every member is checked all the same). On any error
    nothing is left behind."""
    archive = Path(archive)
    bounds = bounds or limits()
    root = Path(tempfile.mkdtemp(prefix=prefix))
    try:
        with _open(archive) as zf:
            checked = members(archive, zf, bounds)
            budget = bounds.max_total_bytes
            for member in checked:
                if keep is not None and not keep(member.parts):
                    continue
                target = root.joinpath(*member.parts)
                if member.is_dir:
                    target.mkdir(parents=True, exist_ok=True)
                    continue
                target.parent.mkdir(parents=True, exist_ok=True)
                descriptor = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0),
                                     0o644)
                with os.fdopen(descriptor, "wb") as sink:
                    budget -= _copy(archive, zf, member, sink.write, min(budget, bounds.max_file_bytes))
    except ArchiveError:
        remove(root)
        raise
    except OSError as e:
        remove(root)
        raise ArchiveError(archive, f"cannot unpack ({e.strerror or e})") from None
    except BaseException:
        remove(root)
        raise
    return root


def remove(directory: str | Path | None) -> None:
    if directory:
        shutil.rmtree(directory, ignore_errors=True)


# ---------------------------------------------------------------- what an archive names

def confined(base: Path, relative: str, what: str) -> Path:
    """`base / relative`, refused (ArchiveError) unless it resolves inside `base`."""
    if not relative or _CONTROL.search(relative) or "\\" in relative:
        raise ArchiveError(what, f"{relative!r} is not a usable relative path")
    candidate = Path(relative)
    if candidate.is_absolute() or relative.startswith("/"):
        raise ArchiveError(what, f"{relative!r} is an absolute path outside the archive")
    resolved = (base / candidate).resolve()
    if not resolved.is_relative_to(base.resolve()):
        raise ArchiveError(what, f"{relative!r} points outside the archive")
    return resolved


def check_model_identifier(identifier: str | None, where: str) -> str:
    if not identifier or not MODEL_IDENTIFIER.fullmatch(identifier):
        raise ArchiveError(where, f"modelIdentifier {identifier!r} refused: it must be a C identifier "
                           f"(letters, digits, '_', at most 200 characters), so the binary stays inside the archive")
    return identifier


def loadable_member(parts: tuple[str, ...]) -> bool:
    """Whether a member is needed to load and run the FMU on this host: all but sources/, documentation/ and the
    binaries of other platforms (FmuLoading loads binary_path only; resources/ and the rest stay)."""
    from fmpy import platform, platform_tuple
    if not parts or parts[0] in ("sources", "documentation"):
        return False
    return parts[0] != "binaries" or len(parts) < 3 or parts[1] in (platform, platform_tuple)


def binary_path(unpacked: str | Path, identifier: str, fmi_version: int, where: str) -> Path:
    """binaries/<platform>/<identifier><ext> of the unpacked copy: a regular file inside it, else ArchiveError."""
    from fmpy import platform, platform_tuple, sharedLibraryExtension
    check_model_identifier(identifier, where)
    unpacked = Path(unpacked)
    folder = platform if fmi_version == 2 else platform_tuple
    path = unpacked / "binaries" / folder / (identifier + sharedLibraryExtension)
    if path.is_symlink() or not path.is_file():
        raise ArchiveError(where, f"no binary binaries/{folder}/{identifier}{sharedLibraryExtension} "
                           f"in the archive (this platform is not supported by the FMU)")
    if not path.resolve().is_relative_to(unpacked.resolve()):
        raise ArchiveError(where, "the binary points outside the archive")
    return path


# ---------------------------------------------------------------- XML

def parse_xml(data: bytes, what: str):
    """An lxml element tree root of `data`: no DTD, no entities, no network, libxml2's size guards on."""
    from lxml import etree
    if re.search(rb"<!\s*DOCTYPE", data[:65536], re.IGNORECASE):   # before the root element only
        raise ArchiveError(what, "a document type declaration (DTD) is not allowed")
    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False, dtd_validation=False,
                             huge_tree=False, remove_comments=True, remove_pis=True)
    try:
        tree = etree.fromstring(data, parser).getroottree()
    except etree.XMLSyntaxError as e:
        raise ArchiveError(what, f"XML error: {e}") from None
    if tree.docinfo.doctype or tree.docinfo.internalDTD is not None:
        raise ArchiveError(what, "a document type declaration (DTD) is not allowed")
    return tree.getroot()


def check_xml_document(data: bytes, what: str) -> None:
    """Refuse `data` unless it is well-formed XML without a DTD (entity expansion, external entities)."""
    parse_xml(data, what)


# ---------------------------------------------------------------- model descriptions

def _dimension_size(dim, by_vr: dict, where: str, name: str, bounds: ArchiveLimits) -> int:
    text = dim.start
    if text is None:
        source = by_vr.get(dim.valueReference)
        if source is None or source.start is None:
            raise ArchiveError(where, f"variable {name!r}: a Dimension refers to value reference "
                               f"{dim.valueReference}, which has no start value")
        text = source.start
    try:
        size = int(str(text).strip())
    except ValueError:
        raise ArchiveError(where, f"variable {name!r}: Dimension {text!r} is not an integer") from None
    if not 0 <= size <= bounds.max_array_elements:
        raise ArchiveError(where, f"variable {name!r}: Dimension {size} outside 0..{bounds.max_array_elements} "
                           f"({ENVIRONMENT['max_array_elements']})")
    return size


def check_model_description(md, where: str, bounds: ArchiveLimits | None = None) -> None:
    """Bounds on what the orchestrator allocates from a model description (fmpy ModelDescription)."""
    bounds = bounds or limits()
    variables = md.modelVariables
    if len(variables) > bounds.max_variables:
        raise ArchiveError(where, f"{len(variables)} model variables, more than the limit of "
                           f"{bounds.max_variables} ({ENVIRONMENT['max_variables']})")
    for text, label in ((md.modelName, "modelName"), (md.guid, "guid"), (md.description, "description"),
                        (getattr(md, "instantiationToken", None), "instantiationToken")):
        if text is not None and len(text) > bounds.max_string:
            raise ArchiveError(where, f"{label} longer than {bounds.max_string} characters")
    by_vr = {v.valueReference: v for v in variables}
    scalars = 0
    for v in variables:
        for text, label in ((v.name, "name"), (v.description, "description"), (v.start, "start"),
                            (v.unit, "unit")):
            if text is not None and len(str(text)) > bounds.max_string:
                raise ArchiveError(where, f"variable {str(v.name)[:60]!r}: {label} longer than "
                                   f"{bounds.max_string} characters ({ENVIRONMENT['max_string']})")
        elements = 1
        for dim in v.dimensions or ():
            elements *= _dimension_size(dim, by_vr, where, v.name, bounds)
            if elements > bounds.max_array_elements:
                raise ArchiveError(where, f"variable {v.name!r}: {elements}+ array elements, more than the limit "
                                   f"of {bounds.max_array_elements} ({ENVIRONMENT['max_array_elements']})")
        scalars += elements
        if scalars > bounds.max_scalars:
            raise ArchiveError(where, f"more than {bounds.max_scalars} scalar variables with arrays expanded "
                               f"({ENVIRONMENT['max_scalars']})")
