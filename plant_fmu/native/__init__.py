"""The DiamondRobot model generated as C99 for the native FMU (`generate.robot_sources`)."""
from .generate import HEADER_NAME, SOURCE_NAME, GenerationError, robot_sources, write_robot_sources

__all__ = ["GenerationError", "HEADER_NAME", "SOURCE_NAME", "robot_sources", "write_robot_sources"]
