/* Arm2SlaveController: coordination controller (2), observers (4), (6), master estimates (8), sampled at the
 * communication step, with the controller's own model of the slave arm (shared/rigid_slave_controller_role.h). */
#include "fmi/fmu_model.h"
#include "arm2_family.h"
#include "rigid_slave_controller_role.h"
