#include "fmi/internal_rate.h"

#include <float.h>
#include <math.h>
#include <string.h>

#define RATE_ULPS 8.0             /* "a few ulps": a time this close to a tick is on it */
#define MAX_STEP_TOLERANCE 1e-9   /* max_step: h / P within this (relative) above an integer needs no extra step */

double internal_rate_tick_time(const RateClock *c, uint64_t k)
{
    return c->start + (double)k * c->period;
}

/* The rounding of t0 + n h against t0 + k P: a few ulps of the largest magnitude involved. */
static double few_ulps(const RateClock *c, double x)
{
    return RATE_ULPS * DBL_EPSILON * fmax(fmax(fabs(x), fabs(c->start)), c->period);
}

/* The tick nearest to x in *k; whether x lies within a few ulps of it. */
static int on_tick(const RateClock *c, double x, uint64_t *k)
{
    double r = floor((x - c->start) / c->period + 0.5);
    if (!(r >= 0.0) || r > 9.0e15) return 0;
    *k = (uint64_t)r;
    return fabs(x - internal_rate_tick_time(c, *k)) <= few_ulps(c, internal_rate_tick_time(c, *k));
}

/* The last tick at or before x (x >= start). The corrections of the rounded quotient are bounded: at times so
 * large that ticks round together (ulp(t) > P) the grid cannot be resolved and the nearest candidate is kept. */
static uint64_t tick_below(const RateClock *c, double x)
{
    double r = floor((x - c->start) / c->period);
    uint64_t k = r > 0.0 ? (uint64_t)(r < 9.0e15 ? r : 9.0e15) : 0;
    int n;
    for (n = 0; n < 4 && k > 0 && internal_rate_tick_time(c, k) > x; n++) k--;
    for (n = 0; n < 4 && internal_rate_tick_time(c, k + 1) <= x; n++) k++;
    return k;
}

/* Servo: a held head up to the next tick when the step starts between ticks, then the ticks before the end. */
static void plan_servo(const RateClock *c, const RateStep *s, double end, int end_on_tick, uint64_t end_tick,
                       double span, RatePlan *p)
{
    const double a = s->time;
    uint64_t k = c->tick, last, ticks;
    double next = internal_rate_tick_time(c, k);
    if (fabs(a - next) > few_ulps(c, next)) {   /* between ticks: the last sample is held up to tick k */
        p->head = 1;
        p->head_t = a;
        if (end_on_tick ? end_tick <= k : end < next) {
            p->head_h = end_on_tick ? next - a : span;
            p->count = 1;
            p->tick = k;
            return;
        }
        p->head_h = next - a;
    }
    p->first_tick = k;
    if (end_on_tick) {
        ticks = end_tick > k ? end_tick - k : 0;
        p->last_h = c->period;
    } else {
        last = tick_below(c, end);
        ticks = last >= k ? last - k + 1 : 0;
        p->last_h = end - internal_rate_tick_time(c, last);
    }
    p->count = (uint64_t)p->head + ticks;
    p->tick = k + ticks;
}

/* max_step: steps of P on the grid when the step starts and ends on it, else ceil(h / P) equal steps. */
static void plan_maximum(const RateClock *c, const RateStep *s, int end_on_tick, uint64_t end_tick, double span,
                         RatePlan *p)
{
    uint64_t k;
    double n;
    if (end_on_tick && on_tick(c, s->time, &k) && end_tick >= k) {
        p->grid = 1;
        p->first_tick = k;
        p->count = end_tick - k;
        return;
    }
    n = ceil(span / c->period * (1.0 - MAX_STEP_TOLERANCE));
    if (n < 1.0) n = 1.0;
    p->sub_t = s->time;
    p->sub_h = span / n;
    p->count = (uint64_t)n;
}

RatePlan internal_rate_plan(const RateClock *c, const RateStep *s)
{
    RatePlan p;
    uint64_t end_tick = 0;
    int end_on_tick = 0;
    double end = s->end, span = s->h;
    memset(&p, 0, sizeof p);
    p.end = s->end;
    p.tick = c->tick;
    if (c->kind == INTERNAL_STEP_NONE || !(c->period > 0.0)) {
        p.sub_t = s->time;
        p.sub_h = s->h;
        p.count = 1;
        return p;
    }
    if (s->h / c->period > INTERNAL_RATE_MAX_STEPS) {
        p.error = RATE_TOO_MANY_STEPS;
        p.steps = ceil(s->h / c->period);
        return p;
    }
    if (on_tick(c, s->end, &end_tick)) {   /* the FMU's own end: its time stays origin + n h */
        end_on_tick = 1;
        end = internal_rate_tick_time(c, end_tick);
    } else if (on_tick(c, s->importer_end, &end_tick)) {   /* the importer's end (its t += h drift) */
        end_on_tick = 1;
        end = internal_rate_tick_time(c, end_tick);
        p.end_reset = 1;
        p.end = end > s->time ? end : s->time;
        span = p.end - s->time;
        if (!(span > 0.0)) return p;   /* already there: nothing to integrate */
    }
    if (c->kind == INTERNAL_STEP_SERVO) plan_servo(c, s, end, end_on_tick, end_tick, span, &p);
    else plan_maximum(c, s, end_on_tick, end_tick, span, &p);
    return p;
}

RateSegment internal_rate_segment(const RateClock *c, const RatePlan *p, uint64_t i)
{
    RateSegment seg;
    uint64_t j;
    seg.sample = 0;
    if (c->kind == INTERNAL_STEP_SERVO && c->period > 0.0) {
        if (p->head && i == 0) {
            seg.t = p->head_t;
            seg.h = p->head_h;
            return seg;
        }
        j = i - (uint64_t)p->head;
        seg.t = internal_rate_tick_time(c, p->first_tick + j);
        seg.h = i + 1 == p->count ? p->last_h : c->period;
        seg.sample = 1;
    } else if (p->grid) {
        seg.t = internal_rate_tick_time(c, p->first_tick + i);
        seg.h = c->period;
    } else {
        seg.t = p->sub_t + (double)i * p->sub_h;
        seg.h = p->sub_h;
    }
    return seg;
}

int internal_rate_holding(const RateClock *c, double t)
{
    double next;
    if (c->kind != INTERNAL_STEP_SERVO || !(c->period > 0.0) || c->tick == 0) return 0;
    next = internal_rate_tick_time(c, c->tick);
    return fabs(t - next) > few_ulps(c, next);
}

int internal_rate_consistent(const RateClock *c, double t)
{
    double next, previous;
    if (c->kind != INTERNAL_STEP_SERVO || !(c->period > 0.0)) return c->tick == 0;
    if (c->tick > (1ull << 53)) return 0;
    next = internal_rate_tick_time(c, c->tick);
    if (t > next + few_ulps(c, next)) return 0;
    if (c->tick == 0) return 1;
    previous = internal_rate_tick_time(c, c->tick - 1);
    return t >= previous - few_ulps(c, previous);
}
