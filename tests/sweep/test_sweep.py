"""Sweeps on Dask (`orchestrator sweep`): the grid, the table, the heat map, failures as rows.

Independent facts: the same runs done one by one in this process (the table must match exactly); the §7
linear analysis of lambda(s) (orchestrator.tuning, tested against (30) and the sampled FMU in tests/tuning):
inside the stable range the ultimate error is amplitude * |D(j)/lambda(j)|, falling as k0 rises; beyond the
stability limit in k0 the runs diverge.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from orchestrator.errors import ScenarioError, ValidationError
from orchestrator.sweep import (DIVERGED, FAILED, OK, GridAxis, combinations, heatmap_cells, parse_grid,
                                plan_requests, predicted_k0_limits, read_table, run_one, run_sweep)
from orchestrator.tuning import FlexGains, flex_k0_stability_limit, flex_lambda, flex_ultimate_amplitude

ROOT = Path(__file__).resolve().parents[2]
FLEX1 = ROOT / "scenarios" / "flex1.toml"
PAPER = FlexGains.from_parameters({})
K0_GRID = "controller.k0=20:110:10"              # 20, 30, ..., 110: both sides of the limit (85.5)
NO_LIMIT = ("controller.tau_max[1]=0",)           # the linear design: the torque limit would bound the runs beyond
AMPLITUDE_GRID = "master.q_d_amplitude=0.25,0.5"
STOP_TIME = 40.0          # 40 s, not the scenario's 30 s: the slowest mode of lambda(s) (Re = -0.26) then
                          # leaves < 6 % of the predicted amplitude in the last half, for both amplitudes


@pytest.fixture(scope="module")
def flex1_fmus():
    for name in ("Flex1MasterRobot", "Flex1SlavePlant", "Flex1SlaveController"):
        if not (ROOT / "fmus" / "dist" / "fmi2" / f"{name}.fmu").is_file():
            pytest.fail(f"fmus/dist/fmi2/{name}.fmu is missing: run `make fmus` first")
    return FLEX1


# ---------------------------------------------------------------- grid syntax

def test_range_and_list_axes():
    axis = parse_grid("controller.k0=40:80:9")
    assert axis.reference == "controller.k0"
    assert axis.values == (40.0, 45.0, 50.0, 55.0, 60.0, 65.0, 70.0, 75.0, 80.0)
    assert parse_grid("controller.mu2=5,50").values == (5, 50)
    assert parse_grid("controller.observer_held_torque=true,false").values == (True, False)
    grid = combinations([GridAxis("a.x", (1, 2)), GridAxis("b.y", (3, 4, 5))])
    assert grid == [{"a.x": a, "b.y": b} for a in (1, 2) for b in (3, 4, 5)]


@pytest.mark.parametrize("text, reason", [
    ("k0=1:2:3", "expected instance.variable"),
    ("controller.k0", "expected instance.variable"),
    ("controller.k0=1:2:0", "integer >= 1"),
    ("controller.k0=1:2:2.5", "integer >= 1"),
    ("controller.k0=1:2:1", "a == b"),
    ("controller.k0=5,x", "not a number"),
    ("controller.k0=5,5", "listed twice"),
    ("controller.k0=", "no values"),
])
def test_bad_grids_are_named(text, reason):
    with pytest.raises(ScenarioError, match=reason) as info:
        parse_grid(text)
    assert "--grid" in str(info.value)


# ---------------------------------------------------------------- the 20-run sweep

@pytest.fixture(scope="module")
def sweep20(flex1_fmus, tmp_path_factory):
    axes = [parse_grid(K0_GRID), parse_grid(AMPLITUDE_GRID)]
    directory = tmp_path_factory.mktemp("sweep20")
    result = run_sweep(flex1_fmus, axes, directory, overrides=NO_LIMIT, stop_time=STOP_TIME,
                       write_csv=False)   # 2 local workers
    return result, directory


def test_sweep_table_matches_the_runs_done_one_by_one(sweep20, tmp_path):
    result, directory = sweep20
    table = read_table(directory / "sweep.csv")
    assert len(table) == 20 and [r["run"] for r in table] == list(range(20))
    axes = [parse_grid(K0_GRID), parse_grid(AMPLITUDE_GRID)]
    for request in plan_requests(FLEX1, axes, tmp_path, NO_LIMIT, stop_time=STOP_TIME, write_csv=False):
        alone = run_one(request)                                     # in this process, no Dask
        row = table[request.index]
        assert row["controller.k0"] == request.parameters["controller.k0"]
        assert row["master.q_d_amplitude"] == request.parameters["master.q_d_amplitude"]
        assert row["status"] == alone["status"] and (row["error"] or "") == alone["error"]
        metric_keys = [k for k in alone if "[" in k]
        assert metric_keys and {k for k in row if "[" in k} == set(metric_keys)
        for key in metric_keys:
            assert row[key] == alone[key] or (np.isnan(row[key]) and np.isnan(alone[key])), (request.index, key)


def _settled(k0: float) -> bool:
    """The slowest mode of lambda(s) has decayed by e^-3 over the first half of the run."""
    return np.max(np.roots(flex_lambda(PAPER.with_k0(k0))).real) * STOP_TIME / 2 < -3.0


def test_sweep_shows_the_k0_effect_tune_predicts(sweep20):
    result, _ = sweep20
    limit = flex_k0_stability_limit(PAPER)
    for amplitude in (0.25, 0.5):
        rows = sorted((r for r in result.rows if r["master.q_d_amplitude"] == amplitude),
                      key=lambda r: r["controller.k0"])
        stable = [r for r in rows if r["controller.k0"] < limit]
        unstable = [r for r in rows if r["controller.k0"] > limit]
        assert len(stable) == 7 and len(unstable) == 3
        assert all(r["status"] == OK for r in stable), [(r["controller.k0"], r["error"]) for r in stable]
        assert all(r["status"] == DIVERGED for r in unstable), [(r["controller.k0"], r["status"]) for r in unstable]
        settled = [r for r in stable if _settled(r["controller.k0"])]
        assert len(settled) >= 5
        errors = [r["max_abs_error_last_half[1]"] for r in settled]
        assert all(b < a for a, b in zip(errors, errors[1:])), errors          # falls as k0 rises
        for r, measured in zip(settled, errors):
            predicted = flex_ultimate_amplitude(PAPER.with_k0(r["controller.k0"]), amplitude=amplitude)
            assert 0.97 * predicted < measured < 1.10 * predicted, (r["controller.k0"], measured, predicted)


def test_heatmap_marks_the_diverged_runs(sweep20):
    result, directory = sweep20
    png = directory / "heatmap.png"
    assert result.heatmap_path == png and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    import matplotlib.image
    height, width = matplotlib.image.imread(png).shape[:2]
    assert width > 400 and height > 200
    axes = [parse_grid(K0_GRID), parse_grid(AMPLITUDE_GRID)]
    values, states = heatmap_cells(result.rows, axes[0], axes[1])
    limit = flex_k0_stability_limit(PAPER)
    assert predicted_k0_limits(FLEX1, axes) == {"controller.k0": pytest.approx(limit, rel=1e-12)}   # the dashed line
    for i in range(2):
        for j, k0 in enumerate(axes[0].values):
            assert states[i][j] == (DIVERGED if k0 > limit else OK)
            assert np.isfinite(values[i, j]) == (k0 < limit)


# ---------------------------------------------------------------- failures, an existing cluster, the CLI

def test_a_failing_run_is_a_row_with_its_error(flex1_fmus, tmp_path):
    requests = plan_requests(flex1_fmus, [GridAxis("slave.M", (-1.0, 0.4))], tmp_path, stop_time=0.05,
                             write_csv=False)
    bad, good = (run_one(r) for r in requests)
    assert bad["status"] == FAILED and "M = -1 rejected" in bad["error"]
    assert good["status"] == OK and good["error"] == ""


def test_unknown_parameter_is_refused_before_any_run(flex1_fmus, tmp_path):
    with pytest.raises(ValidationError, match="no variable 'k9'"):
        run_sweep(flex1_fmus, [GridAxis("controller.k9", (1.0, 2.0))], tmp_path / "out", stop_time=0.05)
    assert not (tmp_path / "out").exists()


def test_existing_scheduler_gives_the_same_table(flex1_fmus, tmp_path):
    from distributed import LocalCluster
    axes = [GridAxis("controller.k0", (60.0, 70.0))]
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        result = run_sweep(flex1_fmus, axes, tmp_path / "remote", scheduler=cluster.scheduler_address,
                           stop_time=2.0, write_csv=False)
    for request, row in zip(plan_requests(flex1_fmus, axes, tmp_path / "alone", stop_time=2.0, write_csv=False),
                            result.rows):
        alone = run_one(request)
        assert {k: v for k, v in row.items() if "[" in k} == {k: v for k, v in alone.items() if "[" in k}
    assert result.heatmap_path is not None and result.heatmap_path.is_file()


def test_cli_sweep_records_failures_and_exits_zero(flex1_fmus, tmp_path):
    out = tmp_path / "sweep"
    done = subprocess.run([sys.executable, "-m", "orchestrator", "sweep", str(flex1_fmus),
                           "--grid", "slave.M=-1,0.4", "--grid", "controller.k0=60,70", "--stop-time", "0.2",
                           "--workers", "1", "--output", str(out), "--no-progress"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "4 runs: 2 failed, 2 ok" in done.stdout
    table = read_table(out / "sweep.csv")
    assert [r["status"] for r in table] == [FAILED, FAILED, OK, OK]
    assert all("rejected" in r["error"] for r in table[:2])
    assert (out / "run-0002" / "results.csv").is_file() and (out / "heatmap.png").is_file()


def test_cli_sweep_bad_grid_exits_2_and_writes_nothing(flex1_fmus, tmp_path):
    out = tmp_path / "sweep"
    done = subprocess.run([sys.executable, "-m", "orchestrator", "sweep", str(flex1_fmus),
                           "--grid", "controller.k0=1:2:0", "--output", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "--grid" in done.stderr and "integer >= 1" in done.stderr
    assert not out.exists()
