"""Encoder quantization on cft4: 2000 PPR encoders (the FMUs' default encoder_resolution) versus ideal sensors.

Bound, derived from the loops' sensitivity to measurement noise. Write each measured position as
y = q + n with the quantization error |n| <= r (r = the resolution per count; rounding gives r/2, any
quantizer at most r). Linearize both loops at the Table 4 / Table 5 poses while moving (C = 0, gravity
gradient neglected, friction (14) by its viscous part Bv only: the tanh terms are saturated, the least
damped case, as in docs/cft4_surrogate.md §6), the controller's model = the slave plant:
- master: M_m q_m'' = Kp (-q_m - n_m) - Kd q_m' - Bv_m q_m' + Ki * integral(-q_m - n_m)  (Table 2 PID);
- slave: observers (4), (6), estimates (8) and control (2) fed with y_m = q_m + n_m and y_s = q_s + n_s,
  plant M_s q_s'' = tau_s - Bv_s q_s'.
The change of the measured error e = y_s - y_m caused by (n_m, n_s) is G(s) [n_m; n_s], G a 4 x 8 transfer
matrix (it includes the direct feedthrough n_s - n_m). For quantization errors that are (sums of)
sinusoids, |delta e_i| <= sum_j max_w |G_ij(jw)| r_j =: B_i. The test allows 3 B_i: the quantization
error is broadband rather than sinusoidal (for well-damped loops, damping ~0.5 here, the L1 norm of an
impulse response is within about twice its peak gain) and the real loop is nonlinear (friction, Coriolis terms).
With r of order 1e-5 this bound is of order 1e-4, twenty times below the ultimate error itself.
"""
from __future__ import annotations

import math

import numpy as np

import cft4_dynamics as cft4
from tests.rigid.helpers import run, ultimate

MASTER_PID = {"Kp": (11000.0, 10000.0, 40000.0, 40000.0), "Kd": (50.0, 50.0, 600.0, 600.0),
              "Ki": (2000.0, 1000.0, 1000.0, 1000.0)}                                   # Table 2
SLAVE_GAINS = {"Kp": (10000.0, 8000.0, 8000.0, 8000.0), "Kd": (1200.0, 100.0, 100.0, 100.0),
               "Lp1": (500.0,) * 4, "Lp2": (100000.0,) * 4}                              # Table 3
RESOLUTION = np.array([2 * math.pi / (8000 * n) for n in cft4.MASTER.gear_ratio])       # 2000 PPR x 4, §7


