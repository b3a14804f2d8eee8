/* Private state of the flexible plant and master FMUs (binding.h of each includes it). */
#ifndef FLEX_PLANT_STATE_H
#define FLEX_PLANT_STATE_H
#include "flex/flexible_chain.h"
typedef struct {
    double x[4 * FLEX_MAX_DOF];   /* q, q', theta, theta' (blocks of n) */
} ModelInternal;
#endif
