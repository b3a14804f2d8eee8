"""Robots from a URDF: the serial chain (orchestrator.robot.urdf), its FMU variable tables and scenario skeleton
(orchestrator.robot.tables), the build of the three FMUs (orchestrator.robot.build) and the C chain numerics
loaded with ctypes (orchestrator.robot.chainlib)."""
