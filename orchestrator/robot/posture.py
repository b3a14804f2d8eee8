"""The default hold posture and trajectory of a generated master (issue 25): q_d,j(t) = offset_j + sum_k a_kj sin(k w t)
chosen so that the inverse dynamics along one whole period, for the master and for the heavier slave, with the URDF
friction Bv q' + Bf1 tanh(w1 q') of (14), needs at most `fraction` (default 50 %) of every joint's effort limit, and
stays inside the position limits (margin POSITION_MARGIN of the range on each side) and below VELOCITY_MARGIN of the
velocity limit.

Default: offset = middle of the position range (0 when unlimited), a1 = 10 % of the half range (at most 0.2 rad,
0.05 m), a2 = a1 / 4, a3 = 0, w = 2 pi 0.2 rad/s. When that does not fit, the offset is searched (pattern search
from several starts) for the least gravity torque use of the slave, then the amplitudes are scaled down (bisection)
until the whole period fits. Options the user gave are kept as given and only checked: a violation is a RobotError
naming the joint, the torque needed and the limit."""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..errors import RobotError
from .chainlib import ChainModel
from .urdf import Chain

FRACTION = 0.5             # share of the effort limit the trajectory's inverse dynamics may use
POSITION_MARGIN = 0.05     # of the position range, on each side
VELOCITY_MARGIN = 0.8      # |q_d'| <= this x the velocity limit
SAMPLES = 96               # points of one period where the torque is evaluated
MIN_SCALE = 0.05           # amplitudes below 5 % of the default: no trajectory fits
KEYS = ("traj_offset", "traj_a1", "traj_a2", "traj_a3")
COULOMB_SHAPE = 50.0       # w1 [s/rad] of (14) for a URDF <dynamics friction>: tanh(50 qd) ~ sign(qd)


def nominal_trajectory(chain: Chain) -> dict[str, list | float]:
    """offset = middle of the position range (0 when unlimited), a1 = 10 % of the half range (at most 0.2),
    a2 = a1 / 4, a3 = 0, omega = 2 pi 0.2 rad/s."""
    offset, a1 = [], []
    for j in chain.joints:
        if j.lower is None:
            offset.append(0.0)
            a1.append(0.2 if not j.prismatic else 0.05)
        else:
            half = 0.5 * (j.upper - j.lower)
            offset.append(0.5 * (j.lower + j.upper))
            a1.append(min(0.1 * half, 0.2 if not j.prismatic else 0.05))
    return {"traj_offset": offset, "traj_a1": a1, "traj_a2": [a / 4 for a in a1], "traj_a3": [0.0] * chain.n,
            "traj_omega": 2 * math.pi * 0.2}


