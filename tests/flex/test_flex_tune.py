"""`orchestrator tune` for the n-joint flexible controllers: lambda(s) (the same per joint), the k0 limit, the
predicted ultimate amplitude per joint from the master's own trajectory parameters, and the note that the
linear map is an approximation for n > 1."""
import subprocess
import sys

import numpy as np
import pytest

from orchestrator.scenario import load_scenario
from orchestrator.tuning import tune_scenario
from tests.fmu import fmus


def linear_amplitude(a: float, w: float) -> float:
    """a w^4 |D(jw) / lambda(jw)| written out from (39) and (21) with the §8 gains (independent of tuning.py)."""
    k0, k1, k2, k3 = 65.0, 40.0, 10.0, 4.0
    g1, g2, g3, g4 = 40.0, 700.0, 4000.0, 1000.0
    lam = [1, g1, g2, g3, g4 + k1 * g1 + k2 * g2 + k3 * g3, k0 * g1 + k1 * g2 + k2 * g3 + k3 * g4,
           k0 * g2 + k1 * g3 + k2 * g4, k0 * g3 + k1 * g4, k0 * g4]
    s = 1j * w
    return a * w ** 4 * abs(np.polyval([1, g1, g2, g3, g4], s) / np.polyval(lam, s))


def test_tune_flex2_reports_every_joint_and_the_note():
    (tuned,) = tune_scenario(load_scenario(fmus.ROOT / "scenarios" / "flex2.toml"))
    assert tuned.model == "Flex2SlaveController" and tuned.stable
    assert tuned.report.k0_limit == pytest.approx(85.513, abs=1e-3)
    assert tuned.report.ultimate_amplitudes == pytest.approx((linear_amplitude(0.4, 1.0), linear_amplitude(0.3, 0.7)),
                                                             rel=1e-9)
    assert "approximation" in tuned.report.note


def test_tune_flex2_cli_uses_the_masters_per_joint_trajectory():
    done = subprocess.run([sys.executable, "-m", "orchestrator", "tune", "scenarios/flex2.toml",
                           "--set", "master.q_d_amplitude[2]=0.6", "--set", "controller.k0=90"],
                          cwd=fmus.ROOT, capture_output=True, text=True, timeout=120)
    out = done.stdout + done.stderr
    assert f"joint 2: predicted ultimate amplitude" not in out          # k0 = 90 > limit: no prediction
    assert "not Hurwitz" in out and done.returncode != 0, out
    done = subprocess.run([sys.executable, "-m", "orchestrator", "tune", "scenarios/flex2.toml",
                           "--set", "master.q_d_amplitude[2]=0.6"], cwd=fmus.ROOT, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert f"joint 2: predicted ultimate amplitude of e (linear map -D/lambda): {linear_amplitude(0.6, 0.7):.6g}" \
        in done.stdout
    assert "NOTE: n > 1" in done.stdout
