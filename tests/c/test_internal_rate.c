/* The internal-rate planner (src_c/fmi/internal_rate.c): a pure function of the FMU's clock and one step.
 * Facts checked: whole multiples run whole periods at start + k P (exactly the old plan); any step runs every tick
 * inside it exactly once, at the exact tick time, and integrates contiguously to its end; an end within a few ulps
 * of a tick (an importer adding h) ends on it; too long a step is refused with its count. */
#include <float.h>
#include <stdint.h>

#include "fmi/internal_rate.h"
#include "unit.h"

#define P 5e-4

static RateClock servo(uint64_t tick)
{
    RateClock c;
    c.kind = INTERNAL_STEP_SERVO;
    c.period = P;
    c.start = 0.0;
    c.tick = tick;
    return c;
}

static RateStep step_of(double time, double h)
{
    RateStep s;
    s.time = time;
    s.h = h;
    s.end = time + h;
    s.importer_end = time + h;
    return s;
}

static void whole_multiples_run_whole_periods_on_the_grid(void)
{
    int m;
    for (m = 1; m <= 40; m++) {
        RateClock c = servo(6);
        RateStep s = step_of(6 * P, m * P);
        RatePlan p = internal_rate_plan(&c, &s);
        uint64_t i;
        CHECK(p.error == RATE_OK && !p.head && !p.end_reset);
        CHECK(p.count == (uint64_t)m && p.tick == (uint64_t)(6 + m));
        for (i = 0; i < p.count; i++) {
            RateSegment seg = internal_rate_segment(&c, &p, i);
            CHECK(seg.sample && seg.h == P && seg.t == 0.0 + (double)(6 + i) * P);
        }
    }
}

static void a_step_between_ticks_holds_then_samples(void)
{
    RateClock c = servo(0);
    RateStep s = step_of(0.0, 7e-4);
    RatePlan p = internal_rate_plan(&c, &s);
    RateSegment seg;
    CHECK(p.count == 2 && !p.head && p.tick == 2);   /* ticks 0 and 1; tick 1 integrates 0.2 ms */
    seg = internal_rate_segment(&c, &p, 1);
    CHECK(seg.sample && seg.t == P);
    CHECK_CLOSE(seg.h, 2e-4, 1e-18);
    c.tick = p.tick;
    s = step_of(7e-4, 7e-4);
    p = internal_rate_plan(&c, &s);
    CHECK(p.count == 2 && p.head && p.tick == 3);    /* held 0.3 ms up to tick 2, then tick 2 for 0.4 ms */
    seg = internal_rate_segment(&c, &p, 0);
    CHECK(!seg.sample && seg.t == 7e-4);
    CHECK_CLOSE(seg.h, 3e-4, 1e-18);
    seg = internal_rate_segment(&c, &p, 1);
    CHECK(seg.sample && seg.t == 2 * P);
    CHECK_CLOSE(seg.h, 4e-4, 1e-18);
    CHECK(internal_rate_holding(&c, 7e-4) == 1);
    c.tick = 3;
    CHECK(internal_rate_holding(&c, 1.4e-3) == 1 && internal_rate_holding(&c, 3 * P) == 0);
}

/* A run of varying steps, the time kept as the framework keeps it (origin + n h, a new origin per step size). */
static void any_step_sequence_samples_every_tick_once(const double *steps, int nsteps, int repeat)
{
    RateClock c = servo(0);
    double origin = 0.0, size = 0.0, time = 0.0, covered = 0.0;
    uint64_t count = 0, expected_tick = 0;
    int r, k;
    for (r = 0; r < repeat; r++) {
        for (k = 0; k < nsteps; k++) {
            double h = steps[k];
            RateStep s;
            RatePlan p;
            uint64_t i;
            if (h != size) { origin = time; size = h; count = 0; }
            s.time = time;
            s.h = h;
            s.end = origin + (double)(count + 1) * h;
            s.importer_end = time + h;
            p = internal_rate_plan(&c, &s);
            CHECK(p.error == RATE_OK);
            for (i = 0; i < p.count; i++) {
                RateSegment seg = internal_rate_segment(&c, &p, i);
                CHECK_CLOSE(seg.t, covered, 8 * DBL_EPSILON * (covered > 1.0 ? covered : 1.0));
                if (seg.sample) {
                    CHECK(seg.t == (double)expected_tick * P);
                    expected_tick++;
                }
                CHECK(seg.h > 0.0 && seg.h <= P);
                covered = seg.t + seg.h;
            }
            if (p.end_reset) { origin = p.end; count = 0; } else count++;
            time = origin + (double)count * h;
            c.tick = p.tick;
            CHECK(p.tick == expected_tick);
            CHECK_CLOSE(covered, time, 8 * DBL_EPSILON * (time > 1.0 ? time : 1.0));
            CHECK(internal_rate_consistent(&c, time));
        }
    }
    /* every tick up to the end sampled: the next one lies after the end (or on it) */
    CHECK((double)expected_tick * P >= time - 8 * DBL_EPSILON * time);
    CHECK((double)(expected_tick - 1) * P < time);
}

