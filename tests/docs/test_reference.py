"""The scenario file reference (docs/gen_reference.py) against the code: its drift checks fire, and what
it documents is what the loader does (defaults checked by loading, independent of the tracing)."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

from tests.docs.guide_blocks import ROOT

sys.path.insert(0, str(ROOT / "docs"))
import gen_reference  # noqa: E402
sys.path.remove(str(ROOT / "docs"))


def test_the_reference_is_generated_without_drift():
    text = gen_reference.scenario_markdown() + gen_reference.can_markdown()
    for key in ("`stop_time`", "`step_multiple`", "`interval`", "`formats`", "`slaves`", "`wake_margin`",
                "`frame_id`", "`fault_flag`"):
        assert key in text


def test_a_key_the_code_reads_but_the_docstring_omits_is_drift(monkeypatch):
    from orchestrator import scenario
    monkeypatch.setattr(scenario, "__doc__", scenario.__doc__.replace(
        "    start_time = 0.0             # s\n", ""))
    with pytest.raises(gen_reference.ReferenceDrift, match="algorithm: key 'start_time' is read but not documented"):
        gen_reference.scenario_sections()


def test_a_wrong_default_or_an_unknown_key_is_drift(monkeypatch):
    from orchestrator import scenario
    from orchestrator.can import config
    monkeypatch.setattr(scenario, "__doc__", scenario.__doc__.replace('    csv = true ', '    csv = false'))
    with pytest.raises(gen_reference.ReferenceDrift, match="recording.csv: documented default false"):
        gen_reference.scenario_sections()
    monkeypatch.setattr(config, "__doc__", config.__doc__ + "\n    [can]\n    no_such_key = 1\n")
    with pytest.raises(gen_reference.ReferenceDrift, match="'no_such_key' is documented but not in the code"):
        gen_reference.can_sections()


def test_documented_literal_defaults_are_what_loading_gives(tmp_path):
    """Load a minimal scenario and compare the Scenario's fields with the literal defaults of the page."""
    from orchestrator.scenario import load_scenario
    file = tmp_path / "minimal.toml"
    file.write_text('[algorithm]\nstop_time = 1.0\n[instances.a]\nfmu = "a.fmu"\n')
    loaded = load_scenario(file)
    fields = {("algorithm", "kind"): loaded.algorithm, ("algorithm", "start_time"): loaded.start_time,
              ("recording", "csv"): loaded.write_csv, ("recording", "plots"): loaded.write_plots,
              ("recording", "formats"): loaded.formats, ("metrics", "error"): loaded.error_signal,
              ("metrics", "torque"): loaded.torque_signal, ("plots", "positions"): loaded.plot_positions,
              ("instances.<name>", "step_multiple"): loaded.instances["a"].step_multiple,
              ("instances.<name>", "parameters"): loaded.instances["a"].parameters,
              ("fleet", "slaves"): loaded.fleet.slaves, ("fleet", "replicate"): list(loaded.fleet.replicate),
              ("", "description"): loaded.description}
    sections = gen_reference.scenario_sections()
    for (section, key), value in fields.items():
        documented = sections[section].keys[key].value
        assert gen_reference._literal(documented) == value, (section, key, documented, value)
    assert loaded.name == "minimal"                    # <the file name without .toml>
    assert loaded.step is None and loaded.record is None and loaded.record_interval is None   # computed later


def test_documented_can_defaults_are_what_parsing_gives():
    from orchestrator.can import config
    parsed = config.parse({"route": [{"name": "r", "frame_id": 0x101, "sources": ["m.count[1]"],
                                      "destinations": ["c.q_m[1]"], "scale": [0.001]}]}, 0.0005)
    sections = gen_reference.can_sections()
    for key in ("interface", "channel", "fd", "mode", "log", "barrier", "barrier_id", "barrier_timeout", "auth",
                "wake_margin"):
        assert gen_reference._literal(sections["can"].keys[key].value) == getattr(parsed, key), key
    route = parsed.routes[0]
    for key in ("encoding", "recovery_frames", "fault_flag", "broadcast_of"):
        assert gen_reference._literal(sections["can.route"].keys[key].value) == getattr(route, key), key
    for key in ("latency", "jitter", "drop", "duplicate", "reorder", "corrupt", "seed"):
        assert gen_reference._literal(sections["can.route"].keys[key].value) == getattr(route.faults, key), key
    assert route.extended is False and route.fd is False          # <frame_id > 0x7FF>, <[can].fd>
