"""The sources of the native DiamondRobot.fmu, listed in one place: the hand-written C in ``c/`` (the
model and its FMI face) and the names of the two generated headers.

The model (`MODEL_FILES`, with the generated `DATA_NAME`) compiles on its own (``python -m
plant_fmu.native OUT_DIR``, the sanitizer tests); the FMU adds its face (`FMU_FILES`, `FMU_HEADER` as
``ec_model.h``) and the generated `MAP_NAME` (`fmu.robot_map_header`).
"""
from __future__ import annotations

from pathlib import Path

__all__ = ["C_DIR", "HEADER_NAME", "SOURCE_NAME", "DATA_NAME", "MAP_NAME", "MODEL_FILES", "FMU_FILES", "FMU_HEADER"]

#: The hand-written C of the native DiamondRobot.fmu.
C_DIR = Path(__file__).resolve().parent / "c"
HEADER_NAME = "diamond_robot.h"
SOURCE_NAME = "diamond_robot.c"
#: Generated: the model's data (`generate.robot_data_header`) and the FMU's variable map (`fmu.robot_map_header`).
DATA_NAME = "robot_data.h"
MAP_NAME = "ec_robot_map.h"
#: The hand-written model (``diamond_robot.h`` is its API).
MODEL_FILES = (HEADER_NAME, "robot_internal.h", SOURCE_NAME, "robot_dynamics.c", "robot_text.c", "robot_state.c",
               "robot_jacobian.c")
#: The hand-written FMI face: co-simulation (``robot_model.c``) and Model Exchange (``robot_me.c``).
FMU_FILES = ("robot_model.c", "robot_me.c")
#: The face's ``ec_model.h`` (the glue includes it under that name).
FMU_HEADER = "ec_model_robot.h"
