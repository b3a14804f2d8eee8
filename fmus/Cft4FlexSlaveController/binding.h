/* Private state: see shared/flex_controller_state.h. */
#include "flex_controller_state.h"
