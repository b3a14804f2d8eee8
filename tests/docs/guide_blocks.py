"""The fenced code blocks of the guide (README.md and docs/*.md) and their conventions.

- ```sh      commands that the tests run (tests/docs/test_guide_commands.py), one per line (a trailing `\\`
             continues it); a trailing `# exit N` comment is the exit status the command must give (else 0);
- ```python  Python that the tests run the same way;
- ```console commands the tests do not run; the first line says why: `# not run by the tests: <reason>`;
- ```toml, ```text  files and output, not run.
Any other tag (bash, shell, an untagged fence) is refused, so that no command escapes both kinds.
"""
from __future__ import annotations

import dataclasses
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RUN = ("sh", "python")
NOT_RUN = ("console",)
DATA = ("toml", "text")
NOT_RUN_NOTE = "# not run by the tests:"
_FENCE = re.compile(r"^(\s*)```(.*)$")
_EXIT = re.compile(r"\s#\s*exit (\d+)\b")


@dataclasses.dataclass(frozen=True)
class Block:
    file: Path
    line: int           # of the opening fence, 1-based
    language: str
    text: str

    @property
    def id(self) -> str:
        return f"{self.file.relative_to(ROOT).as_posix()}:{self.line}"


def guide_files() -> list[Path]:
    return [ROOT / "README.md"] + sorted((ROOT / "docs").glob("*.md"))


def blocks(path: Path) -> list[Block]:
    out, lines, i = [], path.read_text(encoding="utf-8").splitlines(), 0
    while i < len(lines):
        match = _FENCE.match(lines[i])
        if not match:
            i += 1
            continue
        indent, language, start = match.group(1), match.group(2).strip(), i
        body = []
        i += 1
        while i < len(lines) and lines[i].strip() != "```":
            body.append(lines[i][len(indent):] if lines[i].startswith(indent) else lines[i])
            i += 1
        out.append(Block(path, start + 1, language, "\n".join(body) + "\n"))
        i += 1
    return out


def all_blocks() -> list[Block]:
    return [b for path in guide_files() for b in blocks(path)]


def commands(block: Block) -> list[tuple[str, int]]:
    """(command, expected exit status) of a sh block, continuation lines joined, comments and blanks left out."""
    out, pending = [], ""
    for line in block.text.splitlines():
        if pending:
            line = pending + "\n" + line
            pending = ""
        if line.rstrip().endswith("\\"):
            pending = line
            continue
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        expected = _EXIT.search(line)
        out.append((line, int(expected.group(1)) if expected else 0))
    return out


def checked_script(block: Block) -> str:
    """The sh block as a bash script that stops at the first command whose exit status is not the expected one."""
    parts = ["set -o pipefail"]
    for command, expected in commands(block):
        quoted = command.replace("'", "'\\''")
        parts.append(f"{command}\n__rc=$?\nif [ \"$__rc\" != {expected} ]; then "
                     f"echo 'guide command gave exit '\"$__rc\"' (expected {expected}): {quoted}' >&2; exit 97; fi")
    return "\n".join(parts) + "\n"
