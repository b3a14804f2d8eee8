"""Per-robot C99 for the serial chain of src_c/rigid/serial_chain.h (issue 24 item 1).

From the numeric chain of one robot (joint types, axes, fixed transforms, masses, centres of mass, inertias,
rotor inertias, gravity) this writes straight-line C: the recursions unrolled, every product with a zero or a
one of the tables folded away, every subexpression computed once (hash-consed expression graph, dead code
dropped). Functions per robot: kinematics, RNEA (with / without gravity), C(q, q')q' + g, C(q, q')q', g(q),
M(q) (composite rigid bodies), forward dynamics (articulated bodies) and the RNEA on Taylor jets of
flex/jet.h (M', M'', N', N'' of the flexible controller). Symbol-free: the algebra runs on Python floats
(constants of the robot) and names of C temporaries (values known only at run time).

The generated file defines one `RigidChainCode` per robot (src_c/rigid/chain_code.h) and
`rigid_chain_code_attach(model)`, which points model->code at the code generated for exactly that model
(every number equal) and leaves it NULL otherwise (the generic chain then runs)."""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

REVOLUTE, PRISMATIC = 0, 1


@dataclass(frozen=True)
class Joint:
    type: int
    axis: tuple[float, ...]
    rot: tuple[float, ...]
    origin: tuple[float, ...]
    mass: float
    com: tuple[float, ...]
    inertia: tuple[float, ...]
    rotor_inertia: float


@dataclass(frozen=True)
class Model:
    joints: tuple[Joint, ...]
    gravity: tuple[float, float, float]

    @property
    def n(self) -> int:
        return len(self.joints)


IDENTITY = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


def _joint(type_: int, axis, origin=(0.0, 0.0, 0.0), mass=0.0, com=(0.0, 0.0, 0.0), inertia=(0.0,) * 9,
           rotor=0.0, rot=IDENTITY) -> Joint:
    return Joint(type_, tuple(map(float, axis)), tuple(map(float, rot)), tuple(map(float, origin)), float(mass),
                 tuple(map(float, com)), tuple(map(float, inertia)), float(rotor))


def _diag(a, b, c):
    return (a, 0.0, 0.0, 0.0, b, 0.0, 0.0, 0.0, c)


# ---- the hand-written families (the builders of src_c/rigid/robots.c and src_c/flex/flexible_chain.c,
# operation for operation, so that the numbers agree bit for bit with the FMU's own model) ----

def model_arm2(p: dict) -> Model:
    return Model((_joint(REVOLUTE, (0, 0, 1), mass=p["m1"], com=(p["lc1"], 0, 0), inertia=_diag(0.0, 0.0, p["I1"])),
                  _joint(REVOLUTE, (0, 0, 1), (p["l1"], 0, 0), p["m2"], (p["lc2"], 0, 0), _diag(0.0, 0.0, p["I2"]))),
                 (0.0, -p["g0"], 0.0))


def model_cft4(p: dict, rotor: bool = True) -> Model:
    m5t = p["m5"] + p["m_tool"]
    c5t = (p["m5"] * p["c5"] + p["m_tool"] * p["l5"]) / m5t if m5t > 0.0 else 0.0
    I5t = p["I5"] + p["m5"] * (p["c5"] - c5t) * (p["c5"] - c5t) + p["m_tool"] * (p["l5"] - c5t) * (p["l5"] - c5t)
    mi = p["motor_inertia"] if rotor else [0.0] * 4
    r = [mi[i] * p["gear_ratio"][i] * p["gear_ratio"][i] for i in range(4)]
    return Model((_joint(PRISMATIC, (1, 0, 0), mass=p["m1"], rotor=r[0]),
                  _joint(REVOLUTE, (0, 0, 1), (0, 0, p["shoulder_height"]), p["m2"], (p["c2"], 0, 0),
                         _diag(p["I2"], p["I2"], p["I2"]), r[1]),
                  _joint(REVOLUTE, (0, -1, 0), mass=p["m4"], com=(p["c4"], 0, 0), inertia=_diag(0.0, p["I4"], p["I4"]),
                         rotor=r[2]),
                  _joint(REVOLUTE, (0, -1, 0), (p["l4"], 0, 0), m5t, (c5t, 0, 0), _diag(0.0, I5t, I5t), r[3])),
                 (0.0, 0.0, -p["g0"]))


def model_flex1(p: dict) -> Model:
    izz = p["M"] - 0.25 * p["m"] * p["l"] * p["l"]
    return Model((_joint(REVOLUTE, (0, 0, 1), mass=p["m"], com=(0.5 * p["l"], 0, 0), inertia=_diag(0.0, 0.0, izz)),),
                 (p["g0"], 0.0, 0.0))


def model_chain(values: dict[str, Sequence[float]], g0: float) -> Model:
    """The chain of a generated (URDF) table, as fmus/shared/chain_links.h reads it."""
    joints = []
    for i in range(len(values["mass"])):
        v = {k: float(values[k][i]) for k in values}
        xy, xz, yz = v["inertia_xy"], v["inertia_xz"], v["inertia_yz"]
        joints.append(Joint(PRISMATIC if v["joint_type"] == PRISMATIC else REVOLUTE,
                            (v["axis_x"], v["axis_y"], v["axis_z"]),
                            tuple(v[f"rot_{r}{c}"] for r in "123" for c in "123"),
                            (v["origin_x"], v["origin_y"], v["origin_z"]), v["mass"],
                            (v["com_x"], v["com_y"], v["com_z"]),
                            (v["inertia_xx"], xy, xz, xy, v["inertia_yy"], yz, xz, yz, v["inertia_zz"]),
                            v["rotor_inertia"]))
    return Model(tuple(joints), (0.0, 0.0, -float(g0)))


FAMILY_HEADER = re.compile(r'#include\s+"(\w+)_family\.h"')


