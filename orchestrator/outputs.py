"""The results directory of a run: checked before the run, written through a staging directory.

A run writes every file into `DIR/.orchestrator-staging-XXXX/` and, when it has ended (completed,
terminated or failed), moves them into DIR: the previous run's files (those its summary.json lists) are
replaced, a file of the previous run this run did not write is removed (so DIR describes one run), and
nothing else in DIR is touched. Until that swap the previous results stay complete, so a run stopped
before it ends (validation error, Ctrl-C, a crash) leaves DIR as it was.

DIR is refused before the run when it is a file, cannot be created or written, or when a file this
run may write (RUN_FILES) already exists there without being listed by the previous run's summary.json
(someone else's file). Other files in DIR are never touched.
"""
from __future__ import annotations

import errno
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

from .errors import OutputError

STAGING_PREFIX = ".orchestrator-staging-"
WORK_NAME = STAGING_PREFIX + "checkpointed"     # the staging directory of a checkpointed run (fixed name)
SUMMARY = "summary.json"
# every name a run may write (plots: orchestrator/plots.py; binary formats: recorder.py)
RUN_FILES = ("results.csv", "results.partial.csv", "summary.json", "fmu.log", "positions.png", "error.png",
             "torque.png", "estimation_errors.png", "results.parquet", "results.partial.parquet",
             "results.h5", "results.partial.h5", "results.mat", "results.partial.mat")


def os_error_reason(error: OSError) -> str:
    if error.errno == errno.ENAMETOOLONG:
        return "the name is too long for the file system"
    if error.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        return "permission denied (not writable)"
    if error.errno in (errno.ENOTDIR, errno.EEXIST):
        return "a part of the path is a file, not a directory"
    return error.strerror or str(error)


class ResultsDirectory:
    def __init__(self, directory: Path, option: str = "results directory"):
        self.directory = Path(directory)
        self.option = option
        self.staging: Path | None = None
        self.previous_files: set[str] = set()

    def _error(self, reason: str) -> OutputError:
        return OutputError(f"{self.option} {self.directory}: {reason}")

    def open(self, work: bool = False, resume: bool = False) -> Path:
        """Check DIR, create it if needed, and return a fresh staging directory inside it. work=True: the fixed
        WORK_NAME of a checkpointed run (an interrupted or killed run leaves it for `orchestrator resume`),
        fresh, or as it was left with resume=True."""
        directory = self.directory
        try:
            if directory.exists() and not directory.is_dir():
                raise self._error("is a file, not a directory")
            directory.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise self._error(f"cannot create it: {os_error_reason(e)}") from None
        if not os.access(directory, os.W_OK | os.X_OK):
            raise self._error("permission denied (not writable)")
        self.previous_files = self._previous_run_files()
        if work:
            staging = directory / WORK_NAME
            if resume:
                if not staging.is_dir():
                    raise self._error(f"no interrupted run to resume ({WORK_NAME} is missing)")
            else:
                shutil.rmtree(staging, ignore_errors=True)
                try:
                    staging.mkdir()
                except OSError as e:
                    raise self._error(f"cannot write there: {os_error_reason(e)}") from None
            self.staging = staging
            return staging
        try:
            self.staging = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=directory))
        except OSError as e:
            raise self._error(f"cannot write there: {os_error_reason(e)}") from None
        return self.staging

    def _previous_run_files(self) -> set[str]:
        entries = {p.name for p in self.directory.iterdir() if not p.name.startswith(STAGING_PREFIX)}
        if not entries:
            return set()
        summary = self._read_summary()
        if summary is None:                    # no run of ours here: its files are someone else's
            summary = {}
        listed = set(summary.get("files") or ())
        if summary and not listed:             # summaries before "files": the files they name
            listed = {SUMMARY, *(summary.get("plots") or ())}
            if summary.get("results_csv"):
                listed.add(summary["results_csv"])
        foreign = sorted((entries - listed) & set(RUN_FILES))
        if foreign:
            raise self._error(f"holds '{foreign[0]}', which the previous run did not write: not overwriting "
                              f"it (move it or choose another directory)")
        return listed & entries

    def _read_summary(self) -> dict | None:
        try:
            data = json.loads((self.directory / SUMMARY).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        if isinstance(data, dict) and "status" in data and "scenario" in data:
            return data
        return None

    def commit(self) -> list[str]:
        """Move the staged files into DIR (summary.json last), drop the previous run's others; returns the names."""
        assert self.staging is not None
        names = sorted(p.name for p in self.staging.iterdir())
        ordered = [n for n in names if n != SUMMARY] + ([SUMMARY] if SUMMARY in names else [])
        kept = []
        try:
            for name in ordered:
                target = self.directory / name
                if (target.exists() or target.is_symlink()) and name not in self.previous_files:
                    kept.append(name)            # someone else's file of that name: never overwritten
                    continue
                os.replace(self.staging / name, target)
            for name in sorted(self.previous_files - set(names)):
                target = self.directory / name
                if target.is_file() or target.is_symlink():
                    target.unlink()
        except OSError as e:
            raise self._error(f"cannot move the results into it: {os_error_reason(e)} "
                              f"(they are in {self.staging})") from None
        if kept:
            sys.stderr.write(f"orchestrator: warning: {', '.join(kept)} not written into {self.directory} "
                             f"(a file of that name is not from the previous run): left in {self.staging}\n")
        else:
            self.staging.rmdir()
        self.staging = None
        return [n for n in names if n not in kept]

    def keep_for_resume(self, summary: dict) -> None:
        """An interrupted checkpointed run: its working directory stays for `orchestrator resume`; DIR gets its
        summary.json (status interrupted), listing the previous run's files so they stay DIR's own."""
        listed = sorted(self.previous_files | {SUMMARY})
        data = {**summary, "files": listed}
        temporary = self.directory / (SUMMARY + ".tmp")
        temporary.write_text(json.dumps(data, indent=2, default=lambda v: v.item() if hasattr(v, "item") else str(v))
                             + "\n", encoding="utf-8")
        os.replace(temporary, self.directory / SUMMARY)
        self.staging = None

    def abandon(self) -> None:
        """Remove the staging directory (the run did not end normally); DIR keeps the previous results."""
        if self.staging is not None:
            shutil.rmtree(self.staging, ignore_errors=True)
            self.staging = None
