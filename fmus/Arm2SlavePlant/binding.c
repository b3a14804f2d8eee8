/* Arm2SlavePlant: the 2-link arm (13) with friction (14) under a held torque (shared/rigid_slave_plant_role.h). */
#include "fmi/fmu_model.h"
#include "arm2_family.h"
#include "rigid_slave_plant_role.h"