def model_of_table(starts: dict[str, tuple], folder: Path) -> Model | None:
    """The model an FMU builds at its start values (fmus/shared/<family>_family.h), or None (no chain)."""
    text = "".join(p.read_text() for p in sorted(folder.glob("binding.[ch]")))
    m = FAMILY_HEADER.search(text)
    if m is None:
        return None
    fam = m.group(1)
    s = {k: (v[0] if len(v) == 1 else list(v)) for k, v in starts.items()}
    if fam == "arm2" or fam == "flex2":
        return model_arm2(s)
    if fam == "cft4":
        return model_cft4(s)
    if fam == "cft4flex":
        return model_cft4(s, rotor=False)
    if fam == "flex1":
        return model_flex1(s)
    if fam in ("chain", "chain_flex"):
        return model_chain({k: list(v) for k, v in starts.items() if k in _CHAIN_KEYS}, s["g0"])
    return None


_CHAIN_KEYS = {"joint_type", "axis_x", "axis_y", "axis_z", *(f"rot_{r}{c}" for r in "123" for c in "123"),
               "origin_x", "origin_y", "origin_z", "mass", "com_x", "com_y", "com_z", "inertia_xx", "inertia_xy",
               "inertia_xz", "inertia_yy", "inertia_yz", "inertia_zz", "rotor_inertia"}


# ---- expression graph over doubles: Python floats are constants, strings name C temporaries ----

def _lit(x: float) -> str:
    if x == 0.0:
        return "0.0"
    r = repr(float(x))
    return r if ("e" in r or "." in r or "n" in r) else r + ".0"


class Graph:
    """Straight-line code of one C function. Values: float (a constant) or str (a C expression name)."""

    def __init__(self) -> None:
        self.defs: dict[str, tuple[str, str]] = {}   # name -> (expression text, operand names)
        self.order: list[str] = []
        self.deps: dict[str, tuple[str, ...]] = {}
        self.memo: dict[tuple, str] = {}
        self.count = 0

    def _node(self, key: tuple, text: str, deps: tuple[str, ...]):
        name = self.memo.get(key)
        if name is None:
            name = f"t{self.count}"
            self.count += 1
            self.memo[key] = name
            self.defs[name] = text
            self.deps[name] = deps
            self.order.append(name)
        return name

    @staticmethod
    def _s(x) -> str:
        return _lit(x) if isinstance(x, float) else x

    def input(self, text: str) -> str:
        return self._node(("in", text), text, ())

    def add(self, a, b):
        if isinstance(a, float) and isinstance(b, float):
            return a + b
        if isinstance(a, float) and a == 0.0:
            return b
        if isinstance(b, float) and b == 0.0:
            return a
        if isinstance(a, float):
            a, b = b, a
        key = ("+",) + tuple(sorted((str(a), str(b)))) if isinstance(b, str) else ("+", a, b)
        return self._node(key, f"{self._s(a)} + {self._s(b)}", tuple(x for x in (a, b) if isinstance(x, str)))

    def sub(self, a, b):
        if isinstance(a, float) and isinstance(b, float):
            return a - b
        if isinstance(b, float) and b == 0.0:
            return a
        if isinstance(a, float) and a == 0.0:
            return self.neg(b)
        if isinstance(b, float):
            return self.add(a, -b)
        return self._node(("-", a, b), f"{self._s(a)} - {b}", tuple(x for x in (a, b) if isinstance(x, str)))

    def neg(self, a):
        if isinstance(a, float):
            return -a
        return self._node(("neg", a), f"-{a}", (a,))

    def mul(self, a, b):
        if isinstance(a, float) and isinstance(b, float):
            return a * b
        if isinstance(a, float):
            a, b = b, a
        if isinstance(b, float):
            if b == 0.0:
                return 0.0
            if b == 1.0:
                return a
            if b == -1.0:
                return self.neg(a)
            return self._node(("*", a, b), f"{_lit(b)} * {a}", (a,))
        key = ("*",) + tuple(sorted((a, b)))
        return self._node(key, f"{a} * {b}", (a, b))

    def div(self, a, b):
        if isinstance(a, float) and isinstance(b, float):
            return a / b
        if isinstance(b, float):
            return self.mul(a, 1.0 / b) if b in (1.0, -1.0, 2.0, 0.5, 4.0, 0.25) else \
                self._node(("/", a, b), f"{a} / {_lit(b)}", (a,))
        return self._node(("/", a, b), f"{self._s(a)} / {b}", tuple(x for x in (a, b) if isinstance(x, str)))

    def sin(self, a):
        return math.sin(a) if isinstance(a, float) else self._node(("sin", a), f"sin({a})", (a,))

    def cos(self, a):
        return math.cos(a) if isinstance(a, float) else self._node(("cos", a), f"cos({a})", (a,))

    def emit(self, outputs: list[tuple[str, object]], guards: Sequence[tuple[str, str]] = ()) -> list[str]:
        """C statements: the live temporaries, then `target = value;` for every output. guards: (name, stmt)
        placed right after the temporary name is defined (checks that return early)."""
        live: set[str] = set()
        stack = [v for _, v in outputs if isinstance(v, str)] + [g for g, _ in guards]
        while stack:
            x = stack.pop()
            if x in live:
                continue
            live.add(x)
            stack.extend(self.deps[x])
        after = {}
        for g, stmt in guards:
            after.setdefault(g, []).append(stmt)
        lines = []
        for name in self.order:
            if name in live:
                lines.append(f"    const double {name} = {self.defs[name]};")
                lines += [f"    {s}" for s in after.get(name, [])]
        lines += [f"    {t} = {self._s(v)};" for t, v in outputs]
        return lines


# ---- jets (flex/jet.h, JET_LEN 3) as three scalars, so zero coefficients fold as well ----

