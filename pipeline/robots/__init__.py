"""Robot models: specs (TOML + URDF) and the generators of the built-in URDFs."""

from .spec import Robot, load_robot, robot_names

__all__ = ["Robot", "load_robot", "robot_names"]
