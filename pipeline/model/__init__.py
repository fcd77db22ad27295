"""Models and inputs: robot specs (TOML + URDF or MJCF), actuators and catalogues, grids, run configs.

Imports numpy, Pinocchio and the standard library only.

- :mod:`~pipeline.model.robot`      robot specs: URDF, task rows, transmission, payload, actuators
- :mod:`~pipeline.model.description` the URDF text a robot is built from (a URDF file, or an MJCF read in memory)
- :mod:`~pipeline.model.urdf`, :mod:`~pipeline.model.puma560`, :mod:`~pipeline.model.planar`
  the URDF writer and the built-in models generated from published parameters
- :mod:`~pipeline.model.actuators`  actuators, actuator sets and catalogues (CSV with units)
- :mod:`~pipeline.model.grid`       configuration grids, streamed in chunks
- :mod:`~pipeline.model.levels`     value types: velocity/force levels and performance points
- :mod:`~pipeline.model.config`     the run configuration (grid, actuator sets, levels, points)
"""

from pipeline.model.robot import Robot, load_robot, robot_names

__all__ = ["Robot", "load_robot", "robot_names"]