class JetAlgebra:
    """Truncated power series c0 + c1 t + c2 t^2 over a Graph; values are 3-tuples."""

    def __init__(self, g: Graph) -> None:
        self.g = g

    def const(self, x):
        return (x, 0.0, 0.0)

    def add(self, a, b):
        return tuple(self.g.add(x, y) for x, y in zip(a, b))

    def sub(self, a, b):
        return tuple(self.g.sub(x, y) for x, y in zip(a, b))

    def neg(self, a):
        return tuple(self.g.neg(x) for x in a)

    def scale(self, a, s: float):
        return tuple(self.g.mul(x, s) for x in a)

    def mul(self, a, b):
        g = self.g
        return (g.mul(a[0], b[0]), g.add(g.mul(a[0], b[1]), g.mul(a[1], b[0])),
                g.add(g.add(g.mul(a[0], b[2]), g.mul(a[1], b[1])), g.mul(a[2], b[0])))

    def sincos(self, a):
        g = self.g
        s0, c0 = g.sin(a[0]), g.cos(a[0])
        s1, c1 = g.mul(a[1], c0), g.neg(g.mul(a[1], s0))
        s2 = g.mul(g.add(g.mul(a[1], c1), g.mul(g.mul(a[2], 2.0), c0)), 0.5)
        c2 = g.mul(g.neg(g.add(g.mul(a[1], s1), g.mul(g.mul(a[2], 2.0), s0))), 0.5)
        return (s0, s1, s2), (c0, c1, c2)


class ScalarAlgebra:
    """Doubles over a Graph, with the JetAlgebra interface."""

    def __init__(self, g: Graph) -> None:
        self.g = g

    def const(self, x):
        return float(x)

    def add(self, a, b):
        return self.g.add(a, b)

    def sub(self, a, b):
        return self.g.sub(a, b)

    def neg(self, a):
        return self.g.neg(a)

    def scale(self, a, s: float):
        return self.g.mul(a, float(s))

    def mul(self, a, b):
        return self.g.mul(a, b)

    def sincos(self, a):
        return self.g.sin(a), self.g.cos(a)


# ---- 3-vector algebra over an algebra A ----

def _cross(A, a, b):
    return [A.sub(A.mul(a[1], b[2]), A.mul(a[2], b[1])), A.sub(A.mul(a[2], b[0]), A.mul(a[0], b[2])),
            A.sub(A.mul(a[0], b[1]), A.mul(a[1], b[0]))]


def _dot(A, a, b):
    return A.add(A.add(A.mul(a[0], b[0]), A.mul(a[1], b[1])), A.mul(a[2], b[2]))


def _mv(A, M, x):
    return [A.add(A.add(A.mul(M[3 * i], x[0]), A.mul(M[3 * i + 1], x[1])), A.mul(M[3 * i + 2], x[2])) for i in range(3)]


def _mtv(A, M, x):
    return [A.add(A.add(A.mul(M[i], x[0]), A.mul(M[3 + i], x[1])), A.mul(M[6 + i], x[2])) for i in range(3)]


def _mm(A, P, Q):
    return [A.add(A.add(A.mul(P[3 * i], Q[j]), A.mul(P[3 * i + 1], Q[3 + j])), A.mul(P[3 * i + 2], Q[6 + j]))
            for i in range(3) for j in range(3)]


def _c(A, v):
    return [A.const(float(x)) for x in v]


def joint_rotation(A, j: Joint, q):
    """Rotation of frame i in its parent at joint value q (revolute) or the fixed rotation (prismatic)."""
    rot = _c(A, j.rot)
    if j.type == PRISMATIC:
        return rot
    s, c = A.sincos(q)
    x, y, z = j.axis
    # Rodrigues, as rigid_axis_rotation (the same rounding: c + (1 - c) on the axis' diagonal)
    v = A.sub(A.const(1.0), c)
    Rq = [A.add(c, A.scale(v, x * x)), A.sub(A.scale(v, x * y), A.scale(s, z)), A.add(A.scale(v, x * z), A.scale(s, y)),
          A.add(A.scale(v, y * x), A.scale(s, z)), A.add(c, A.scale(v, y * y)), A.sub(A.scale(v, y * z), A.scale(s, x)),
          A.sub(A.scale(v, z * x), A.scale(s, y)), A.add(A.scale(v, z * y), A.scale(s, x)), A.add(c, A.scale(v, z * z))]
    if j.rot == IDENTITY:
        return Rq
    return _mm(A, rot, Rq)


def link_poses(A, model: Model, q):
    """(R_i, p_i) of every frame in its parent."""
    out = []
    for i, j in enumerate(model.joints):
        R = joint_rotation(A, j, q[i])
        if j.type == PRISMATIC:
            d = [j.rot[3 * r] * j.axis[0] + j.rot[3 * r + 1] * j.axis[1] + j.rot[3 * r + 2] * j.axis[2] for r in range(3)]
            p = [A.add(A.const(j.origin[r]), A.scale(q[i], d[r])) for r in range(3)]
        else:
            p = _c(A, j.origin)
        out.append((R, p))
    return out


def rnea(A, model: Model, poses, qd, qdd, with_gravity: bool):
    """Recursive Newton-Euler in link frames: the recursion of rigid_inverse_dynamics_k (rotor inertia included),
    operation for operation (folded zeros and ones are exact), so the results agree bit for bit; on jets the
    order of flexible_chain.c's jet_inverse_dynamics."""
    n = model.n
    jets = isinstance(A, JetAlgebra)
    sums = ((lambda x, y, z: A.add(x, A.add(y, z))) if jets else (lambda x, y, z: A.add(A.add(x, y), z)))
    zero3 = [A.const(0.0)] * 3
    w, wd = zero3, zero3
    a = [A.const(-x if with_gravity else 0.0) for x in model.gravity]
    F, Nm = [], []
    for i, j in enumerate(model.joints):
        R, p = poses[i]
        t1 = _cross(A, wd, p)
        ab = [A.add(x, A.add(y, z)) for x, y, z in zip(_cross(A, w, _cross(A, w, p)), a, t1)]
        a = _mtv(A, R, ab)
        w = _mtv(A, R, w)
        wd = _mtv(A, R, wd)
        zqd = [A.scale(qd[i], ax) for ax in j.axis]
        t1 = _cross(A, w, zqd)
        if j.type == REVOLUTE:
            w = [A.add(x, y) for x, y in zip(w, zqd)]
            wd = [A.add(x, A.add(A.scale(qdd[i], ax), y)) for x, ax, y in zip(wd, j.axis, t1)]
        else:
            a = [A.add(x, A.add(A.scale(qdd[i], ax), A.scale(y, 2.0))) for x, ax, y in zip(a, j.axis, t1)]
        com = _c(A, j.com)
        ac = [sums(x, y, z) for x, y, z in zip(a, _cross(A, wd, com), _cross(A, w, _cross(A, w, com)))]
        F.append([A.scale(x, j.mass) for x in ac])
        I = _c(A, j.inertia)
        Nm.append([A.add(x, y) for x, y in zip(_mv(A, I, wd), _cross(A, w, _mv(A, I, w)))])
    return [A.add(t, A.scale(qdd[i], j.rotor_inertia))
            for i, (t, j) in enumerate(zip(_rnea_backward(A, model, poses, F, Nm, sums), model.joints))]


