/* Private state: see shared/rigid_controller_state.h. */
#include "rigid_controller_state.h"
