"""The arm2 scenario through the orchestrator and the real FMUs against tests/reference/arm2_monolithic.py,
an independent monolithic simulation of the whole loop written from robots.md and equations.md §R."""
from __future__ import annotations

import numpy as np

import arm2_monolithic as ref
from tests.rigid.helpers import run

SIGNALS = [f"{name}[{i}]" for name in ref.RECORDED for i in (1, 2)]


def worst_relative(memory, reference) -> dict[str, float]:
    """max |ours - reference| / max(1, max |reference|) per signal."""
    return {name: float(np.max(np.abs(memory[name] - reference[name])) / max(1.0, np.max(np.abs(reference[name]))))
            for name in SIGNALS}


def test_same_discretization_agrees_to_rounding(tmp_path):
    """Whole 20 s run with the reference at the FMUs' discretization (one RK4 step per 0.5 ms for plants
    and observers): only rounding differs, so the sampling semantics (PID on the measured position and true
    velocity, integral updated after the sample, zero-order holds, Gauss-Seidel order, observers with held
    measurements) are identical. Tolerance 1e-10 (measured ~1e-14); a one-step lag anywhere gives ~1e-3."""
    memory, _ = run("arm2", tmp_path)
    same = ref.simulate(ref.Arm2Setup(), 20.0, substeps=1)
    np.testing.assert_allclose(memory.time, same["time"], rtol=0, atol=1e-12)
    errors = worst_relative(memory, same)
    assert max(errors.values()) < 1e-10, errors


def test_fmus_converge_to_the_tight_reference(tmp_path):
    """First 2 s (the transient, where the loop is fastest: Kd/M22 ~ 480 1/s) against the reference with
    16 RK4 substeps (practically exact sampled-data solution).
    - FMUs with n_substeps = 4: tolerance 1e-6 (RK4 4th order: (1/4)^4 of the 1-substep error; measured
      ~1.4e-7 on ed_hat);
    - FMUs at their default n_substeps = 1: tolerance 1e-4 (measured ~4.5e-5 on ed_hat at t = 1 ms)."""
    tight = ref.simulate(ref.Arm2Setup(), 2.0, substeps=16)
    fine, _ = run("arm2", tmp_path / "fine", [f"{x}.n_substeps=4" for x in ("master", "slave", "controller")],
                  stop_time=2.0)
    errors = worst_relative(fine, tight)
    assert max(errors.values()) < 1e-6, errors
    default, _ = run("arm2", tmp_path / "default", stop_time=2.0)
    errors = worst_relative(default, tight)
    assert max(errors.values()) < 1e-4, errors
