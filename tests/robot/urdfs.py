"""Small URDFs written for the tests: a chain with a prismatic joint (any axes, origin rotations, offset inertias,
a fixed joint and a lockable joint), and broken variants of it (each with one defect)."""
from __future__ import annotations

from pathlib import Path


def link(name: str, mass: float = 1.0, inertia: str = 'ixx="0.02" ixy="0.001" ixz="-0.002" iyy="0.03" iyz="0.0015" '
         'izz="0.025"', origin: str = '<origin xyz="0.05 -0.02 0.1" rpy="0.3 -0.2 0.5"/>') -> str:
    if mass is None:
        return f'<link name="{name}"/>'
    return (f'<link name="{name}"><inertial>{origin}<mass value="{mass}"/><inertia {inertia}/></inertial></link>')


def joint(name: str, kind: str, parent: str, child: str, axis: str = "0 0 1", xyz: str = "0.1 0.05 0.2",
          rpy: str = "0.4 -0.3 0.2", extra: str = "") -> str:
    limit = '<limit lower="-2" upper="2" effort="50" velocity="3"/>' if kind in ("revolute", "prismatic") else ""
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>{limit}{extra}</joint>')


def prismatic_chain() -> list[str]:
    """base -> j1 revolute (tilted axis) -> j2 prismatic (oblique axis) -> fixed -> j3 revolute -> j4 revolute
    (lockable) -> tool (fixed)."""
    return [link("base", None), link("l1", 2.0), link("l2", 1.5), link("l2b", 0.4),
            link("l3", 1.0, origin='<origin xyz="0.0 0.08 -0.03" rpy="-0.7 0.1 1.2"/>'), link("l4", 0.5), link("tool", 0.2),
            joint("j1", "revolute", "base", "l1", axis="0.3 0.4 0.866", extra='<dynamics damping="0.2" friction="0.1"/>'),
            joint("j2", "prismatic", "l1", "l2", axis="1 1 0", xyz="0.2 0 0.1", rpy="0 0.5 0"),
            joint("fix", "fixed", "l2", "l2b", xyz="0 0.1 0", rpy="0.2 0.2 0.2"),
            joint("j3", "revolute", "l2b", "l3", axis="0 1 0", rpy="1.0 0 -0.4"),
            joint("j4", "revolute", "l3", "l4", axis="1 0 0", xyz="0 0 0.3"),
            joint("tcp", "fixed", "l4", "tool", xyz="0.1 0 0")]


def write(path: Path, parts: list[str], name: str = "testbot") -> Path:
    path.write_text(f'<?xml version="1.0"?>\n<robot name="{name}">\n' + "\n".join(parts) + "\n</robot>\n")
    return path
