"""Checkpoints of a run: the file format, its atomic writing, loading with fallback, and the fingerprints.

A checkpoint is taken at a communication point n, after the transfers of n (the FMUs hold the inputs of n)
and before the row of n is recorded: every FMU's serialized state (fmi2SerializeFMUstate /
fmi3SerializeFMUState), the value blocks of the master (held outputs and inputs), the channels' state (the
CAN routes' seeded generators, draws and frames in flight, the receivers' counters; on the Python path also
their inboxes and the frames on the virtual bus), the observers' state (the CSV's byte length and the binary
formats' staged rows, flushed and fsynced; the in-memory rows; the metric accumulators) and fingerprints
of the scenario and of every FMU. What it holds is assembled by orchestrator/execution.py; this module
only writes, reads and compares.

File layout (all integers little endian):

    MAGIC (20 bytes) | version u32 | header length u64 | blob length u64 | SHA-256 of what follows (32 bytes)
    | header: JSON (UTF-8) | blobs: the byte strings and arrays the header refers to ({"$b": i} / {"$a": i})

No pickle: a checkpoint file read back can only give JSON values, byte strings and numeric arrays.
It is written to a temporary name, fsynced, and renamed over `checkpoint.rsc` after the previous one has been
renamed to `checkpoint.previous.rsc` (kept until the new one is complete): a crash at any moment leaves at
least one complete checkpoint, and resuming falls back to the previous one when the last is damaged.
"""
from __future__ import annotations

import hashlib
import json
import os
import struct
from pathlib import Path

import numpy as np

from .errors import CheckpointError

__all__ = ["FORMAT_VERSION", "CHECKPOINT_NAME", "PREVIOUS_NAME", "encode", "decode", "write_checkpoint",
           "load_checkpoint", "read_checkpoint", "scenario_fingerprint", "fmu_fingerprint", "compare_fingerprints"]

MAGIC = b"ROBOSYNC CHECKPOINT\n"
FORMAT_VERSION = 1
CHECKPOINT_NAME = "checkpoint.rsc"
PREVIOUS_NAME = "checkpoint.previous.rsc"
_PREFIX = struct.Struct("<IQQ32s")
_DTYPES = ("float64", "float32", "int64", "int32", "int16", "int8", "uint64", "uint32", "uint16", "uint8", "bool")


# ---------------------------------------------------------------- encoding

