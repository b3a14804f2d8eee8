"""A URDF -> the parameters of the generic serial chain of src_c/rigid/serial_chain.h.

Conventions (serial_chain.h): frame i = frame i-1 * fixed transform (rot, origin) * joint motion (rotation by q_i
about `axis`, or translation by q_i along `axis`, axis in frame i); link i's mass, centre of mass (frame i) and
inertia about its centre of mass (frame i axes). A URDF joint frame is its child link's frame, so (rot, origin) of
moving joint i is the product of the joint origins from the body of joint i-1 (or the root) to joint i.
Fixed joints, and movable joints not selected (locked at q = 0, as pinocchio's buildReducedModel), merge their
child links into the parent body; links fixed to the root are the world. The URDF is parsed with yourdfpy.
"""
from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ElementTree
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import RobotError

MAX_JOINTS = 7            # RIGID_MAX_DOF of src_c/rigid/serial_chain.h
MOVABLE = ("revolute", "continuous", "prismatic")
GRAVITY = (0.0, 0.0, -9.81)


@dataclasses.dataclass(frozen=True)
class ChainJoint:
    name: str
    kind: str                          # "revolute" or "prismatic" (continuous = revolute without limits)
    axis: tuple[float, float, float]   # unit axis in the joint frame
    rot: tuple[float, ...]             # 9, row-major: joint frame in the previous body frame
    origin: tuple[float, float, float]
    mass: float                        # body: the child link and everything merged into it
    com: tuple[float, float, float]
    inertia: tuple[float, ...]         # 9, about the centre of mass, joint frame axes
    lower: float | None                # position limits (None: unlimited)
    upper: float | None
    velocity: float | None             # velocity limit
    effort: float | None               # torque/force limit
    damping: float                     # <dynamics damping>: viscous friction B_v of (14)
    friction: float                    # <dynamics friction>: Coulomb level B_f1 of (14)

    @property
    def prismatic(self) -> bool:
        return self.kind == "prismatic"


@dataclasses.dataclass(frozen=True)
class Chain:
    robot: str                         # <robot name>
    file: str
    base: str                          # root link
    tip: str
    joints: tuple[ChainJoint, ...]
    locked: tuple[str, ...]            # movable joints locked at 0 and merged
    gravity: tuple[float, float, float] = GRAVITY

    @property
    def n(self) -> int:
        return len(self.joints)


@dataclasses.dataclass
class _Body:
    masses: list = dataclasses.field(default_factory=list)   # (m, c, I about c) in the body frame


def _snapped(x: float) -> float:
    """A rotation entry within 1e-15 of 0 or +-1 as that number: rpy of +-pi/2 (a double a little off pi/2) gives
    cos = 6.1e-17, which is the rounding of the intended 0; exact zeros and ones let the generated chain code fold
    the products away (orchestrator/robot/codegen.py). M, C, g change by about 1e-16 relative."""
    if abs(x) < 1e-15:
        return 0.0
    if abs(abs(x) - 1.0) < 1e-15:
        return 1.0 if x > 0 else -1.0
    return float(x)


def _float(x, default: float = 0.0) -> float:
    return default if x is None else float(x)


def load_urdf(path: Path):
    """The yourdfpy model of a URDF file, without meshes; RobotError when it cannot be read."""
    import yourdfpy    # on first use (slow to import; only `orchestrator robot build` needs it)
    path = Path(path)
    if not path.is_file():
        raise RobotError(str(path), "no such file")
    try:   # yourdfpy recovers from broken XML silently: reject it first
        root = ElementTree.parse(path).getroot()
    except (ElementTree.ParseError, OSError) as exc:
        raise RobotError(str(path), f"not a readable URDF: {exc}") from None
    if root.tag != "robot":
        raise RobotError(str(path), f"not a readable URDF: the root element is <{root.tag}>, not <robot>")
    try:
        urdf = yourdfpy.URDF.load(str(path), build_scene_graph=False, build_collision_scene_graph=False,
                                  load_meshes=False, load_collision_meshes=False)
    except Exception as exc:   # noqa: BLE001 - yourdfpy/lxml raise many kinds; the user gets one message
        raise RobotError(str(path), f"not a readable URDF: {type(exc).__name__}: {exc}") from None
    if urdf.robot is None or not urdf.robot.links:
        raise RobotError(str(path), "not a readable URDF: no <link>")
    return urdf.robot


