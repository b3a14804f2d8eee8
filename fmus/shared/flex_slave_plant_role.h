/* The slave-plant role of the flexible families: the plant role with the torque input tau held over the step. */
#ifndef FLEX_SLAVE_PLANT_ROLE_H
#define FLEX_SLAVE_PLANT_ROLE_H
#include "flex_plant_role.h"

Status model_check_parameters(ModelInstance *inst) { return check_plant(inst); }
void model_initialize(ModelInstance *inst) { initialize_plant(fmu_data(inst)); }
void model_update_outputs(ModelInstance *inst) { plant_outputs(fmu_data(inst)); }

Status model_do_step(ModelInstance *inst, double t, double h)
{
    FlexModel model;
    if (model_of(fmu_data(inst), &model) != FLEX_OK) {
        fmu_log_error(inst, "doStep at t = %g: invalid robot parameters", t);
        return STATUS_ERROR;
    }
    return step_flex(inst, t, h, &model, NULL, fmu_data(inst)->tau);
}
#endif
