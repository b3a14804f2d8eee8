/* Private state: see shared/flex_plant_state.h. */
#include "flex_plant_state.h"
