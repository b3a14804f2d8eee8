/* The cost of one step phase on the native loop's pool (orchestrator/native/pool.c), without FMUs: pool_run
 * with T threads over n tasks of a fixed amount of arithmetic, against the same tasks in a plain loop, for some
 * spin times of the waits. Also the ratio for "work" tasks, like FMU steps of a few microseconds.
 *     make pool-cost && build/bench/pool_cost [threads] [rounds]
 * Prints per spin time: ns per empty run (the barrier's round trip), ns per run of 2 and 33 tasks of ~2 us, and
 * the sequential time of the same tasks. Not run by the tests (timings). */
#define _GNU_SOURCE
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "pool.h"

static volatile double sink[64 * 256];

static __attribute__((noinline)) void work(void *context, int32_t task)
{
    int32_t loops = *(const volatile int32_t *)context;
    double x = task + sink[task * 8];            /* read: not hoisted out of the rounds */
    for (int32_t i = 0; i < loops; i++)
        x = x * 0.999999 + 1e-6;
    sink[task * 8] = x;              /* one cache line per task */
}

static double run_ns(StepPool *pool, int32_t n_tasks, int32_t loops, int rounds)
{
    int64_t start = pool_now_ns();
    for (int r = 0; r < rounds; r++) {
        if (pool != NULL)
            pool_run(pool, work, &loops, n_tasks);
        else
            for (int32_t t = 0; t < n_tasks; t++)
                work(&loops, t);
    }
    return (double)(pool_now_ns() - start) / rounds;
}

int main(int argc, char **argv)
{
    int32_t threads = argc > 1 ? atoi(argv[1]) : 2;
    setvbuf(stdout, NULL, _IOLBF, 0);
    int rounds = argc > 2 ? atoi(argv[2]) : 20000;
    const int64_t spins[] = {0, 1000, 5000, 20000, 100000};
    int32_t loops = 1;
    /* calibrate: loops for ~2 us per task */
    while (run_ns(NULL, 1, loops, 200) < 2000.0 && loops < (1 << 28))
        loops *= 2;
    printf("threads %d, rounds %d, task ~%.2f us\n", threads, rounds, run_ns(NULL, 1, loops, 200) / 1000.0);
    printf("%10s %12s %14s %14s %16s %16s %8s\n", "spin ns", "empty ns", "2 tasks ns", "seq 2 ns", "33 tasks ns",
           "seq 33 ns", "sleeps");
    for (size_t k = 0; k < sizeof spins / sizeof spins[0]; k++) {
        StepPool *pool = pool_start(threads, spins[k]);
        if (pool == NULL) {
            fprintf(stderr, "pool_cost: no pool\n");
            return 1;
        }
        double empty = run_ns(pool, threads, 0, rounds);
        double two = run_ns(pool, 2, loops, rounds / 4);
        double seq_two = run_ns(NULL, 2, loops, rounds / 4);
        double many = run_ns(pool, 33, loops, rounds / 16);
        double seq_many = run_ns(NULL, 33, loops, rounds / 16);
        printf("%10lld %12.0f %14.0f %14.0f %16.0f %16.0f %8lld\n", (long long)spins[k], empty, two, seq_two, many,
               seq_many, (long long)pool_sleeps(pool));
        pool_stop(pool);
    }
    return 0;
}
