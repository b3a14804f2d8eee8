"""The C numerics of src_c/rigid/serial_chain.c loaded with ctypes (one implementation of the dynamics for the
FMUs, `orchestrator tune` / `robot build` gains, and the pinocchio tests).

The shared library build/robot/librigidchain.so is built by `make chain-lib`, or here on first use with $CC
(default cc) when it is missing or older than its sources."""
from __future__ import annotations

import ctypes
import os
import shlex
import subprocess
from pathlib import Path

import numpy as np

from ..errors import RobotError

ROOT = Path(__file__).resolve().parents[2]
SOURCES = [ROOT / "src_c" / "rigid" / "serial_chain.c", ROOT / "src_c" / "rigid" / "chain_ik.c"]
HEADERS = [ROOT / "src_c" / "rigid" / "serial_chain.h", ROOT / "src_c" / "rigid" / "chain_ik.h"]
LIBRARY = ROOT / "build" / "robot" / "librigidchain.so"
MAX_DOF = 7   # RIGID_MAX_DOF

_D3, _D9 = ctypes.c_double * 3, ctypes.c_double * 9


class _Joint(ctypes.Structure):
    _fields_ = [("type", ctypes.c_int), ("axis", _D3), ("rot", _D9), ("origin", _D3), ("mass", ctypes.c_double),
                ("com", _D3), ("inertia", _D9), ("rotor_inertia", ctypes.c_double)]


class _Model(ctypes.Structure):
    _fields_ = [("n", ctypes.c_int), ("joint", _Joint * MAX_DOF), ("gravity", _D3), ("code", ctypes.c_void_p)]


class _Kinematics(ctypes.Structure):
    _fields_ = [("R", _D9 * MAX_DOF), ("p", _D3 * MAX_DOF), ("Rw", _D9 * MAX_DOF), ("pw", _D3 * MAX_DOF),
                ("q", ctypes.c_double * MAX_DOF)]


class _IkTask(ctypes.Structure):
    _fields_ = [("n", ctypes.c_int), ("r", ctypes.c_int), ("tip", _D3), ("q_hold", ctypes.c_double * MAX_DOF),
                ("Z", (ctypes.c_double * MAX_DOF) * (MAX_DOF - 3))]


class _Friction(ctypes.Structure):
    _fields_ = [(k, ctypes.c_double * MAX_DOF) for k in ("Bv", "Bf1", "Bf2", "w1", "w2")]


def build_library(cc: str | None = None) -> Path:
    newest = max(p.stat().st_mtime for p in SOURCES + HEADERS)
    if LIBRARY.exists() and LIBRARY.stat().st_mtime >= newest:
        return LIBRARY
    LIBRARY.parent.mkdir(parents=True, exist_ok=True)
    cmd = [*shlex.split(cc or os.environ.get("CC", "cc")), "-std=c99", "-O2", "-fPIC", "-shared",
           f"-I{ROOT / 'src_c'}", "-o", str(LIBRARY) + ".partial", *map(str, SOURCES), "-lm"]
    result = subprocess.run(cmd, capture_output=True, text=True)
    if result.returncode != 0:
        raise RobotError(str(SOURCES[0]), f"building {LIBRARY.name} failed: {result.stderr.strip()[:500]}")
    os.replace(str(LIBRARY) + ".partial", LIBRARY)
    return LIBRARY


_lib = None