def _rnea_backward(A, model: Model, poses, F, Nm, sums):
    """The backward recursion of the RNEA from the link wrenches F, N: each joint's force or moment along its axis
    (rotor inertia not included)."""
    zero3 = [A.const(0.0)] * 3
    tau = [None] * model.n
    f = nt = None
    for i in range(model.n - 1, -1, -1):
        j = model.joints[i]
        if f is not None:
            R, p = poses[i + 1]
            fc = _mv(A, R, f)
            nc = [A.add(x, y) for x, y in zip(_mv(A, R, nt), _cross(A, p, fc))]
        else:
            fc = nc = zero3
        t1 = _cross(A, _c(A, j.com), F[i])
        f = [A.add(x, y) for x, y in zip(F[i], fc)]
        nt = [sums(x, y, z) for x, y, z in zip(Nm[i], nc, t1)]
        tau[i] = _dot(A, _c(A, j.axis), nt if j.type == REVOLUTE else f)
    return tau


def _cross2_sym(A, u, v, p):
    """u x (v x p) + v x (u x p), as cross2_sym of serial_chain.c."""
    return [A.add(x, y) for x, y in zip(_cross(A, u, _cross(A, v, p)), _cross(A, v, _cross(A, u, p)))]


def coriolis(A, model: Model, poses, x, y):
    """C(q, x) y in one pass, operation for operation rigid_coriolis_product_k: the RNEA (q'' = 0, no gravity) as
    the symmetric bilinear form B with B(v, v) = c(q, v), carried as 2B and halved at the end."""
    zero3 = [A.const(0.0)] * 3
    wx, wy, wd, a = zero3, zero3, zero3, zero3
    F, Nm = [], []
    for i, j in enumerate(model.joints):
        R, p = poses[i]
        t1 = _cross(A, wd, p)
        ab = [A.add(u, A.add(v, w)) for u, v, w in zip(_cross2_sym(A, wx, wy, p), a, t1)]
        a, wd, wx, wy = _mtv(A, R, ab), _mtv(A, R, wd), _mtv(A, R, wx), _mtv(A, R, wy)
        zx = [A.scale(x[i], ax) for ax in j.axis]
        zy = [A.scale(y[i], ax) for ax in j.axis]
        s = [A.add(u, v) for u, v in zip(_cross(A, wx, zy), _cross(A, wy, zx))]
        if j.type == REVOLUTE:
            wx = [A.add(u, v) for u, v in zip(wx, zx)]
            wy = [A.add(u, v) for u, v in zip(wy, zy)]
            wd = [A.add(u, v) for u, v in zip(wd, s)]
        else:
            a = [A.add(u, A.scale(v, 2.0)) for u, v in zip(a, s)]
        com = _c(A, j.com)
        F.append([A.scale(A.add(A.add(u, v), w), j.mass)
                  for u, v, w in zip(a, _cross(A, wd, com), _cross2_sym(A, wx, wy, com))])
        I = _c(A, j.inertia)
        Nm.append([A.add(u, A.add(v, w)) for u, v, w in zip(_mv(A, I, wd), _cross(A, wx, _mv(A, I, wy)),
                                                            _cross(A, wy, _mv(A, I, wx)))])
    return [A.scale(t, 0.5) for t in _rnea_backward(A, model, poses, F, Nm, lambda u, v, w: A.add(A.add(u, v), w))]


def world_poses(A, poses):
    Rw, pw = [], []
    for i, (R, p) in enumerate(poses):
        if i == 0:
            Rw.append(R)
            pw.append(p)
        else:
            Rw.append(_mm(A, Rw[-1], R))
            pw.append([A.add(x, y) for x, y in zip(pw[-1], _mv(A, Rw[-2], p))])
    return Rw, pw


def _com_world(A, model, Rw, pw, k):
    d = _mv(A, Rw[k], _c(A, model.joints[k].com))
    return [A.add(x, y) for x, y in zip(pw[k], d)]


def _jv(A, model, pw, z, j, c):
    if model.joints[j].type == REVOLUTE:
        return _cross(A, z[j], [A.sub(x, y) for x, y in zip(c, pw[j])])
    return z[j]


def jacobian_mass_matrix(A, model: Model, poses, world=None):
    """M = sum_k m_k Jv'Jv + Jw' I_k Jw (+ rotor diagonal): rigid_mass_matrix_k operation for operation."""
    n = model.n
    Rw, pw = world or world_poses(A, poses)
    z = [_mv(A, Rw[j], _c(A, model.joints[j].axis)) for j in range(n)]
    M = [[A.const(0.0)] * n for _ in range(n)]
    for k in range(n):
        link = model.joints[k]
        c = _com_world(A, model, Rw, pw, k)
        Jv, Jw, IJ = [], [], []
        for j in range(k + 1):
            Jv.append(_jv(A, model, pw, z, j, c))
            Jw.append(_mtv(A, Rw[k], z[j]) if model.joints[j].type == REVOLUTE else [A.const(0.0)] * 3)
            IJ.append(_mv(A, _c(A, link.inertia), Jw[j]))
        for i in range(k + 1):
            for j in range(i + 1):
                mij = A.add(A.scale(_dot(A, Jv[i], Jv[j]), link.mass), _dot(A, Jw[i], IJ[j]))
                M[i][j] = A.add(M[i][j], mij)
    for i in range(n):
        M[i][i] = A.add(M[i][i], A.const(model.joints[i].rotor_inertia))
    return M


