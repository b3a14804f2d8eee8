"""URDFs of public robots shipped by the PyPI package example-robot-data (test extra):
`python -m orchestrator.robot.examples panda` prints the path of the Panda URDF."""
from __future__ import annotations

import sys
import sysconfig
from pathlib import Path

from ..errors import RobotError

ROBOTS = {"panda": "panda_description/urdf/panda.urdf", "ur5": "ur_description/urdf/ur5_robot.urdf"}


def example_urdf(robot: str) -> Path:
    if robot not in ROBOTS:
        raise RobotError(robot, f"unknown example robot (known: {', '.join(sorted(ROBOTS))})")
    for site in {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"], *sys.path}:
        path = Path(site) / "cmeel.prefix" / "share" / "example-robot-data" / "robots" / ROBOTS[robot]
        if path.is_file():
            return path
    raise RobotError(robot, "example-robot-data is not installed (pip install example-robot-data)")


if __name__ == "__main__":
    try:
        print(example_urdf(sys.argv[1] if len(sys.argv) > 1 else ""))
    except RobotError as exc:
        print(f"orchestrator: error: {exc}", file=sys.stderr)
        sys.exit(exc.exit_code)
