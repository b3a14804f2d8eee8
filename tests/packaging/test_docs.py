"""`make docs`: the guide and the API reference build as one site without a warning; a broken link, a
broken anchor or a broken API reference fails the build (mkdocs --strict, docs/build_api.py)."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import types

from tests.conftest import ROOT


def _build(config, site, cwd) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file", str(config),
                           "--site-dir", str(site)], capture_output=True, text=True, timeout=300, cwd=cwd,
                          env=dict(os.environ, NO_MKDOCS_2_WARNING="1"))


def test_make_docs_builds_the_guide_and_every_public_module_without_warnings(tmp_path):
    proc = _build(ROOT / "mkdocs.yml", tmp_path / "site", tmp_path)
    assert proc.returncode == 0 and "WARNING" not in proc.stderr, proc.stderr
    site = tmp_path / "site"
    pages = {p.relative_to(site).as_posix() for p in site.rglob("*.html")}
    assert {"index.html", "getting-started.html", "scenario-reference.html", "api/orchestrator.html",
            "api/testing.html", "api/pytest_plugin.html", "api/execution.html", "api/can.html",
            "cft4_surrogate.html", "cft4_flex.html", "encoder_quantization.html"} <= pages
    testing = (site / "api" / "testing.html").read_text()
    assert 'id="orchestrator.testing.assert_coordinated"' in testing and 'id="orchestrator.testing.CanDropout"' in testing
    reference = (site / "scenario-reference.html").read_text()
    assert "<!-- generated" not in reference and "<code>stop_time</code>" in reference and "wake_margin" in reference
    assert not any("fleet" in p for p in pages if p.startswith("api/"))          # not a public module


def test_a_broken_link_or_anchor_fails_the_build(tmp_path):
    shutil.copytree(ROOT / "docs", tmp_path / "docs")
    shutil.copy(ROOT / "mkdocs.yml", tmp_path / "mkdocs.yml")
    index = tmp_path / "docs" / "index.md"
    index.write_text(index.read_text() + "\n[a](papers.md#no-such-section) and [b](no-such-page.md)\n")
    proc = _build(tmp_path / "mkdocs.yml", tmp_path / "site", tmp_path)
    assert proc.returncode != 0
    assert "no-such-page.md" in proc.stderr and "no-such-section" in proc.stderr


def test_the_reference_check_reports_broken_references_and_missing_names():
    sys.path.insert(0, str(ROOT / "docs"))
    try:
        import build_api
    finally:
        sys.path.remove(str(ROOT / "docs"))
    import orchestrator.testing
    module = types.ModuleType("orchestrator.example")

    def helper():
        """Uses `orchestrator.testing.simulate`, `orchestrator.testing.no_such_helper`, `orchestrator.fleet`."""
    module.helper, module.__all__ = helper, ["helper", "missing"]
    problems = build_api.check([module, orchestrator.testing])
    assert "orchestrator.example.__all__: 'missing' is not defined" in problems
    assert "orchestrator.example.helper: broken reference `orchestrator.testing.no_such_helper`" in problems
    assert "orchestrator.example.helper: broken reference `orchestrator.fleet`" in problems
    assert not any("`orchestrator.testing.simulate`" in p for p in problems)
    assert build_api.check([types.ModuleType("orchestrator.bare")]) == ["orchestrator.bare: no __all__ "
                                                                        "(the public names must be listed)"]
    assert build_api.api_problems() == []