def _library():
    global _lib
    if _lib is None:
        lib = ctypes.CDLL(str(build_library()))
        p, d = ctypes.POINTER(_Model), ctypes.POINTER(ctypes.c_double)
        lib.rigid_model_check.argtypes = [p]
        lib.rigid_mass_matrix.argtypes = [p, d, d]
        lib.rigid_bias.argtypes = [p, d, d, d]
        lib.rigid_gravity.argtypes = [p, d, d]
        lib.rigid_inverse_dynamics.argtypes = [p, d, d, d, ctypes.c_int, d]
        lib.rigid_forward_dynamics.argtypes = [p, ctypes.POINTER(_Friction), d, d, d, d]
        lib.rigid_status_message.restype = ctypes.c_char_p
        k, t = ctypes.POINTER(_Kinematics), ctypes.POINTER(_IkTask)
        lib.rigid_kinematics.argtypes = [p, d, k]
        lib.chain_tip_position.argtypes = [k, ctypes.c_int, d, d]
        lib.chain_tip_jacobian.argtypes = [p, k, d, d]
        lib.chain_tip_bias_acceleration.argtypes = [p, k, d, d, d]
        lib.chain_ik_task.argtypes = [p, d, d, t]
        lib.chain_ik_solve.argtypes = [p, t, d, d, ctypes.POINTER(ctypes.c_int)]
        lib.chain_ik_desired.argtypes = [p, t, d, d, d, d, d, d]
        _lib = lib
    return _lib


def _vec(x, n: int):
    a = np.ascontiguousarray(np.asarray(x, dtype=float).reshape(n))
    return a, a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


