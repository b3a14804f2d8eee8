/* Flex1SlavePlant: the reduced flexible-joint model (1)-(3) of the n = 1 chain, integrated with RK4, torque held
 * over the step (shared/flex_slave_plant_role.h). */
#include "fmi/fmu_model.h"
#include "flex1_family.h"
#include "flex_slave_plant_role.h"