def jacobian_gravity(A, model: Model, poses, world=None):
    """g_j = -sum_k m_k gravity . dc_k/dq_j: rigid_gravity_k operation for operation."""
    n = model.n
    Rw, pw = world or world_poses(A, poses)
    z = [_mv(A, Rw[j], _c(A, model.joints[j].axis)) for j in range(n)]
    g = [A.const(0.0)] * n
    for k in range(n):
        c = _com_world(A, model, Rw, pw, k)
        for j in range(k + 1):
            g[j] = A.sub(g[j], A.scale(_dot(A, _c(A, model.gravity), _jv(A, model, pw, z, j, c)), model.joints[k].mass))
    return g


def crba(A, model: Model, poses):
    """M(q) by composite rigid bodies: composite mass, first moment and inertia about each frame origin."""
    n = model.n
    comp = []
    for j in model.joints:
        m, c = j.mass, j.com
        h = [m * x for x in c]
        cc = c[0] * c[0] + c[1] * c[1] + c[2] * c[2]
        Io = [j.inertia[3 * r + k] + m * ((cc if r == k else 0.0) - c[r] * c[k]) for r in range(3) for k in range(3)]
        comp.append([A.const(m), _c(A, h), _c(A, Io)])
    for i in range(n - 1, 0, -1):   # child i into parent i-1: I' = R I R' + m (p.p 1 - p p') + 2 (p.h) 1 - p h' - h p'
        R, p = poses[i]
        m, h, I = comp[i]
        hp = _mv(A, R, h)
        RIR = _mm(A, _mm(A, R, I), [R[0], R[3], R[6], R[1], R[4], R[7], R[2], R[5], R[8]])
        pp, ph = _dot(A, p, p), _dot(A, p, hp)
        add = [A.add(RIR[3 * r + k], A.sub(A.sub(A.add(A.mul(m, A.sub(pp if r == k else A.const(0.0), A.mul(p[r], p[k]))),
                                                         A.scale(ph, 2.0) if r == k else A.const(0.0)),
                                                   A.mul(p[r], hp[k])), A.mul(hp[r], p[k])))
               for r in range(3) for k in range(3)]
        P = comp[i - 1]
        P[0] = A.add(P[0], m)
        P[1] = [A.add(x, A.add(A.mul(m, y), z)) for x, y, z in zip(P[1], p, hp)]
        P[2] = [A.add(x, y) for x, y in zip(P[2], add)]
    M = [[A.const(0.0)] * n for _ in range(n)]
    for i in range(n):
        j = model.joints[i]
        m, h, I = comp[i]
        ax = _c(A, j.axis)
        if j.type == REVOLUTE:   # unit rotation about the axis through the origin: moment I a, force a x h
            nf, ff = _mv(A, I, ax), _cross(A, ax, h)
        else:                    # unit translation: moment h x a, force m a
            nf, ff = _cross(A, h, ax), [A.scale(m, x) for x in j.axis]
        for k in range(i, -1, -1):
            jk = model.joints[k]
            ak = _c(A, jk.axis)
            M[i][k] = _dot(A, ak, nf if jk.type == REVOLUTE else ff)
            if k > 0:   # express the wrench in frame k-1, moment about its origin
                R, p = poses[k]
                ff = _mv(A, R, ff)
                nf = [A.add(x, y) for x, y in zip(_mv(A, R, nf), _cross(A, p, ff))]
        M[i][i] = A.add(M[i][i], A.const(j.rotor_inertia))
    return M


# ---- articulated bodies (spatial 6-vectors [angular; linear], link frames) ----

def _spatial_inertia(j: Joint):
    m, c = j.mass, j.com
    h = [m * x for x in c]
    cc = sum(x * x for x in c)
    Io = [[j.inertia[3 * r + k] + m * ((cc if r == k else 0.0) - c[r] * c[k]) for k in range(3)] for r in range(3)]
    H = [[0.0, -h[2], h[1]], [h[2], 0.0, -h[0]], [-h[1], h[0], 0.0]]   # [h]x
    S = [[0.0] * 6 for _ in range(6)]
    for r in range(3):
        for k in range(3):
            S[r][k] = Io[r][k]
            S[r][3 + k] = H[r][k]
            S[3 + r][k] = -H[r][k]   # [h]x' = -[h]x
            S[3 + r][3 + k] = m if r == k else 0.0
    return [[float(x) for x in row] for row in S]


