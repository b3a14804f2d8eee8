/* Trajectory of the flexible generated masters (included after chain_flex_family.h, before flex_master_role.h):
 * one sine per joint, as Flex2 and Cft4Flex. */
#ifndef CHAIN_FLEX_TRAJECTORY_H
#define CHAIN_FLEX_TRAJECTORY_H
#include "flex_sine_trajectory.h"
#endif
