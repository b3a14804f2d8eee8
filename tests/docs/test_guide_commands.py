"""Every command of the guide runs: each ```sh and ```python block of README.md and docs/*.md, as written,
in a scratch directory of its own (a copy of scenarios/, the built FMUs, the venv), so the blocks run in
parallel (pytest-xdist) and never write into the repository. Conventions: tests/docs/guide_blocks.py."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys

import pytest

from tests.docs.guide_blocks import DATA, NOT_RUN, NOT_RUN_NOTE, ROOT, RUN, all_blocks, checked_script, commands

BLOCKS = all_blocks()
RUNNABLE = [b for b in BLOCKS if b.language in RUN]
LINKED = (".venv", "robots", "examples", "docs", "mkdocs.yml")   # read only; scenarios/ is copied, fmus/dist/ links


@pytest.fixture
def sandbox(tmp_path):
    """A working directory that looks like the repository to the guide's commands."""
    missing = [p for p in ("fmus/dist/fmi2/Flex1SlavePlant.fmu", "fmus/dist/fmi3/Flex1SlavePlant.fmu",
                           "build/native/libstepper.so") if not (ROOT / p).is_file()]
    if missing:
        pytest.fail(f"{', '.join(missing)} missing: run `make fmus native` first")
    work = tmp_path / "work"
    work.mkdir()
    shutil.copytree(ROOT / "scenarios", work / "scenarios")
    for name in LINKED:
        (work / name).symlink_to(ROOT / name)
    for entry in (ROOT / "fmus").iterdir():          # fmus/dist/<version>/ of its own: FMUs built by a
        if entry.name != "dist":                     # command land in the sandbox, the built ones are linked
            (work / "fmus" / entry.name).parent.mkdir(exist_ok=True)
            (work / "fmus" / entry.name).symlink_to(entry)
    for archive in (ROOT / "fmus" / "dist").glob("*/*.fmu"):
        target = work / "fmus" / "dist" / archive.parent.name / archive.name
        target.parent.mkdir(parents=True, exist_ok=True)
        target.symlink_to(archive)
    return work


def _environment(work) -> dict:
    env = dict(os.environ, MPLBACKEND="Agg", HOME=str(work.parent), PYTHONPATH=str(ROOT))
    env["PATH"] = f"{ROOT / '.venv' / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    return env


@pytest.mark.parametrize("block", RUNNABLE, ids=[b.id for b in RUNNABLE])
def test_guide_block_runs(block, sandbox):
    if "unshare --net" in block.text:             # as tests/can/: skipped where no network namespace can be made
        sys.path.insert(0, str(ROOT / "tests" / "can"))
        try:
            from test_can_udp_namespace import _namespace_problem
        finally:
            sys.path.remove(str(ROOT / "tests" / "can"))
        problem = _namespace_problem()
        if problem:
            pytest.skip(problem)
    if block.language == "sh":
        argv = ["bash", "--noprofile", "--norc", "-c", checked_script(block)]
    else:
        argv = [sys.executable, "-c", block.text]
    proc = subprocess.run(argv, cwd=sandbox, env=_environment(sandbox), capture_output=True, text=True,
                          timeout=900)
    assert proc.returncode == 0, f"{block.id}:\n{block.text}\nstdout:\n{proc.stdout[-3000:]}\nstderr:\n{proc.stderr[-3000:]}"


def test_every_block_has_a_known_language_and_the_unrun_ones_say_why():
    allowed = RUN + NOT_RUN + DATA
    bad = [f"{b.id}: ```{b.language or '(no language)'}" for b in BLOCKS if b.language not in allowed]
    assert not bad, f"fenced blocks must be one of {allowed} (tests/docs/guide_blocks.py): {bad}"
    silent = [b.id for b in BLOCKS if b.language in NOT_RUN and not b.text.startswith(NOT_RUN_NOTE)]
    assert not silent, f"a console block (not run) must start with '{NOT_RUN_NOTE} <reason>': {silent}"


def test_the_guide_runs_commands_and_the_block_reader_sees_them():
    """Not vacuous: the README's tour and a run on every task page are among the blocks run."""
    readme = [b for b in RUNNABLE if b.file.name == "README.md"]
    assert readme and any("orchestrator run" in c for b in readme for c, _ in commands(b))
    pages = {b.file.name for b in RUNNABLE}
    assert {"getting-started.md", "running.md", "papers.md", "can-and-hil.md", "other-tools.md",
            "python-api.md"} <= pages


def test_a_failing_command_fails_its_block(tmp_path):
    """The checked script stops at a command whose exit status is not the one written."""
    from tests.docs.guide_blocks import Block
    block = Block(ROOT / "README.md", 1, "sh", "true\nfalse   # exit 1\nfalse\necho never\n")
    proc = subprocess.run(["bash", "--noprofile", "--norc", "-c", checked_script(block)], cwd=tmp_path,
                          capture_output=True, text=True)
    assert proc.returncode == 97 and "never" not in proc.stdout
    assert "gave exit 1 (expected 0): false" in proc.stderr


def test_toml_blocks_are_toml_and_the_example_scenario_validates(sandbox):
    import tomllib
    tomls = [b for b in BLOCKS if b.language == "toml"]
    assert tomls
    for block in tomls:
        tomllib.loads(block.text)
    example = next(b for b in tomls if b.file.name == "scenario-reference.md")
    (sandbox / "scenarios" / "example.toml").write_text(example.text)
    proc = subprocess.run(["orchestrator", "validate", "scenarios/example.toml"], cwd=sandbox,
                          env=_environment(sandbox), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