def aba(g: Graph, model: Model, poses, qd, tau):
    """Forward dynamics q'' = M^-1 (tau - C q' - g): returns (qdd, pivots D_i) (all D_i > 0 iff M is SPD)."""
    A = ScalarAlgebra(g)
    n = model.n
    zero = 0.0

    def motion_to_child(R, p, m):      # X m: w' = R'w, v' = R'(v - p x w)
        return _mtv(A, R, m[:3]) + _mtv(A, R, [A.sub(x, y) for x, y in zip(m[3:], _cross(A, p, m[:3]))])

    def force_to_parent(R, p, f):      # X* ' f: f = R f', n = R n' + p x f
        ff = _mv(A, R, f[3:])
        return [A.add(x, y) for x, y in zip(_mv(A, R, f[:3]), _cross(A, p, ff))] + ff

    def crm(v, m):                     # v x m (motion)
        w, u = v[:3], v[3:]
        return _cross(A, w, m[:3]) + [A.add(x, y) for x, y in zip(_cross(A, w, m[3:]), _cross(A, u, m[:3]))]

    def crf(v, f):                     # v x* f (force)
        w, u = v[:3], v[3:]
        return [A.add(x, y) for x, y in zip(_cross(A, w, f[:3]), _cross(A, u, f[3:]))] + _cross(A, w, f[3:])

    def mat6v(M, x):
        out = []
        for r in range(6):
            s = 0.0
            for k in range(6):
                s = A.add(s, A.mul(M[r][k], x[k]))
            out.append(s)
        return out

    def to_parent_inertia(R, p, I):    # X' I X with X = [R' 0; -R'[p]x R']
        # columns of X: X e_k; rows of X': transpose. Compute Y = I X, then X' Y.
        cols = []
        for k in range(6):
            e = [0.0] * 6
            e[k] = 1.0
            cols.append(motion_to_child(R, p, e))
        Y = [[sum_terms([A.mul(I[r][s], cols[k][s]) for s in range(6)]) for k in range(6)] for r in range(6)]
        out = [[None] * 6 for _ in range(6)]
        for r in range(6):
            for k in range(r, 6):
                out[r][k] = out[k][r] = sum_terms([A.mul(cols[r][s], Y[s][k]) for s in range(6)])
        return out

    def sum_terms(ts):
        s = 0.0
        for t in ts:
            s = A.add(s, t)
        return s

    S = []
    for j in model.joints:
        ax = [float(x) for x in j.axis]
        S.append(ax + [0.0] * 3 if j.type == REVOLUTE else [0.0] * 3 + ax)
    v = [zero] * 6
    vs, cs, IA, pA = [], [], [], []
    for i, j in enumerate(model.joints):
        R, p = poses[i]
        vJ = [A.mul(qd[i], s) for s in S[i]]
        vi = [A.add(x, y) for x, y in zip(motion_to_child(R, p, v), vJ)]
        ci = crm(vi, vJ)
        I = _spatial_inertia(j)
        vs.append(vi)
        cs.append(ci)
        IA.append([row[:] for row in I])
        pA.append(crf(vi, mat6v(I, vi)))
        v = vi
    U, D, Dinv, u = [None] * n, [None] * n, [None] * n, [None] * n
    for i in range(n - 1, -1, -1):
        j = model.joints[i]
        U[i] = mat6v(IA[i], S[i])
        D[i] = A.add(sum_terms([A.mul(x, s) for x, s in zip(U[i], S[i])]), float(j.rotor_inertia))
        Dinv[i] = g.div(1.0, D[i])
        u[i] = A.sub(tau[i], sum_terms([A.mul(x, s) for x, s in zip(pA[i], S[i])]))
        if i > 0:
            R, p = poses[i]
            Ia = [[A.sub(IA[i][r][k], A.mul(A.mul(U[i][r], U[i][k]), Dinv[i])) for k in range(6)] for r in range(6)]
            ud = A.mul(u[i], Dinv[i])
            pa = [A.add(A.add(x, y), A.mul(z, ud)) for x, y, z in zip(pA[i], mat6v(Ia, cs[i]), U[i])]
            Ip = to_parent_inertia(R, p, Ia)
            IA[i - 1] = [[A.add(IA[i - 1][r][k], Ip[r][k]) for k in range(6)] for r in range(6)]
            pA[i - 1] = [A.add(x, y) for x, y in zip(pA[i - 1], force_to_parent(R, p, pa))]
    a = [0.0] * 3 + [-float(x) for x in model.gravity]   # base acceleration -g replaces gravity
    qdd = [None] * n
    for i in range(n):
        R, p = poses[i]
        ai = [A.add(x, y) for x, y in zip(motion_to_child(R, p, a), cs[i])]
        qdd[i] = A.mul(A.sub(u[i], sum_terms([A.mul(x, y) for x, y in zip(U[i], ai)])), Dinv[i])
        a = [A.add(x, A.mul(qdd[i], s)) for x, s in zip(ai, S[i])]
    return qdd, D


# ---- C text ----

def _model_initializer(model: Model) -> str:
    def arr(v):
        return "{" + ", ".join(_lit(float(x)) for x in v) + "}"
    joints = []
    for j in model.joints:
        joints.append(f"{{{'RIGID_PRISMATIC' if j.type == PRISMATIC else 'RIGID_REVOLUTE'}, {arr(j.axis)}, {arr(j.rot)}, "
                      f"{arr(j.origin)}, {_lit(j.mass)}, {arr(j.com)}, {arr(j.inertia)}, {_lit(j.rotor_inertia)}}}")
    return (f"{{{model.n}, {{\n        " + ",\n        ".join(joints) + f"}},\n    {arr(model.gravity)}, NULL}}")


def _function(name: str, params: str, g: Graph, outputs, guards=(), ret: str | None = None) -> list[str]:
    body = g.emit(outputs, guards)
    names = [x.strip().split("*")[-1] for x in params.split(",")]
    body = ["    " + " ".join(f"(void){x};" for x in names)] + body   # a robot need not read every input
    head = f"static {'RigidStatus' if ret else 'void'} {name}({params})"
    return [head, "{"] + body + ([f"    return {ret};"] if ret else []) + ["}", ""]


def _inputs(g: Graph, name: str, n: int):
    return [g.input(f"{name}[{i}]") for i in range(n)]


ALL = ("kinematics", "rnea", "rnea0", "nle", "bias", "gravity", "coriolis", "mass_matrix", "crba", "aba",
       "jet_kinematics", "jet_rnea", "local_kinematics")   # the order of RigidChainCode
# What the FMUs call (src_c/rigid/sampled.c, slave_controller.c, flex/flexible_chain.c): no RNEA with a general q''.
# Without aba: forward dynamics by Cholesky of M, as the generic chain (M + Cholesky is the faster of the two here).
# fmubuild.chain_code_source asks the rigid FMUs for M by composite bodies (crba_mass_matrix, equal to rounding) and
# the flexible ones for M from the Jacobians (bit for bit the generic chain: their loops amplify rounding).
RIGID_FMU = ("kinematics", "nle", "bias", "gravity", "coriolis", "mass_matrix", "local_kinematics")
FLEX_FMU = ("kinematics", "nle", "bias", "gravity", "mass_matrix", "jet_kinematics", "jet_rnea")


