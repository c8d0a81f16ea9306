/* ec_model.h of DiamondRobot.fmu: the FMI glue's view of the generated robot model
 * (c/diamond_robot.h with the generated robot_data.h, plant_fmu.native) and the generated variable map ec_robot_map.h. */
#ifndef EC_MODEL_H
#define EC_MODEL_H

#include "diamond_robot.h"
#include "eyecosim_fmi.h"

typedef struct EcModel {
    RobotModel robot;
} EcModel;

#endif
