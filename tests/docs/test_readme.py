"""README.md is the front door: under 120 lines, the two commands near the top, every link resolves."""
from __future__ import annotations

import re

from tests.docs.guide_blocks import ROOT

README = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()


def test_readme_is_short_and_starts_with_the_two_commands():
    assert len(README) < 120, f"README.md has {len(README)} lines (the guide in docs/ holds the rest)"
    top = "\n".join(README[:30])
    assert re.search(r"^make run\b", top, re.M) and re.search(r"^make test\b", top, re.M)


def test_readme_links_point_at_existing_files():
    links = re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", "\n".join(README))
    assert links, "the README links into docs/"
    missing = [link for link in links if "://" not in link and not (ROOT / link).is_file()]
    assert not missing, missing
    assert any(link.startswith("docs/") for link in links)