def linear_noise_loop():
    """(A, B, C, D) from (n_m, n_s) (8 inputs) to the measured e (4 outputs), states
    (q_m, v_m, I_m, q_s, v_s, e_hat, ed_hat, qs_hat, qsd_hat), 4 each."""
    n = 4
    Mm_inv = np.linalg.inv(cft4.mass_matrix(cft4.MASTER, cft4.TABLE4))
    Ms_inv = np.linalg.inv(cft4.mass_matrix(cft4.SLAVE, cft4.TABLE5))
    Kpm, Kdm, Kim = (np.diag(MASTER_PID[k]) for k in ("Kp", "Kd", "Ki"))
    Kp, Kd, L1, L2 = (np.diag(SLAVE_GAINS[k]) for k in ("Kp", "Kd", "Lp1", "Lp2"))
    I, O = np.eye(n), np.zeros((n, n))
    blocks = ["qm", "vm", "Im", "qs", "vs", "eh", "edh", "qsh", "qsdh"]
    idx = {name: slice(n * k, n * (k + 1)) for k, name in enumerate(blocks)}
    A = np.zeros((9 * n, 9 * n))
    B = np.zeros((9 * n, 2 * n))
    nm, ns = slice(0, n), slice(n, 2 * n)

    def add(row, col, matrix):
        A[idx[row], idx[col]] += matrix

    def add_in(row, col, matrix):
        B[idx[row], col] += matrix
    Bvm, Bvs = np.diag(cft4.MASTER.Bv), np.diag(cft4.SLAVE.Bv)
    # master: q'' = Mm^-1 (Kp (-q - n_m) - (Kd + Bv) v + Ki I),  I' = -q - n_m
    add("qm", "vm", I)
    add("vm", "qm", -Mm_inv @ Kpm); add("vm", "vm", -Mm_inv @ (Kdm + Bvm)); add("vm", "Im", Mm_inv @ Kim)
    add_in("vm", nm, -Mm_inv @ Kpm)
    add("Im", "qm", -I); add_in("Im", nm, -I)
    # measured quantities as linear maps of (state, input): e = q_s + n_s - q_m - n_m, y_s = q_s + n_s
    def add_e(row, gain):          # row += gain @ e
        add(row, "qs", gain); add(row, "qm", -gain)
        add_in(row, ns, gain); add_in(row, nm, -gain)

    def add_ys(row, gain):         # row += gain @ y_s
        add(row, "qs", gain); add_in(row, ns, gain)
    # (4): e_hat' = ed_hat + L1 (e - e_hat);  ed_hat' = -Ms^-1 (Kd ed_hat + Kp e_hat) + L2 (e - e_hat)
    add("eh", "edh", I); add_e("eh", L1); add("eh", "eh", -L1)
    add("edh", "edh", -Ms_inv @ Kd); add("edh", "eh", -Ms_inv @ Kp - L2); add_e("edh", L2)
    # (6): qs_hat' = qsd_hat + L1 (y_s - qs_hat);  qsd_hat' = -Ms^-1 (Kd ed_hat + Kp e) + L2 (y_s - qs_hat)
    add("qsh", "qsdh", I); add_ys("qsh", L1); add("qsh", "qsh", -L1)
    add("qsdh", "edh", -Ms_inv @ Kd); add_e("qsdh", -Ms_inv @ Kp); add_ys("qsdh", L2); add("qsdh", "qsh", -L2)
    # plant under (2) with (8): q_s'' = qmdd_hat - Ms^-1 (Kd ed_hat + Kp e) - Ms^-1 Bv v_s,
    # qmdd_hat = -(Ms^-1 Kp + L2)(e - e_hat) + L2 (y_s - qs_hat)
    add("qs", "vs", I); add("vs", "vs", -Ms_inv @ Bvs)
    add_e("vs", -(Ms_inv @ Kp + L2)); add("vs", "eh", Ms_inv @ Kp + L2)
    add_ys("vs", L2); add("vs", "qsh", -L2)
    add("vs", "edh", -Ms_inv @ Kd); add_e("vs", -Ms_inv @ Kp)
    C = np.zeros((n, 9 * n))
    C[:, idx["qs"]], C[:, idx["qm"]] = I, -I
    D = np.hstack([-I, I])
    return A, B, C, D


def peak_gains(A, B, C, D, omegas) -> np.ndarray:
    """max over omegas of |G_ij(jw)|, G = C (jw - A)^-1 B + D."""
    peak = np.abs(D).astype(float)
    eye = np.eye(len(A))
    for w in omegas:
        peak = np.maximum(peak, np.abs(C @ np.linalg.solve(1j * w * eye - A, B) + D))
    return peak


def quantization_bound() -> np.ndarray:
    A, B, C, D = linear_noise_loop()
    assert np.max(np.linalg.eigvals(A).real) < 0       # both linearized loops stable
    peak = peak_gains(A, B, C, D, np.logspace(-3, 5, 1500))
    return peak @ np.concatenate([RESOLUTION, RESOLUTION])


def test_quantization_changes_the_error_by_about_the_resolution(tmp_path):
    quantized, q_summary = run("cft4", tmp_path / "quantized")
    ideal_sensors = [f"{x}.encoder_resolution[{i}]=0" for x in ("master", "slave") for i in range(1, 5)]
    ideal, i_summary = run("cft4", tmp_path / "ideal", ideal_sensors)
    bound = quantization_bound()
    last_half = quantized.time >= 10.0
    for i in range(4):
        name = f"controller.e[{i + 1}]"
        change = np.max(np.abs(quantized[name][last_half] - ideal[name][last_half]))
        shift = abs(ultimate(q_summary)[0][i] - ultimate(i_summary)[0][i])
        assert shift <= change + 1e-15          # |max|a| - max|b|| <= max|a - b|
        assert change <= 3 * bound[i], (i + 1, change, bound[i])
        # quantization is really on: the runs differ by at least a tenth of a count
        assert change >= 0.1 * RESOLUTION[i], (i + 1, change)
    # meaningful: the allowed change is far below the ultimate error itself
    assert np.all(3 * bound < 0.2 * np.array(ultimate(i_summary)[0]))
