/* The slave-plant role of the rigid families: the plant role with the torque input tau held over the step. */
#ifndef RIGID_SLAVE_PLANT_ROLE_H
#define RIGID_SLAVE_PLANT_ROLE_H
#include "rigid_plant_role.h"

Status model_check_parameters(ModelInstance *inst) { return check_plant(inst); }
void model_initialize(ModelInstance *inst) { initialize_plant(fmu_data(inst)); }
void model_update_outputs(ModelInstance *inst) { plant_outputs(fmu_data(inst)); }
Status model_do_step(ModelInstance *inst, double t, double h) { return step_plant(inst, t, h, fmu_data(inst)->tau); }
#endif
