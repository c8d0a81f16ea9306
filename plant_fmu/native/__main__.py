"""``python -m plant_fmu.native OUT_DIR``: write diamond_robot.h, diamond_robot.c and robot_data.h into OUT_DIR."""
import sys

from .generate import main

sys.exit(main())