def _topology(robot, file: str):
    """root link, parent joint of each link, child joints of each link; closed loops and forests rejected."""
    links = {link.name: link for link in robot.links}
    parent: dict[str, object] = {}
    children: dict[str, list] = {name: [] for name in links}
    for joint in robot.joints:
        for end in (joint.parent, joint.child):
            if end not in links:
                raise RobotError(file, f"joint '{joint.name}' refers to link '{end}', which is not defined")
        if joint.child in parent:
            raise RobotError(file, f"closed loop: link '{joint.child}' is the child of joints "
                                   f"'{parent[joint.child].name}' and '{joint.name}' (a URDF must be a tree)")
        parent[joint.child] = joint
        children[joint.parent].append(joint)
    roots = [name for name in links if name not in parent]
    if not roots:
        raise RobotError(file, "closed loop: every link is the child of a joint (no root link)")
    if len(roots) > 1:
        raise RobotError(file, f"links {', '.join(repr(r) for r in roots)} are not connected: several root links")
    seen, stack = set(), [roots[0]]
    while stack:
        name = stack.pop()
        seen.add(name)
        stack += [j.child for j in children[name]]
    unreached = sorted(set(links) - seen)
    if unreached:
        raise RobotError(file, f"closed loop: links {', '.join(repr(u) for u in unreached)} form a cycle of joints "
                               "not connected to the root")
    return roots[0], parent, children


def _path(root: str, tip: str, parent: dict) -> list:
    joints, link = [], tip
    while link != root:
        joints.append(parent[link])
        link = parent[link].parent
    return joints[::-1]


def _select(robot, file: str, root: str, parent: dict, children: dict, joint_names: Sequence[str] | None,
            tip: str | None) -> tuple[list, str]:
    """The moving joints in chain order (base to tip) and the tip link."""
    by_name = {j.name: j for j in robot.joints}
    links = {link.name for link in robot.links}
    for name in joint_names or ():
        if name not in by_name:
            raise RobotError(file, f"--joints: no joint '{name}' in the URDF")
        if by_name[name].type not in MOVABLE:
            raise RobotError(file, f"--joints: joint '{name}' is {by_name[name].type}, not revolute, continuous "
                                   "or prismatic")
    if tip is not None and tip not in links:
        raise RobotError(file, f"--tip: no link '{tip}' in the URDF")
    if tip is None:
        wanted = [by_name[n] for n in joint_names] if joint_names else [j for j in robot.joints if j.type in MOVABLE]
        if not wanted:
            raise RobotError(file, "no revolute, continuous or prismatic joint: nothing moves")
        # the tip is the child of the deepest wanted joint; every wanted joint must lie on its path
        deepest = max(wanted, key=lambda j: len(_path(root, j.child, parent)))
        on_path = {j.name for j in _path(root, deepest.child, parent)}
        off = [j for j in wanted if j.name not in on_path]
        if off:
            branch = _branch_link(root, off[0].child, deepest.child, parent)
            raise RobotError(file, f"not a serial chain: at link '{branch}' the moving joints '{off[0].name}' and "
                                   f"'{deepest.name}' are on different branches; give --tip LINK (joints off the "
                                   "path to it are locked at 0) or --joints")
        tip = deepest.child
    path = _path(root, tip, parent)
    if joint_names:
        on_path = {j.name for j in path}
        off = [n for n in joint_names if n not in on_path]
        if off:
            raise RobotError(file, f"--joints: joint '{off[0]}' is not on the chain from '{root}' to '{tip}'")
        moving = [j for j in path if j.name in set(joint_names)]
    else:
        moving = [j for j in path if j.type in MOVABLE]
    if not moving:
        raise RobotError(file, f"no revolute, continuous or prismatic joint between '{root}' and '{tip}'")
    for j in moving:
        if j.mimic is not None:
            raise RobotError(file, f"joint '{j.name}' mimics joint '{j.mimic.joint}': mimic joints are not supported "
                                   "(leave it out of --joints to lock it at 0)")
    if len(moving) > MAX_JOINTS:
        raise RobotError(file, f"{len(moving)} moving joints ({', '.join(j.name for j in moving)}): at most "
                               f"{MAX_JOINTS} are supported; lock some with --joints or shorten the chain with --tip")
    return moving, tip


def _branch_link(root: str, a: str, b: str, parent: dict) -> str:
    ancestors_a = [a]
    while ancestors_a[-1] != root:
        ancestors_a.append(parent[ancestors_a[-1]].parent)
    link = b
    while link not in ancestors_a:
        link = parent[link].parent
    return link


def _check_inertial(file: str, link, strict: bool, joint_name: str | None) -> None:
    moved = f" (moved by joint '{joint_name}')" if joint_name else ""
    inertial = link.inertial
    if inertial is None:
        if strict:
            raise RobotError(file, f"link '{link.name}'{moved} has no <inertial>: its mass and inertia are needed")
        return
    m = _float(inertial.mass)
    inertia = np.asarray(inertial.inertia, dtype=float) if inertial.inertia is not None else np.zeros((3, 3))
    if not np.all(np.isfinite(inertia)) or not np.isfinite(m) or m < 0:
        raise RobotError(file, f"link '{link.name}'{moved}: mass {m} and inertia must be finite, mass >= 0")
    eig = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
    if strict and m <= 0:
        raise RobotError(file, f"link '{link.name}'{moved}: zero mass")
    if strict and eig.min() <= 0:
        raise RobotError(file, f"link '{link.name}'{moved}: inertia is not positive definite (eigenvalues "
                               f"{', '.join(f'{e:.6g}' for e in eig)})")
    if eig.min() < -1e-12 * max(1.0, abs(eig).max()):
        raise RobotError(file, f"link '{link.name}': inertia is not positive semi-definite (eigenvalues "
                               f"{', '.join(f'{e:.6g}' for e in eig)})")


