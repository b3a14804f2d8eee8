"""Fault studies: `orchestrator sweep --grid can.route.<route>.<key>=...` over drop x latency writes sweep.csv and
the heat map of the ultimate coordination error; each cell is the run of the scenario with those keys written
into its [can] route (checked against such a run made here without the sweep)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from orchestrator.cli import main
from orchestrator.execution import run_scenario
from orchestrator.scenario import load_scenario
from orchestrator.sweep import heatmap_cells, parse_grid, read_table, run_sweep

ROOT = Path(__file__).resolve().parents[2]
STOP = 1.0


@pytest.fixture
def flex1_can(tmp_path):
    for name in ("Flex1MasterRobot", "Flex1SlavePlant", "Flex1SlaveController"):
        if not (ROOT / "fmus" / "dist" / "fmi2" / f"{name}.fmu").is_file():
            pytest.fail(f"fmus/dist/fmi2/{name}.fmu is missing: run `make fmus` first")
    text = (ROOT / "scenarios" / "flex1_can.toml").read_text(encoding="utf-8")
    path = tmp_path / "flex1_can.toml"
    path.write_text(text.replace('fmu = "../fmus/', f'fmu = "{(ROOT / "fmus").as_posix()}/'), encoding="utf-8")
    return path


def edited_run(path: Path, tmp_path: Path, keys: str) -> float:
    text = path.read_text(encoding="utf-8").replace('name = "master_encoders"', f'name = "master_encoders"\n{keys}', 1)
    edited = tmp_path / "edited.toml"
    edited.write_text(text, encoding="utf-8")
    scenario = load_scenario(edited)
    scenario.stop_time = STOP
    scenario.write_csv = scenario.write_plots = False
    result, _, summary = run_scenario(scenario, tmp_path / "edited")
    assert result.completed, result.error
    return summary["metrics"]["joints"][0]["max_abs_error_last_half"]


def test_a_sweep_over_drop_and_latency_writes_its_heat_map(flex1_can, tmp_path):
    axes = [parse_grid("can.route.master_encoders.drop=0,0.5"),
            parse_grid("can.route.master_encoders.latency=0:0.004:2")]
    result = run_sweep(flex1_can, axes, tmp_path / "sweep", workers=1, stop_time=STOP, write_csv=False)
    png = result.heatmap_path.read_bytes()
    assert result.heatmap_path.name == "heatmap.png" and png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000
    rows = read_table(result.csv_path)
    assert [r["status"] for r in rows] == ["ok"] * 4
    assert [(r["can.route.master_encoders.drop"], r["can.route.master_encoders.latency"]) for r in rows] == \
        [(0.0, 0.0), (0.0, 0.004), (0.5, 0.0), (0.5, 0.004)]
    worst = rows[3]
    assert worst["max_abs_error_last_half[1]"] == edited_run(flex1_can, tmp_path, "drop = 0.5\nlatency = 0.004")
    values, states = heatmap_cells(rows, axes[0], axes[1])
    assert values.shape == (2, 2) and np.all(np.isfinite(values))
    assert values[1, 1] == worst["max_abs_error_last_half[1]"]          # y = latency 0.004, x = drop 0.5
    assert len({r["max_abs_error_last_half[1]"] for r in rows}) == 4    # every cell a different run


def test_a_sweep_naming_an_unknown_route_is_refused(flex1_can, tmp_path, capsys):
    code = main(["sweep", str(flex1_can), "--grid", "can.route.no_such_route.drop=0,0.1", "--output",
                 str(tmp_path / "bad"), "--stop-time", "0.01"])
    err = capsys.readouterr().err
    assert code != 0 and "--grid can.route.no_such_route.drop=0" in err, err
    assert "no element named 'no_such_route' in can.route (names: master_encoders" in err and "Traceback" not in err, err


def test_a_fleet_sweep_sets_one_slaves_faults(tmp_path):
    """`--grid can.route.master_encoders.slave.3.drop=...` on scenarios/flex1_can_fleet.toml reaches slave 3's
    receiving end of the master broadcast only."""
    from orchestrator.execution import prepare
    from orchestrator.fleet import expand_fleet
    from orchestrator.sweep import RunRequest, load_for_run
    text = (ROOT / "scenarios" / "flex1_can_fleet.toml").read_text(encoding="utf-8")
    path = tmp_path / "fleet.toml"
    path.write_text(text.replace('fmu = "../fmus/', f'fmu = "{(ROOT / "fmus").as_posix()}/'), encoding="utf-8")
    request = RunRequest(0, str(path), {"can.route.master_encoders.slave.3.drop": 0.5,
                                        "can.route.slave_encoders.latency": 0.001}, (), str(tmp_path / "run"))
    scenario = load_for_run(request)
    prepare(scenario)                       # valid; prepare expands a copy, expand_fleet gives one to look at
    routes = {r["name"]: r for r in expand_fleet(scenario).extra_sections["can"]["route"]}
    assert routes["master_encoders3"]["receive_faults"] == {"drop": 0.5, "seed": 33}
    assert all("receive_faults" not in routes[f"master_encoders{k}"] for k in (1, 2, 4))
    # the route's latency for every slave, except slave 4 whose own [can.route.slave.4] table wins
    assert [routes[f"slave_encoders{k}"]["latency"] for k in range(1, 5)] == [0.001, 0.001, 0.001, 0.0005]
