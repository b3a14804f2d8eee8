/* Cft4FlexMasterRobot: the CFT robot with elastic belts (1)-(3) under feedback linearization (9)-(12) with the full
 * M(q) and the tracking law (15) per joint (shared/flex_master_role.h); continuous-time master. */
#include "fmi/fmu_model.h"
#include "cft4flex_family.h"

#include "flex_sine_trajectory.h"

#include "flex_master_role.h"
