/* pool: a small persistent pool of worker threads for the stepping loop (stepper.c).
 *
 * pool_run hands n_tasks tasks (0 .. n_tasks-1, at most POOL_MAX_TASKS) to the caller and the workers, each
 * task taken once, and returns when every task is done (a worker that has not come yet takes none). Between
 * two runs the workers spin for spin_ns, then sleep on a futex; the caller waits for the end the same way.
 * Created once per run (pool_start), nothing is allocated per pool_run. */
#ifndef ROBOSYNC_POOL_H
#define ROBOSYNC_POOL_H

#include <stdint.h>

#define POOL_MAX_TASKS 65535

typedef void (*PoolTask)(void *context, int32_t task);

typedef struct StepPool StepPool;

/* A pool of n_threads - 1 workers besides the caller; NULL if n_threads < 2 or a thread cannot be made. */
StepPool *pool_start(int32_t n_threads, int64_t spin_ns);
void pool_run(StepPool *pool, PoolTask task, void *context, int32_t n_tasks);
void pool_stop(StepPool *pool);
int32_t pool_threads(const StepPool *pool);
/* counters for the benchmark: sleeps of the workers and of the caller (futex waits) */
int64_t pool_sleeps(const StepPool *pool);
/* Waits until *word == value (acquire): spins with pause, yields the core after a while, naps after longer
 * (never sleeps on a futex: the word's writer is another task of the same run, which some thread runs to its
 * end); 1 if the wait was slow (the writer was likely not running: pool.c WAIT_SLOW), else 0. */
int pool_wait_for(const int64_t *word, int64_t value);
/* Waits the same way until *word >= value (1, or 2 if slow) or *abort != 0 (0). */
int pool_wait_until(const int64_t *word, int64_t value, const int64_t *abort);
/* CLOCK_MONOTONIC in ns (for the step phase's timing) */
int64_t pool_now_ns(void);

#endif