def encode(value) -> bytes:
    """A checkpoint file's bytes for `value` (dicts with str keys, lists, tuples, str, numbers, None, bytes,
    numpy arrays)."""
    blobs: list[bytes] = []

    def walk(v):
        if isinstance(v, dict):
            if not all(isinstance(k, str) for k in v):
                raise TypeError("checkpoint dict keys must be str")
            return {k: walk(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [walk(x) for x in v]
        if isinstance(v, (bytes, bytearray, memoryview)):
            blobs.append(bytes(v))
            return {"$b": len(blobs) - 1}
        if isinstance(v, np.ndarray):
            if v.dtype.name not in _DTYPES:
                raise TypeError(f"checkpoint array of dtype {v.dtype}")
            blobs.append(np.ascontiguousarray(v).tobytes())
            return {"$a": len(blobs) - 1, "dtype": v.dtype.name, "shape": list(v.shape)}
        if isinstance(v, (np.floating, np.integer, np.bool_)):
            return v.item()
        if v is None or isinstance(v, (str, int, float, bool)):
            return v
        raise TypeError(f"cannot write {type(v).__name__} into a checkpoint")

    header = json.dumps(walk(value), separators=(",", ":")).encode("utf-8")
    table = json.dumps([len(b) for b in blobs]).encode("ascii")
    body = struct.pack("<Q", len(table)) + table + header + b"".join(blobs)
    head_length = 8 + len(table) + len(header)
    digest = hashlib.sha256(body).digest()
    return MAGIC + _PREFIX.pack(FORMAT_VERSION, head_length, len(body) - head_length, digest) + body


def decode(data: bytes, where: str = "checkpoint"):
    """The value of a checkpoint file's bytes; CheckpointError naming what is wrong with them."""
    if not data.startswith(MAGIC):
        raise CheckpointError(where, "not a checkpoint file (no robosync checkpoint header)")
    prefix_end = len(MAGIC) + _PREFIX.size
    if len(data) < prefix_end:
        raise CheckpointError(where, f"truncated: {len(data)} bytes, the header alone has {prefix_end}")
    version, head_length, blob_length, digest = _PREFIX.unpack_from(data, len(MAGIC))
    if version != FORMAT_VERSION:
        raise CheckpointError(where, f"format version {version}, this orchestrator reads version {FORMAT_VERSION}")
    body = memoryview(data)[prefix_end:]
    if len(body) != head_length + blob_length:
        raise CheckpointError(where, f"truncated or extended: {len(data)} bytes, the header announces "
                                     f"{prefix_end + head_length + blob_length}")
    if hashlib.sha256(body).digest() != digest:
        raise CheckpointError(where, "checksum mismatch (the file is corrupted)")
    try:
        (table_length,) = struct.unpack_from("<Q", body, 0)
        sizes = json.loads(bytes(body[8:8 + table_length]))
        header = json.loads(bytes(body[8 + table_length:head_length]).decode("utf-8"))
        offsets = np.concatenate([[0], np.cumsum(sizes, dtype=np.int64)]) + head_length
        blobs = [bytes(body[offsets[i]:offsets[i + 1]]) for i in range(len(sizes))]
    except (ValueError, TypeError, struct.error) as e:
        raise CheckpointError(where, f"unreadable contents ({e})") from None

    def walk(v):
        if isinstance(v, dict):
            if "$b" in v and len(v) == 1:
                return blobs[v["$b"]]
            if "$a" in v:
                if v.get("dtype") not in _DTYPES:
                    raise CheckpointError(where, f"array of unknown dtype {v.get('dtype')!r}")
                return np.frombuffer(blobs[v["$a"]], dtype=v["dtype"]).reshape(v["shape"]).copy()
            return {k: walk(x) for k, x in v.items()}
        if isinstance(v, list):
            return [walk(x) for x in v]
        return v
    try:
        return walk(header)
    except (IndexError, KeyError, ValueError, TypeError) as e:
        raise CheckpointError(where, f"unreadable contents ({e})") from None


# ---------------------------------------------------------------- files

def _fsync_directory(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_checkpoint(directory: Path, value) -> tuple[Path, int]:
    """Write `value` as DIR/checkpoint.rsc atomically (temporary name, fsync, rename), the previous one kept
    as checkpoint.previous.rsc until the new one is complete; returns (path, size in bytes)."""
    directory = Path(directory)
    data = encode(value)
    temporary = directory / (CHECKPOINT_NAME + ".tmp")
    with open(temporary, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    final = directory / CHECKPOINT_NAME
    if final.exists():
        os.replace(final, directory / PREVIOUS_NAME)
    os.replace(temporary, final)
    _fsync_directory(directory)
    return final, len(data)


def read_checkpoint(path: Path):
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as e:
        raise CheckpointError(str(path), f"cannot read it ({e.strerror or e})") from None
    return decode(data, str(path))


def load_checkpoint(directory: Path) -> tuple[dict, Path, list[str]]:
    """The last complete checkpoint of DIR: (value, its path, notes on damaged newer ones it fell back from)."""
    directory = Path(directory)
    notes: list[str] = []
    for name in (CHECKPOINT_NAME, PREVIOUS_NAME):
        path = directory / name
        if not path.exists():
            continue
        try:
            return read_checkpoint(path), path, notes
        except CheckpointError as e:
            notes.append(str(e))
    if notes:
        raise CheckpointError(str(directory), "no complete checkpoint: " + "; ".join(notes))
    raise CheckpointError(str(directory), "no checkpoint to resume from")


# ---------------------------------------------------------------- fingerprints

def _flatten(value, prefix: str, out: dict) -> dict:
    if isinstance(value, dict):
        for k in sorted(value):
            _flatten(value[k], f"{prefix}.{k}" if prefix else str(k), out)
    elif isinstance(value, list) and value and all(isinstance(x, dict) for x in value):
        for i, x in enumerate(value):
            _flatten(x, f"{prefix}[{i}]", out)
        out[f"{prefix}.length"] = len(value)
    else:
        out[prefix] = json.loads(json.dumps(value, default=str))
    return out


IGNORED_KEYS = ("checkpoint", "recording.output_dir")   # may change between a run and its resumption


def scenario_fingerprint(raw: dict, slaves: int = 1) -> dict:
    """The scenario (its TOML table with the overrides applied) as dotted key -> value."""
    flat = _flatten(raw, "", {})
    flat = {k: v for k, v in flat.items() if not any(k == i or k.startswith(i + ".") for i in IGNORED_KEYS)}
    flat["fleet.slaves (run)"] = slaves
    return flat


_SHA_CACHE: dict[tuple, str] = {}


def file_sha256(path: Path) -> str:
    path = Path(path)
    stat = path.stat()
    key = (str(path), stat.st_mtime_ns, stat.st_size)
    if key not in _SHA_CACHE:
        digest = hashlib.sha256()
        with open(path, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                digest.update(chunk)
        _SHA_CACHE[key] = digest.hexdigest()
    return _SHA_CACHE[key]


def fmu_fingerprint(instances: dict) -> dict:
    """instance name -> {fmu (file name), guid (FMI 2 GUID / FMI 3 instantiationToken), sha256 of the archive}
    for {name: FmuDescription}."""
    return {name: {"fmu": Path(d.path).name, "guid": d.guid, "sha256": file_sha256(d.path)}
            for name, d in instances.items()}


def compare_fingerprints(saved: dict, current: dict) -> list[str]:
    """What differs between a checkpoint's fingerprints and the run's, one sentence each (empty: the same)."""
    reasons = []
    old_fmus, new_fmus = saved.get("fmus", {}), current.get("fmus", {})
    for name in sorted(set(old_fmus) | set(new_fmus)):
        old, new = old_fmus.get(name), new_fmus.get(name)
        if old is None or new is None:
            reasons.append(f"instance '{name}' {'was added' if old is None else 'was removed'}")
        elif old["guid"] != new["guid"]:
            reasons.append(f"the FMU of instance '{name}' ({new['fmu']}) changed: GUID {old['guid']} -> {new['guid']}")
        elif old["sha256"] != new["sha256"]:
            reasons.append(f"the FMU of instance '{name}' ({new['fmu']}) changed: its archive's SHA-256 differs")
    old_s, new_s = saved.get("scenario", {}), current.get("scenario", {})
    changed = [k for k in sorted(set(old_s) | set(new_s)) if old_s.get(k, "<absent>") != new_s.get(k, "<absent>")]
    for k in changed[:5]:
        reasons.append(f"the scenario changed: {k} = {_show(old_s.get(k, '<absent>'))} -> "
                       f"{_show(new_s.get(k, '<absent>'))}")
    if len(changed) > 5:
        reasons.append(f"and {len(changed) - 5} more scenario keys changed")
    return reasons


def _show(value) -> str:
    text = value if value == "<absent>" else json.dumps(value)
    return text if len(text) <= 60 else text[:57] + "..."
