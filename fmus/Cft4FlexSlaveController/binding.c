/* Cft4FlexSlaveController: observers (21), (23)-(24) and control law (17)-(20) for the CFT robot with elastic belts,
 * with M', M'', N', N'' of the controller's model along the estimated motion (shared/flex_slave_controller_role.h). */
#include "fmi/fmu_model.h"
#include "cft4flex_family.h"
#include "flex_slave_controller_role.h"