def _local_kinematics(functions: Sequence[str], crba_mass_matrix: bool) -> bool:
    """Whether the link-frame kinematics is generated: only beside a mass_matrix by composite bodies (the one from
    the Jacobians reads the world poses it leaves out)."""
    return "local_kinematics" in functions and "mass_matrix" in functions and crba_mass_matrix


def robot_functions(model: Model, prefix: str, functions: Sequence[str] = ALL, crba_mass_matrix: bool = False) -> list[str]:
    """The C functions of one robot; those not in `functions` are left out (NULL: the generic code runs).
    crba_mass_matrix: mass_matrix by composite bodies (faster, equal to rounding) instead of the generic's
    Jacobians (bit for bit)."""
    n = model.n
    out: list[str] = []
    # kinematics: R, p and Rw, pw (chain_ik.c and the Jacobians read them)
    g = Graph()
    A = ScalarAlgebra(g)
    q = _inputs(g, "q", n)
    poses = link_poses(A, model, q)
    Rw, pw = world_poses(A, poses)
    outs = [(f"kin->q[{i}]", q[i]) for i in range(n)]
    for i in range(n):
        outs += [(f"kin->R[{i}][{k}]", poses[i][0][k]) for k in range(9)]
        outs += [(f"kin->p[{i}][{k}]", poses[i][1][k]) for k in range(3)]
        outs += [(f"kin->Rw[{i}][{k}]", Rw[i][k]) for k in range(9)]
        outs += [(f"kin->pw[{i}][{k}]", pw[i][k]) for k in range(3)]
    out += _function(f"{prefix}_kinematics", "const double *q, RigidKinematics *kin", g, outs)
    if "kinematics" not in functions:
        raise ValueError("the kinematics is always generated: the generic functions read its poses")
    if _local_kinematics(functions, crba_mass_matrix):   # q, R, p: what forward dynamics by CRBA and RNEA reads
        g = Graph()
        q = _inputs(g, "q", n)
        poses = link_poses(ScalarAlgebra(g), model, q)
        outs = [(f"kin->q[{i}]", q[i]) for i in range(n)]
        for i in range(n):
            outs += [(f"kin->R[{i}][{k}]", poses[i][0][k]) for k in range(9)]
            outs += [(f"kin->p[{i}][{k}]", poses[i][1][k]) for k in range(3)]
        out += _function(f"{prefix}_local_kinematics", "const double *q, RigidKinematics *kin", g, outs)

    def kin_inputs(g: Graph):
        """The poses as the generated kinematics leaves them in *kin: its constant entries folded in again."""
        def get(v, text):
            return v if isinstance(v, float) else g.input(text)
        P = [([get(R[k], f"kin->R[{i}][{k}]") for k in range(9)], [get(p[k], f"kin->p[{i}][{k}]") for k in range(3)])
             for i, (R, p) in enumerate(poses)]
        W = ([[get(Rw[i][k], f"kin->Rw[{i}][{k}]") for k in range(9)] for i in range(n)],
             [[get(pw[i][k], f"kin->pw[{i}][{k}]") for k in range(3)] for i in range(n)])
        return P, W
    # RNEA variants: (name, q' known zero, q'' known zero, gravity), over the poses of rigid_kinematics
    for name, zqd, zqdd, grav in (("rnea", False, False, True), ("rnea0", False, False, False),
                                  ("nle", False, True, True), ("bias", False, True, False),
                                  ("gravity", True, True, True)):
        if name not in functions:
            continue
        g = Graph()
        A = ScalarAlgebra(g)
        qd = [0.0] * n if zqd else _inputs(g, "qd", n)
        qdd = [0.0] * n if zqdd else _inputs(g, "qdd", n)
        P, W = kin_inputs(g)
        tau = jacobian_gravity(A, model, P, W) if name == "gravity" else rnea(A, model, P, qd, qdd, grav)
        params = "const RigidKinematics *kin" + ("" if zqd else ", const double *qd") + \
            ("" if zqdd else ", const double *qdd")
        out += _function(f"{prefix}_{name}", params + ", double *tau", g, [(f"tau[{i}]", tau[i]) for i in range(n)])
    if "coriolis" in functions:
        g = Graph()
        A = ScalarAlgebra(g)
        x, y = _inputs(g, "x", n), _inputs(g, "y", n)
        tau = coriolis(A, model, kin_inputs(g)[0], x, y)
        out += _function(f"{prefix}_coriolis", "const RigidKinematics *kin, const double *x, const double *y, double *out",
                         g, [(f"out[{i}]", tau[i]) for i in range(n)])
    for name, algorithm in (("mass_matrix", crba if crba_mass_matrix else jacobian_mass_matrix), ("crba", crba)):
        if name not in functions:
            continue
        g = Graph()
        A = ScalarAlgebra(g)
        P, W = kin_inputs(g)
        M = algorithm(A, model, P, W) if algorithm is jacobian_mass_matrix else algorithm(A, model, P)
        outs = [(f"M[{i * n + k}]", M[max(i, k)][min(i, k)]) for i in range(n) for k in range(n)]
        out += _function(f"{prefix}_{name}", "const RigidKinematics *kin, double *M", g, outs)
    if "aba" in functions:
        g = Graph()
        qd, tau = _inputs(g, "qd", n), _inputs(g, "tau", n)
        qdd, D = aba(g, model, kin_inputs(g)[0], qd, tau)
        guards = [(d, f"if (!({d} > 0.0) || !isfinite({d})) return RIGID_ERR_NOT_SPD;") for d in D if isinstance(d, str)]
        out += _function(f"{prefix}_aba", "const RigidKinematics *kin, const double *qd, const double *tau, double *qdd",
                         g, [(f"qdd[{i}]", qdd[i]) for i in range(n)], guards, ret="RIGID_OK")
    if "jet_rnea" not in functions:   # the pair: jet_rnea reads what jet_kinematics writes
        return out
    # jet kinematics (FlexJetKinematics) and the RNEA with gravity on jets over it (flex_feedback_terms, ...)
    g = Graph()
    J = JetAlgebra(g)
    qj = [tuple(g.input(f"q[{i}].c[{k}]") for k in range(3)) for i in range(n)]
    jposes = link_poses(J, model, qj)
    outs = [(f"kin->q[{i}].c[{c}]", qj[i][c]) for i in range(n) for c in range(3)]
    for i, (R, p) in enumerate(jposes):
        outs += [(f"kin->R[{i}][{k}].c[{c}]", R[k][c]) for k in range(9) for c in range(3)]
        outs += [(f"kin->p[{i}][{k}].c[{c}]", p[k][c]) for k in range(3) for c in range(3)]
    out += _function(f"{prefix}_jet_kinematics", "const Jet *q, FlexJetKinematics *kin", g, outs)
    g = Graph()
    J = JetAlgebra(g)

    def get(v, text):
        return tuple(x if isinstance(x, float) else g.input(f"{text}.c[{c}]") for c, x in enumerate(v))
    P = [([get(R[k], f"kin->R[{i}][{k}]") for k in range(9)], [get(p[k], f"kin->p[{i}][{k}]") for k in range(3)])
         for i, (R, p) in enumerate(jposes)]
    qdj = [tuple(g.input(f"qd[{i}].c[{k}]") for k in range(3)) for i in range(n)]
    qddj = [tuple(g.input(f"qdd[{i}].c[{k}]") for k in range(3)) for i in range(n)]
    tau = rnea(J, model, P, qdj, qddj, True)
    out += _function(f"{prefix}_jet_rnea", "const FlexJetKinematics *kin, const Jet *qd, const Jet *qdd, Jet *tau", g,
                     [(f"tau[{i}].c[{k}]", tau[i][k]) for i in range(n) for k in range(3)])
    return out


