"""PNG plots like the papers' figures (matplotlib, Agg backend)."""
from __future__ import annotations

import threading
from functools import lru_cache
from pathlib import Path

from .fleet import metric_groups
from .metrics import joint_index

_preloading: threading.Thread | None = None


@lru_cache(maxsize=1)
def _import_pyplot():
    """matplotlib.pyplot on the Agg backend, imported at the first plot or by preload_pyplot (it takes ~0.5 to 1 s:
    a run without plots, `orchestrator validate` and the tests importing orchestrator.execution do not pay it)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _pyplot():
    if _preloading is not None:
        _preloading.join()
    return _import_pyplot()     # raises here what the preloading thread met


def _preload() -> None:
    try:
        _import_pyplot()
    except Exception:           # noqa: BLE001 - raised again by the plotting thread's own call
        pass


def preload_pyplot() -> None:
    """Start importing matplotlib on a thread of its own (start-up time: a run that will plot imports it while
    its native loop steps, in C without the GIL, on the other core); the first plot waits for it."""
    global _preloading
    if _preloading is None and _import_pyplot.cache_info().currsize == 0:
        _preloading = threading.Thread(target=_preload, name="orchestrator-import-matplotlib")
        _preloading.start()


def _elements(memory, reference: str) -> list[str]:
    """Recorded scalar names of `reference` ('slave.q' -> ['slave.q[1]', ...])."""
    if reference in memory.names:
        return [reference]
    return [n for n in memory.names if n.startswith(reference + "[")]


def _joints(names: list[str]) -> list[int]:
    return sorted({joint_index(n) for n in names})


def _figure(rows: int, title: str):
    fig, axes = _pyplot().subplots(rows, 1, figsize=(8, 2.6 * rows + 0.6), sharex=True, squeeze=False)
    fig.suptitle(title)
    return fig, axes[:, 0]


def _save(fig, path: Path) -> Path:
    fig.axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _pyplot().close(fig)
    return path


def plot_signals(memory, references: list[str], title: str, ylabel: str, path: Path) -> Path | None:
    """One subplot per joint; each reference one line."""
    names = [n for ref in references for n in _elements(memory, ref)]
    if not names:
        return None
    joints = _joints(names)
    fig, axes = _figure(len(joints), title)
    for ax, joint in zip(axes, joints):
        for name in names:
            if joint_index(name) == joint:
                ax.plot(memory.time, memory[name], label=name, linewidth=1)
        ax.set_ylabel(f"{ylabel} (joint {joint})")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    return _save(fig, path)


def plot_estimation_errors(memory, pairs, path: Path) -> Path | None:
    lines = []
    for true_ref, estimate_ref in pairs:
        for true_name in _elements(memory, true_ref):
            suffix = true_name[len(true_ref):]
            estimate = estimate_ref + suffix
            if estimate in memory:
                lines.append((true_name, estimate))
    if not lines:
        return None
    fig, axes = _figure(len(lines), "Estimation errors")
    for ax, (true_name, estimate) in zip(axes, lines):
        ax.plot(memory.time, memory[true_name] - memory[estimate], linewidth=1)
        ax.set_ylabel(f"{true_name}\n- {estimate}", fontsize=8)
        ax.grid(True, alpha=0.3)
    return _save(fig, path)


def write_plots(scenario, memory, directory: Path) -> list[Path]:
    directory = Path(directory)
    made = [
        plot_signals(memory, scenario.plot_positions, "Master and slave positions", "position", directory / "positions.png"),
        plot_signals(memory, [g[1] for g in metric_groups(scenario)], "Coordination error e = q_s - q_m", "e",
                     directory / "error.png"),
        plot_signals(memory, [g[2] for g in metric_groups(scenario)], "Slave torque", "torque [N.m]",
                     directory / "torque.png"),
        plot_estimation_errors(memory, scenario.plot_estimates, directory / "estimation_errors.png"),
    ]
    return [p for p in made if p is not None]
