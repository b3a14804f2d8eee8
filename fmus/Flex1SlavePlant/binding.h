/* Private state of Flex1SlavePlant. */
#ifndef BINDING_H
#define BINDING_H
#include "flex/flexible_joint.h"
typedef struct {
    double x[FLEX_NX];   /* q, q', theta, theta' */
} ModelInternal;
#endif
