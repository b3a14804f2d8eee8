/* Cft4FlexSlavePlant: the CFT robot with elastic belts (1)-(3), torque held over the step
 * (shared/flex_slave_plant_role.h). */
#include "fmi/fmu_model.h"
#include "cft4flex_family.h"
#include "flex_slave_plant_role.h"
