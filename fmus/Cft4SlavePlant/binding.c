/* Cft4SlavePlant: the CFT surrogate (13) with friction (14) under a held torque (shared/rigid_slave_plant_role.h). */
#include "fmi/fmu_model.h"
#include "cft4_family.h"
#include "rigid_slave_plant_role.h"