class ChainModel:
    """A RigidModel from per-joint parameter values (the names of orchestrator.robot.tables.chain_values)."""

    def __init__(self, values: dict[str, list], g0: float = 9.81):
        n = len(values["mass"])
        if not 1 <= n <= MAX_DOF:
            raise RobotError("chain", f"{n} joints: between 1 and {MAX_DOF} are supported")
        m = _Model()
        m.n = n
        idx = {"xx": 0, "xy": 1, "xz": 2, "yy": 4, "yz": 5, "zz": 8}
        for i in range(n):
            j = m.joint[i]
            j.type = int(values["joint_type"][i])
            j.axis = _D3(*(values[f"axis_{c}"][i] for c in "xyz"))
            j.rot = _D9(*(values[f"rot_{r}{c}"][i] for r in (1, 2, 3) for c in (1, 2, 3)))
            j.origin = _D3(*(values[f"origin_{c}"][i] for c in "xyz"))
            j.mass = values["mass"][i]
            j.com = _D3(*(values[f"com_{c}"][i] for c in "xyz"))
            inertia = [0.0] * 9
            for name, k in idx.items():
                inertia[k] = values[f"inertia_{name}"][i]
            inertia[3], inertia[6], inertia[7] = inertia[1], inertia[2], inertia[5]
            j.inertia = _D9(*inertia)
            j.rotor_inertia = values.get("rotor_inertia", [0.0] * n)[i]
        m.gravity = _D3(0.0, 0.0, -g0)
        self.n, self._model = n, m
        status = _library().rigid_model_check(ctypes.byref(m))
        if status != 0:
            raise RobotError("chain", _library().rigid_status_message(status).decode())

    def mass_matrix(self, q) -> np.ndarray:
        qa, qp = _vec(q, self.n)
        M, Mp = _vec(np.zeros(self.n * self.n), self.n * self.n)
        _library().rigid_mass_matrix(ctypes.byref(self._model), qp, Mp)
        return M.reshape(self.n, self.n)

    def bias(self, q, v) -> np.ndarray:
        """C(q, v) v."""
        (_, qp), (_, vp) = _vec(q, self.n), _vec(v, self.n)
        c, cp = _vec(np.zeros(self.n), self.n)
        _library().rigid_bias(ctypes.byref(self._model), qp, vp, cp)
        return c

    def gravity(self, q) -> np.ndarray:
        _, qp = _vec(q, self.n)
        g, gp = _vec(np.zeros(self.n), self.n)
        _library().rigid_gravity(ctypes.byref(self._model), qp, gp)
        return g

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray:
        (_, qp), (_, vp), (_, ap) = _vec(q, self.n), _vec(qd, self.n), _vec(qdd, self.n)
        tau, tp = _vec(np.zeros(self.n), self.n)
        _library().rigid_inverse_dynamics(ctypes.byref(self._model), qp, vp, ap, 1, tp)
        return tau

    def forward_dynamics(self, q, qd, tau) -> np.ndarray:
        (_, qp), (_, vp), (_, tp) = _vec(q, self.n), _vec(qd, self.n), _vec(tau, self.n)
        qdd, ap = _vec(np.zeros(self.n), self.n)
        status = _library().rigid_forward_dynamics(ctypes.byref(self._model), None, qp, vp, tp, ap)
        if status != 0:
            raise RobotError("chain", _library().rigid_status_message(status).decode())
        return qdd

    def gravity_jacobian(self, q, eps: float = 1e-6) -> np.ndarray:
        """dg/dq by central differences of the C gravity."""
        q = np.asarray(q, dtype=float)
        G = np.zeros((self.n, self.n))
        for k in range(self.n):
            dq = np.zeros(self.n)
            dq[k] = eps
            G[:, k] = (self.gravity(q + dq) - self.gravity(q - dq)) / (2 * eps)
        return G

    # ---- tip kinematics and inverse kinematics (src_c/rigid/chain_ik.c)

    def _kinematics(self, q) -> _Kinematics:
        _, qp = _vec(q, self.n)
        kin = _Kinematics()
        _library().rigid_kinematics(ctypes.byref(self._model), qp, ctypes.byref(kin))
        return kin

    def tip_position(self, q, tip=(0.0, 0.0, 0.0)) -> np.ndarray:
        kin = self._kinematics(q)
        (_, tp), (x, xp) = _vec(tip, 3), _vec(np.zeros(3), 3)
        _library().chain_tip_position(ctypes.byref(kin), self.n, tp, xp)
        return x

    def tip_jacobian(self, q, tip=(0.0, 0.0, 0.0)) -> np.ndarray:
        kin = self._kinematics(q)
        (_, tp), (J, Jp) = _vec(tip, 3), _vec(np.zeros(3 * self.n), 3 * self.n)
        _library().chain_tip_jacobian(ctypes.byref(self._model), ctypes.byref(kin), tp, Jp)
        return J.reshape(3, self.n)

    def tip_bias_acceleration(self, q, qd, tip=(0.0, 0.0, 0.0)) -> np.ndarray:
        """J'(q, q') q'."""
        kin = self._kinematics(q)
        (_, tp), (_, vp), (a, ap) = _vec(tip, 3), _vec(qd, self.n), _vec(np.zeros(3), 3)
        _library().chain_tip_bias_acceleration(ctypes.byref(self._model), ctypes.byref(kin), tp, vp, ap)
        return a

    def ik_task(self, tip, q_hold) -> _IkTask:
        task = _IkTask()
        (_, tp), (_, hp) = _vec(tip, 3), _vec(q_hold, self.n)
        status = _library().chain_ik_task(ctypes.byref(self._model), tp, hp, ctypes.byref(task))
        if status != 0:
            raise RobotError("chain", _library().rigid_status_message(status).decode())
        return task

    def inverse_kinematics(self, task: _IkTask, x) -> tuple[np.ndarray, int]:
        """(q, iterations) with x(q) = x and the null-space hold of the task; RobotError when it fails."""
        (_, xp), (q, qp) = _vec(x, 3), _vec(np.zeros(self.n), self.n)
        iterations = ctypes.c_int(0)
        status = _library().chain_ik_solve(ctypes.byref(self._model), ctypes.byref(task), xp, qp,
                                           ctypes.byref(iterations))
        if status != 0:
            raise RobotError("chain", _library().rigid_status_message(status).decode())
        return q, iterations.value

    def ik_desired(self, task: _IkTask, x, xd, xdd) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        (_, xp), (_, vp), (_, ap) = _vec(x, 3), _vec(xd, 3), _vec(xdd, 3)
        (q, qp), (qd, qdp), (qdd, qddp) = (_vec(np.zeros(self.n), self.n) for _ in range(3))
        status = _library().chain_ik_desired(ctypes.byref(self._model), ctypes.byref(task), xp, vp, ap, qp, qdp,
                                             qddp)
        if status != 0:
            raise RobotError("chain", _library().rigid_status_message(status).decode())
        return q, qd, qdd
