/* ec_model.h of DiamondRobot.fmu: the FMI glue's view of the robot model (c/diamond_robot.h with
 * the generated robot_data.h, plant_fmu.native) and the generated variable map ec_robot_map.h.
 * The model also implements Model Exchange (robot_me.c on the glue's instance). */
#ifndef EC_MODEL_H
#define EC_MODEL_H

#include "diamond_robot.h"
#include "eyecosim_fmi.h"

#define EC_MODEL_EXCHANGE 1

/* FMU state: the held inputs (phi*, gamma*, tau_cmd1, tau_cmd2) and (phi, gamma, phi_dot, gamma_dot);
 * the rest of RobotModel is rebuilt from the restored parameters. */
#define EC_MODEL_STATE_MAX 8
#define EC_MODEL_STATE_LAYOUT "robot v1: held phi*, gamma*, tau_cmd1, tau_cmd2; phi, gamma, phi_dot, gamma_dot"

/* Model Exchange modes after fmi2ExitInitializationMode (FMI 2.0 sec. 3.2.3). */
enum { EC_ME_NONE = 0, EC_ME_EVENT, EC_ME_CONTINUOUS };

typedef struct EcModel {
    RobotModel robot;
    int me_mode;      /* EC_ME_*: set by ec_model_exit_init and robot_me.c */
    double me_time;   /* fmi2SetTime (the model is autonomous: kept for the messages) */
} EcModel;

/* robot_model.c: hold the current inputs (Model Exchange: they act at once); ROBOT_ERROR and the
 * message if one is not finite. */
int ec_robot_hold_inputs(EcModel *m, const EcVars *v, char *msg, size_t n);

#endif
