/* ec_model.h of DiamondRobot.fmu: the FMI glue's view of the generated robot model
 * (diamond_robot.h by plant_fmu.native) and the generated variable map ec_robot_map.h. */
#ifndef EC_MODEL_H
#define EC_MODEL_H

#include "diamond_robot.h"
#include "eyecosim_fmi.h"

/* FMU state: the held inputs (phi*, gamma*, tau_cmd1, tau_cmd2) and (phi, gamma, phi_dot, gamma_dot);
 * the rest of RobotModel is rebuilt from the restored parameters. */
#define EC_MODEL_STATE_MAX 8
#define EC_MODEL_STATE_LAYOUT "robot v1: held phi*, gamma*, tau_cmd1, tau_cmd2; phi, gamma, phi_dot, gamma_dot"

typedef struct EcModel {
    RobotModel robot;
} EcModel;

#endif