def _same_function() -> list[str]:
    return ["/* every number of the chain equal (== : 0.0 and -0.0 alike) */",
            "static int same_model(const RigidModel *a, const RigidModel *b)", "{", "    int i, k;",
            "    if (a->n != b->n) return 0;",
            "    for (k = 0; k < 3; k++) if (a->gravity[k] != b->gravity[k]) return 0;",
            "    for (i = 0; i < a->n; i++) {",
            "        const RigidJoint *x = &a->joint[i], *y = &b->joint[i];",
            "        if (x->type != y->type || x->mass != y->mass || x->rotor_inertia != y->rotor_inertia) return 0;",
            "        for (k = 0; k < 3; k++)",
            "            if (x->axis[k] != y->axis[k] || x->origin[k] != y->origin[k] || x->com[k] != y->com[k]) return 0;",
            "        for (k = 0; k < 9; k++) if (x->rot[k] != y->rot[k] || x->inertia[k] != y->inertia[k]) return 0;",
            "    }", "    return 1;", "}", ""]


def generate(models: Sequence[tuple[str, Model]], header: str = "rigid/chain_code.h",
             functions: Sequence[str] = ALL, crba_mass_matrix: bool = False) -> str:
    """The C source for the named models (names: C identifiers); `functions`: which of ALL to write."""
    lines = ["/* Generated by orchestrator/robot/codegen.py: do not edit. */", f'#include "{header}"',
             "#include <math.h>", "#include <stddef.h>", ""]
    seen: dict[Model, str] = {}
    entries = []
    for name, model in models:
        if model in seen or not 1 <= model.n <= 7:
            continue
        seen[model] = name
        lines += robot_functions(model, name, functions, crba_mass_matrix)
        pointers = ", ".join(f"{name}_{f}" if f in functions and (f != "local_kinematics" or _local_kinematics(
            functions, crba_mass_matrix)) else "NULL" for f in ALL)
        lines += [f"static const RigidModel {name}_model = {_model_initializer(model)};", "",
                  f"static const RigidChainCode {name}_code = {{&{name}_model, {pointers}}};", ""]
        entries.append(name)
    lines += [f"const RigidChainCode *const rigid_chain_codes[] = {{{', '.join('&' + e + '_code' for e in entries)}"
              f"{', ' if entries else ''}NULL}};", ""]
    lines += _same_function()
    lines += ["void rigid_chain_code_attach(RigidModel *model)", "{", "    int i;", "    model->code = NULL;",
              "    for (i = 0; rigid_chain_codes[i] != NULL; i++)",
              "        if (same_model(model, rigid_chain_codes[i]->model)) {",
              "            model->code = rigid_chain_codes[i];", "            return;", "        }", "}", ""]
    return "\n".join(lines)


def model_urdf(model: Model, name: str) -> str:
    """The chain as a URDF (base link, one link per joint; rotor inertias and gravity are not URDF data)."""
    def rpy(R):   # R = Rz(yaw) Ry(pitch) Rx(roll)
        return (math.atan2(R[7], R[8]), math.atan2(-R[6], math.hypot(R[7], R[8])), math.atan2(R[3], R[0]))

    def v(x):
        return " ".join(repr(float(a)) for a in x)
    out = [f'<robot name="{name}">', '  <link name="base"/>']
    for i, j in enumerate(model.joints):
        I = j.inertia
        out += [f'  <link name="link{i + 1}"><inertial><origin xyz="{v(j.com)}" rpy="0 0 0"/><mass value="{j.mass!r}"/>'
                f'<inertia ixx="{I[0]!r}" ixy="{I[1]!r}" ixz="{I[2]!r}" iyy="{I[4]!r}" iyz="{I[5]!r}" izz="{I[8]!r}"/>'
                '</inertial></link>',
                f'  <joint name="j{i + 1}" type="{"prismatic" if j.type == PRISMATIC else "revolute"}">'
                f'<parent link="{"base" if i == 0 else f"link{i}"}"/><child link="link{i + 1}"/>'
                f'<origin xyz="{v(j.origin)}" rpy="{v(rpy(j.rot))}"/><axis xyz="{v(j.axis)}"/>'
                '<limit lower="-10" upper="10" effort="1000" velocity="100"/></joint>']
    return "\n".join(out + ["</robot>", ""])
