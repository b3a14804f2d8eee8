"""`make docs`: the API reference builds without a warning, and its reference check does find broken ones."""
from __future__ import annotations

import subprocess
import sys
import types

from tests.conftest import ROOT


def test_make_docs_builds_every_public_module_without_warnings(tmp_path):
    proc = subprocess.run([sys.executable, str(ROOT / "docs" / "build_api.py"), str(tmp_path / "docs")],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    pages = {p.relative_to(tmp_path / "docs").as_posix() for p in (tmp_path / "docs").rglob("*.html")}
    assert {"orchestrator.html", "orchestrator/testing.html", "orchestrator/pytest_plugin.html",
            "orchestrator/execution.html", "orchestrator/can.html"} <= pages
    testing = (tmp_path / "docs" / "orchestrator" / "testing.html").read_text()
    assert 'id="assert_coordinated"' in testing and 'id="CanDropout"' in testing
    top = (tmp_path / "docs" / "orchestrator.html").read_text()
    assert 'href="orchestrator/testing.html"' in top and 'href="#simulate"' in top    # references became links
    assert "fleet.html" not in str(pages)                              # not a public module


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