def _combined(body: _Body) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, centre of mass and inertia about it of several rigid bodies (parallel-axis theorem)."""
    m = sum(b[0] for b in body.masses)
    if m <= 0:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    c = sum(b[0] * b[1] for b in body.masses) / m
    inertia = np.zeros((3, 3))
    for mk, ck, Ik in body.masses:
        d = ck - c
        inertia += Ik + mk * (d @ d * np.eye(3) - np.outer(d, d))
    return m, c, inertia


def load_chain(path: Path, joint_names: Sequence[str] | None = None, tip: str | None = None,
               snap_rotations: bool = False) -> Chain:
    """The serial chain of a URDF from its root to `tip` (default: the last moving joint's child link).
    snap_rotations: the joints' fixed rotations with their entries within 1e-15 of 0, +-1 made exact (_snapped)."""
    file = str(path)
    robot = load_urdf(Path(path))
    root, parent, children = _topology(robot, file)
    moving, tip = _select(robot, file, root, parent, children, joint_names, tip)
    index = {j.name: i for i, j in enumerate(moving)}
    links = {link.name: link for link in robot.links}
    bodies = [_Body() for _ in moving]
    frames: list[np.ndarray | None] = [None] * len(moving)
    locked = []
    # depth-first from the root: (link, body index (-1: world), transform body frame <- link frame)
    stack = [(root, -1, np.eye(4))]
    while stack:
        link_name, b, T = stack.pop()
        link = links[link_name]
        if b >= 0:
            _check_inertial(file, link, strict=link_name == moving[b].child and link_name == moving[b].child,
                            joint_name=moving[b].name if link_name == moving[b].child else None)
            if link.inertial is not None:
                Ti = T @ np.asarray(link.inertial.origin, dtype=float)
                R = Ti[:3, :3]
                inertia = np.asarray(link.inertial.inertia, dtype=float)
                bodies[b].masses.append((_float(link.inertial.mass), Ti[:3, 3], R @ inertia @ R.T))
        for joint in children[link_name]:
            Tj = T @ np.asarray(joint.origin if joint.origin is not None else np.eye(4), dtype=float)
            if joint.name in index:
                i = index[joint.name]
                frames[i] = Tj
                stack.append((joint.child, i, np.eye(4)))
            else:
                if joint.type in MOVABLE:
                    locked.append(joint.name)
                stack.append((joint.child, b, Tj))
    joints = []
    for i, j in enumerate(moving):
        axis = np.asarray(j.axis if j.axis is not None else (1.0, 0.0, 0.0), dtype=float)
        norm = float(np.linalg.norm(axis))
        if not norm > 1e-12 or not np.isfinite(norm):
            raise RobotError(file, f"joint '{j.name}': axis {axis.tolist()} has zero length")
        m, c, inertia = _combined(bodies[i])
        limit, dyn = j.limit, j.dynamics
        bounded = j.type != "continuous" and limit is not None and limit.lower is not None \
            and limit.upper is not None and float(limit.lower) < float(limit.upper)
        joints.append(ChainJoint(
            name=j.name, kind="prismatic" if j.type == "prismatic" else "revolute",
            axis=tuple(float(x) for x in axis / norm), rot=tuple(_snapped(x) if snap_rotations else float(x) for x in frames[i][:3, :3].ravel()),
            origin=tuple(float(x) for x in frames[i][:3, 3]), mass=float(m), com=tuple(float(x) for x in c),
            inertia=tuple(float(x) for x in inertia.ravel()),
            lower=float(limit.lower) if bounded else None, upper=float(limit.upper) if bounded else None,
            velocity=float(limit.velocity) if limit is not None and limit.velocity is not None
            and float(limit.velocity) > 0 else None,
            effort=float(limit.effort) if limit is not None and limit.effort is not None
            and float(limit.effort) > 0 else None,
            damping=_float(dyn.damping) if dyn is not None else 0.0,
            friction=_float(dyn.friction) if dyn is not None else 0.0))
    for j in joints:
        if j.damping < 0 or j.friction < 0:
            raise RobotError(file, f"joint '{j.name}': <dynamics damping friction> must be >= 0")
    return Chain(robot=robot.name, file=file, base=root, tip=tip, joints=tuple(joints), locked=tuple(sorted(locked)))
