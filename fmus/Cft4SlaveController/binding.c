/* Cft4SlaveController: coordination controller (2), observers (4), (6), master estimates (8), sampled at the
 * communication step, with the controller's own model of the CFT surrogate (shared/rigid_slave_controller_role.h). */
#include "fmi/fmu_model.h"
#include "cft4_family.h"
#include "rigid_slave_controller_role.h"
