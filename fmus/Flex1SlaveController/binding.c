/* Flex1SlaveController: observers (21), (23)-(24) and control law (17)-(20) on the n = 1 flexible chain,
 * sampled at the communication step (shared/flex_slave_controller_role.h). */
#include "fmi/fmu_model.h"
#include "flex1_family.h"
#include "flex_slave_controller_role.h"
