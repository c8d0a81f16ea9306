"""``python -m plant_fmu.native OUT_DIR``: write diamond_robot.h and diamond_robot.c into OUT_DIR."""
import sys

from .generate import main

sys.exit(main())
