/* Internal rate of an FMU, independent of the communication step (fmus/fmubuild.py: servo_period, max_step).
 * A pure planner: from the FMU's clock and a communication step it computes the internal steps to run.
 * It calls nothing of the framework; instance.c owns the step, runs the plan and logs. */
#ifndef FMI_INTERNAL_RATE_H
#define FMI_INTERNAL_RATE_H

#include <stdint.h>

/* MODEL_INTERNAL_STEP_KIND of the generated model_variables.h (macros, so that #if can test them). */
#define INTERNAL_STEP_NONE 0
#define INTERNAL_STEP_SERVO 1
#define INTERNAL_STEP_MAXIMUM 2

#define INTERNAL_RATE_MAX_STEPS 1.0e6   /* per communication step (500 s at 0.5 ms); beyond this: refused */

/* The clock of an internal rate of period P: ticks (grid points) at start + k P, k an integer. */
typedef struct {
    int kind;              /* INTERNAL_STEP_* */
    double period;         /* P > 0 (ignored for INTERNAL_STEP_NONE) */
    double start;          /* start time of the run: tick 0 */
    uint64_t tick;         /* servo: index of the next tick to sample (ticks 0 .. tick-1 are sampled) */
} RateClock;

/* One communication step as the framework sees it. */
typedef struct {
    double time;           /* FMU time at the start (drift-free) */
    double h;              /* communicationStepSize > 0 */
    double end;            /* the FMU's own end of the step (drift-free grid origin + n h) */
    double importer_end;   /* currentCommunicationPoint + h, the importer's end */
} RateStep;

typedef enum { RATE_OK = 0, RATE_TOO_MANY_STEPS = 1 } RateError;

/* The internal steps of one communication step: an optional held head (the servo's command of the last sample
 * held up to the next tick), then `ticks` servo ticks (sample at start + j P, then integrate P; the last one
 * `last_h`), or for max_step `count` equal steps (on the grid when `grid`). */
typedef struct {
    RateError error;
    double steps;          /* RATE_TOO_MANY_STEPS: the internal steps h would take */
    uint64_t count;        /* internal steps in all (segments) */
    int head;              /* 1: segment 0 is held (no sample) from head_t over head_h */
    double head_t, head_h;
    uint64_t first_tick;   /* servo: first tick sampled; max_step on the grid: grid index of step 0 */
    double last_h;         /* servo: integration after the last tick sampled */
    double sub_t, sub_h;   /* max_step off the grid, none: equal steps of sub_h from sub_t */
    int grid;              /* max_step: steps of P at the grid times */
    double end;            /* FMU time after the step */
    int end_reset;         /* 1: the end was snapped to a tick through the importer's end: restart the grid */
    uint64_t tick;         /* servo: next tick after the step */
} RatePlan;

typedef struct {
    double t, h;           /* integrate from t over h */
    int sample;            /* servo: sample the control law at t first (t is a tick) */
} RateSegment;

/* The plan of one communication step. A step whose end lies within a few ulps of a tick (the drift of an
 * importer that adds h repeatedly) ends on it; the servo's phase is carried by clock->tick. */
RatePlan internal_rate_plan(const RateClock *clock, const RateStep *step);

/* Segment i (0 <= i < plan->count) of a plan. */
RateSegment internal_rate_segment(const RateClock *clock, const RatePlan *plan, uint64_t i);

/* Time of tick k. */
double internal_rate_tick_time(const RateClock *clock, uint64_t k);

/* Whether the servo holds the command of a sample at time t (t strictly between ticks, after tick 0). */
int internal_rate_holding(const RateClock *clock, double t);

/* Whether time t is consistent with the clock's next tick (a restored FMU state): tick k-1 <= t <= tick k. */
int internal_rate_consistent(const RateClock *clock, double t);
#endif
