/* Flex2SlavePlant: the two-link flexible-joint arm (1)-(3), torque held over the step
 * (shared/flex_slave_plant_role.h). */
#include "fmi/fmu_model.h"
#include "flex2_family.h"
#include "flex_slave_plant_role.h"