static void the_drifting_last_step_of_an_importer_ends_on_the_tick(void)
{
    /* OMSimulator: t += h left t = 10 - 5.47e-14 after 20000 steps of 0.5 ms; the FMU is at 10 (tick 20000 due) */
    RateClock c = servo(20000);
    RateStep s;
    RatePlan p;
    double t = 10.0 - 5.4733995114020217e-14, h = 10.0 - t;
    s.time = 10.0;
    s.h = h;
    s.end = 10.0 + h;
    s.importer_end = t + h;
    p = internal_rate_plan(&c, &s);
    CHECK(p.error == RATE_OK && p.count == 0 && p.end_reset && p.end == 10.0 && p.tick == 20000);
    /* an importer that drifted the other way ends a 0.5 ms step within ulps of the tick: no partial step left */
    s.time = 10.0 - P;
    s.h = P;
    s.end = s.time + P;
    s.importer_end = 10.0 + 4 * DBL_EPSILON;
    c.tick = 19999;
    p = internal_rate_plan(&c, &s);
    CHECK(p.count == 1 && p.tick == 20000 && internal_rate_segment(&c, &p, 0).h == P);
}

static void too_long_a_step_is_refused_with_its_count(void)
{
    RateClock c = servo(0);
    RateStep s = step_of(0.0, 1000.0);
    RatePlan p = internal_rate_plan(&c, &s);
    CHECK(p.error == RATE_TOO_MANY_STEPS && p.steps == 2.0e6);
    c.kind = INTERNAL_STEP_MAXIMUM;
    p = internal_rate_plan(&c, &s);
    CHECK(p.error == RATE_TOO_MANY_STEPS);
}

static void max_step_on_the_grid_or_equal_steps(void)
{
    RateClock c = servo(0);
    RateStep s = step_of(3 * P, 4 * P);
    RatePlan p;
    RateSegment seg;
    c.kind = INTERNAL_STEP_MAXIMUM;
    p = internal_rate_plan(&c, &s);
    CHECK(p.grid && p.count == 4);
    seg = internal_rate_segment(&c, &p, 3);
    CHECK(seg.t == 6 * P && seg.h == P && !seg.sample);
    s = step_of(3 * P, 7e-4);
    p = internal_rate_plan(&c, &s);
    CHECK(!p.grid && p.count == 2);
    seg = internal_rate_segment(&c, &p, 1);
    CHECK(seg.t == 3 * P + 7e-4 / 2 && seg.h == 7e-4 / 2);
    CHECK(p.tick == 0 && internal_rate_consistent(&c, 1.0) && !internal_rate_holding(&c, 1.0));
    c.kind = INTERNAL_STEP_NONE;
    p = internal_rate_plan(&c, &s);
    CHECK(p.count == 1 && internal_rate_segment(&c, &p, 0).h == 7e-4);
}

static void a_restored_tick_must_match_the_time(void)
{
    RateClock c = servo(3);
    CHECK(internal_rate_consistent(&c, 1.2e-3) && internal_rate_consistent(&c, 3 * P));
    CHECK(!internal_rate_consistent(&c, 2e-3) && !internal_rate_consistent(&c, 0.5e-3));
    c.tick = 0;
    CHECK(internal_rate_consistent(&c, 0.0) && !internal_rate_consistent(&c, 1e-4));
}

/* Times at which the grid cannot be resolved (ulp(t) >= P) or steps far below an ulp: bounded plans, no overflow
 * (this binary runs under UBSan with float-cast-overflow). */
static void unresolvable_grids_give_bounded_plans(void)
{
    static const double starts[] = {-1e300, -1e13, 0.0, 1e10, 1e13, 1e300};
    static const double steps[] = {1e-300, 1e-20, 5e-4, 7e-4, 499.0};
    int i, j, k;
    for (i = 0; i < 6; i++) {
        for (j = 0; j < 5; j++) {
            for (k = 0; k < 3; k++) {
                RateClock c = servo((uint64_t)k);
                RateStep s;
                RatePlan p;
                c.start = starts[i];
                c.kind = k == 2 ? INTERNAL_STEP_MAXIMUM : INTERNAL_STEP_SERVO;
                s = step_of(internal_rate_tick_time(&c, c.tick) + (k == 1 ? 1e-4 : 0.0), steps[j]);
                p = internal_rate_plan(&c, &s);
                CHECK(p.error == RATE_OK && p.count <= 1000002u);
                if (p.count > 0) {
                    RateSegment seg = internal_rate_segment(&c, &p, p.count - 1);
                    CHECK(seg.h >= 0.0 && seg.h <= steps[j] + P);
                }
            }
        }
    }
}

int main(void)
{
    static const double mixed[] = {3e-4, 7e-4, 1.234e-3, 5e-4, 1e-3, 1e-7, 2.5e-3, 4.9e-4, 5.1e-4};
    static const double oddly[] = {3e-4};
    static const double seven[] = {7e-4};
    whole_multiples_run_whole_periods_on_the_grid();
    a_step_between_ticks_holds_then_samples();
    any_step_sequence_samples_every_tick_once(mixed, 9, 300);
    any_step_sequence_samples_every_tick_once(oddly, 1, 20000);
    any_step_sequence_samples_every_tick_once(seven, 1, 20000);
    the_drifting_last_step_of_an_importer_ends_on_the_tick();
    too_long_a_step_is_refused_with_its_count();
    max_step_on_the_grid_or_equal_steps();
    a_restored_tick_must_match_the_time();
    unresolvable_grids_give_bounded_plans();
    return UNIT_DONE();
}
