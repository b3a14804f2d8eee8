/* Private state: see shared/rigid_plant_state.h. */
#include "rigid_plant_state.h"
