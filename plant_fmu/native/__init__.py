"""The native DiamondRobot.fmu: the generator of the model's data header (`generate`), the FMU's
sources (`fmu.robot_native_source`) and the hand-written C in ``c/``."""
from .generate import (C_DIR, DATA_NAME, HEADER_NAME, MODEL_FILES, SOURCE_NAME, GenerationError, robot_data_header,
                       robot_sources, write_robot_sources)

__all__ = ["C_DIR", "DATA_NAME", "GenerationError", "HEADER_NAME", "MODEL_FILES", "SOURCE_NAME", "robot_data_header",
           "robot_sources", "write_robot_sources"]
