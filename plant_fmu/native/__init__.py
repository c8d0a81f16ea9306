"""The native DiamondRobot.fmu: its sources listed in `files`, the generator of the model's data header
(`generate`), the FMU's sources (`fmu.robot_native_source`) and the hand-written C in ``c/``."""
from .files import C_DIR, DATA_NAME, FMU_FILES, FMU_HEADER, HEADER_NAME, MAP_NAME, MODEL_FILES, SOURCE_NAME
from .generate import GenerationError, robot_data_header, robot_sources, write_robot_sources

__all__ = ["C_DIR", "DATA_NAME", "FMU_FILES", "FMU_HEADER", "GenerationError", "HEADER_NAME", "MAP_NAME", "MODEL_FILES",
           "SOURCE_NAME", "robot_data_header", "robot_sources", "write_robot_sources"]
