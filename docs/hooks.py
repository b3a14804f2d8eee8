"""mkdocs hooks of `make docs` (mkdocs.yml): the generated scenario file reference and the API checks.

- `docs/scenario-reference.md`: the markers `<!-- generated: scenario -->` and `<!-- generated: can -->` are
  replaced by the key tables of `docs/gen_reference.py` (from the schema code; a drift fails the build),
  `<!-- generated: scenarios -->` (docs/running.md) by the table of the shipped scenarios;
- the API reference: every module of `build_api.MODULES` has its page `docs/api/<name>.md`, and
  `build_api.check` (missing `__all__` names, broken backticked `orchestrator.x` references) finds nothing.
"""
from __future__ import annotations

import sys
from pathlib import Path

from mkdocs.exceptions import PluginError

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
for path in (str(ROOT), str(DOCS)):
    if path not in sys.path:
        sys.path.insert(0, path)

import build_api        # noqa: E402  (docs/ on the path first)
import gen_reference    # noqa: E402

MARKERS = {"<!-- generated: scenario -->": gen_reference.scenario_markdown,
           "<!-- generated: can -->": gen_reference.can_markdown,
           "<!-- generated: lsbus -->": gen_reference.lsbus_markdown,
           "<!-- generated: scenarios -->": gen_reference.scenarios_markdown}


def api_page(module: str) -> str:
    """docs/api/<page>.md of a module: `orchestrator` -> orchestrator.md, `orchestrator.can` -> can.md."""
    return "api/" + (module.rpartition(".")[2] if "." in module else module) + ".md"


def on_config(config):
    problems = build_api.api_problems()
    pages = {p.relative_to(DOCS).as_posix() for p in (DOCS / "api").glob("*.md")}
    expected = {api_page(m) for m in build_api.MODULES}
    problems += [f"no API page {p} for its module" for p in sorted(expected - pages)]
    problems += [f"API page {p} documents no module of build_api.MODULES" for p in sorted(pages - expected)]
    if problems:
        raise PluginError("API reference: " + "; ".join(problems))
    return config


def on_page_markdown(markdown, page, config, files):
    for marker, generate in MARKERS.items():
        if marker in markdown:
            try:
                markdown = markdown.replace(marker, generate())
            except gen_reference.ReferenceDrift as e:
                raise PluginError(str(e)) from None
    return markdown