def samples(traj: dict, count: int = SAMPLES) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(t, q, q', q'') of q_d over one period of the fundamental, count points (rows)."""
    w = float(traj["traj_omega"])
    period = 2 * math.pi / w if w > 0 else 1.0
    t = np.arange(count) * period / count
    q = np.tile(np.asarray(traj["traj_offset"], dtype=float), (count, 1))
    qd, qdd = np.zeros_like(q), np.zeros_like(q)
    for k, key in enumerate(("traj_a1", "traj_a2", "traj_a3"), start=1):
        a = np.asarray(traj[key], dtype=float)
        s, c = np.sin(k * w * t)[:, None], np.cos(k * w * t)[:, None]
        q += a * s
        qd += a * k * w * c
        qdd -= a * (k * w) ** 2 * s
    return t, q, qd, qdd


def amplitudes(traj: dict) -> np.ndarray:
    """max_t |q_d,j(t) - offset_j| per joint (over a fine grid of one period)."""
    _, q, _, _ = samples(traj, 720)
    return np.max(np.abs(q - np.asarray(traj["traj_offset"], dtype=float)), axis=0)


def friction_torque(chain: Chain, qd: np.ndarray) -> np.ndarray:
    """Bv q' + Bf1 tanh(w1 q') of (14) with the URDF damping and friction (rows of qd)."""
    bv = np.array([j.damping for j in chain.joints])
    bf = np.array([j.friction for j in chain.joints])
    return bv * qd + bf * np.tanh(COULOMB_SHAPE * qd)


@dataclasses.dataclass(frozen=True)
class TorqueUse:
    use: np.ndarray          # per joint: max over the period and the robots of |tau| / effort (0: no limit)
    needed: np.ndarray       # per joint: that max |tau|
    robot: tuple[str, ...]   # per joint: "master" or "slave", whichever needs more
    time: np.ndarray         # per joint: t of that maximum

    @property
    def worst(self) -> int:
        return int(np.argmax(self.use))


def torque_use(chain: Chain, models: dict[str, ChainModel], traj: dict, count: int = SAMPLES) -> TorqueUse:
    t, q, qd, qdd = samples(traj, count)
    effort = np.array([j.effort or 0.0 for j in chain.joints])
    friction = friction_torque(chain, qd)
    best = np.zeros(chain.n)
    where, who = np.zeros(chain.n), [""] * chain.n
    for name, model in models.items():
        tau = np.abs(np.array([model.inverse_dynamics(q[k], qd[k], qdd[k]) for k in range(count)]) + friction)
        k = np.argmax(tau, axis=0)
        for i in range(chain.n):
            if tau[k[i], i] >= best[i]:
                best[i], where[i], who[i] = tau[k[i], i], t[k[i]], name
    use = np.where(effort > 0, best / np.where(effort > 0, effort, 1.0), 0.0)
    return TorqueUse(use, best, tuple(who), where)


def _bounds(chain: Chain) -> tuple[np.ndarray, np.ndarray]:
    lo = np.array([-np.inf if j.lower is None else j.lower for j in chain.joints])
    hi = np.array([np.inf if j.upper is None else j.upper for j in chain.joints])
    margin = np.where(np.isfinite(hi - lo), POSITION_MARGIN * (hi - lo), 0.0)
    return lo + margin, hi - margin


def limit_violations(chain: Chain, traj: dict) -> list[str]:
    """Messages for every joint whose q_d leaves the position limits (with margin) or exceeds VELOCITY_MARGIN of the
    velocity limit."""
    _, q, qd, _ = samples(traj, 720)
    lo, hi = _bounds(chain)
    out = []
    for i, j in enumerate(chain.joints):
        if q[:, i].min() < lo[i] - 1e-12 or q[:, i].max() > hi[i] + 1e-12:
            out.append(f"joint '{j.name}': q_d spans [{q[:, i].min():.4g}, {q[:, i].max():.4g}] against "
                       f"[{lo[i]:.4g}, {hi[i]:.4g}] (the position limits less {POSITION_MARGIN:.0%} of the range)")
        if j.velocity and np.abs(qd[:, i]).max() > VELOCITY_MARGIN * j.velocity + 1e-12:
            out.append(f"joint '{j.name}': |q_d'| reaches {np.abs(qd[:, i]).max():.4g} against "
                       f"{VELOCITY_MARGIN:.0%} of its velocity limit {j.velocity:g}")
    return out


def _gravity_use(chain: Chain, model: ChainModel, effort: np.ndarray, q: np.ndarray, near: np.ndarray) -> float:
    """max_j |g_j(q)| / effort_j, plus 1e-3 |q - near|^2 (ties, such as a vertical first axis, go to the posture
    nearest the middle of the ranges)."""
    g = np.abs(model.gravity(q))
    return float(np.max(np.where(effort > 0, g / np.where(effort > 0, effort, 1.0), 0.0))
                 + 1e-3 * np.sum((q - near) ** 2))


def search_offset(chain: Chain, model: ChainModel, start: np.ndarray, room: np.ndarray) -> np.ndarray:
    """The hold posture of least gravity torque use max_j |g_j(q)| / effort_j (the slave model), q inside the limits
    less the margin and `room` (the amplitudes): pattern search from the given start, zero and a few seeded
    random postures."""
    effort = np.array([j.effort or 0.0 for j in chain.joints])
    lo, hi = _bounds(chain)
    lo, hi = lo + room, hi - room
    lo, hi = np.minimum(lo, 0.5 * (lo + hi)), np.maximum(hi, 0.5 * (lo + hi))
    box_lo, box_hi = np.where(np.isfinite(lo), lo, -math.pi), np.where(np.isfinite(hi), hi, math.pi)
    rng = np.random.default_rng(25)
    starts = [np.clip(start, lo, hi), np.clip(np.zeros(chain.n), lo, hi)]
    starts += [rng.uniform(box_lo, box_hi) for _ in range(6)]
    best_q, best = None, math.inf
    for q in starts:
        value, step = _gravity_use(chain, model, effort, q, starts[0]), 0.5
        while step > 2e-3:
            moved = False
            for i in range(chain.n):
                for sign in (1.0, -1.0):
                    trial = q.copy()
                    trial[i] = np.clip(trial[i] + sign * step, lo[i], hi[i])
                    v = _gravity_use(chain, model, effort, trial, starts[0])
                    if v < value - 1e-12:
                        q, value, moved = trial, v, True
            if not moved:
                step /= 2
        if value < best - 1e-9:
            best_q, best = q, value
    return best_q


def design_trajectory(chain: Chain, models: dict[str, ChainModel], given: dict | None = None,
                      fraction: float = FRACTION, where: str = "") -> tuple[dict, TorqueUse]:
    """The master's trajectory and its torque use (see the module text); `given`: the user's traj_* values (kept,
    checked). RobotError when the result does not fit."""
    given = {k: v for k, v in (given or {}).items() if v is not None}
    for key, value in given.items():
        if key != "traj_omega" and len(value) != chain.n:
            raise RobotError(where, f"--{key.replace('_', '-')}: {len(value)} values for {chain.n} joints")
    nominal = nominal_trajectory(chain)
    traj = {**nominal, **{k: (list(map(float, v)) if k != "traj_omega" else float(v)) for k, v in given.items()}}
    slave = models.get("slave") or next(iter(models.values()))

    def fits(candidate: dict) -> bool:
        return not limit_violations(chain, candidate) and float(np.max(torque_use(chain, models, candidate).use)) \
            <= fraction
    if not fits(traj):
        if "traj_offset" not in given:
            room = np.array([sum(abs(traj[k][i]) for k in KEYS[1:]) for i in range(chain.n)])
            offset = search_offset(chain, slave, np.asarray(traj["traj_offset"], dtype=float), room)
            if offset is not None:
                traj["traj_offset"] = [float(x) for x in offset]
        if not fits(traj) and not any(k in given for k in KEYS[1:]):
            base = {k: np.asarray(traj[k], dtype=float) for k in KEYS[1:]}
            lo, hi = 0.0, 1.0
            for _ in range(12):
                mid = 0.5 * (lo + hi)
                if fits({**traj, **{k: list(mid * v) for k, v in base.items()}}):
                    lo = mid
                else:
                    hi = mid
            if lo >= MIN_SCALE:
                traj.update({k: [float(x) for x in lo * v] for k, v in base.items()})
    problems = limit_violations(chain, traj)
    use = torque_use(chain, models, traj)
    over = [i for i in range(chain.n) if use.use[i] > fraction]
    for i in over:
        j = chain.joints[i]
        problems.append(f"joint '{j.name}': the trajectory needs {use.needed[i]:.4g} "
                        f"{'N' if j.prismatic else 'N m'} ({use.robot[i]}, at t = {use.time[i]:.3g} s) against "
                        f"{fraction:.0%} of its effort limit {j.effort:g} = {fraction * j.effort:.4g}")
    if problems:
        what = "the --traj-* options do not fit" if given else "no default trajectory fits the robot"
        raise RobotError(where, f"{what}: " + "; ".join(problems))
    return traj, use
