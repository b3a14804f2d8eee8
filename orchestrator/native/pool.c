/* pool: the worker threads of the stepping loop (pool.h). pthreads, gcc's __atomic builtins, Linux futexes.
 *
 * One run: the caller writes the job, resets the count of tasks done, publishes the ticket (run number, task
 * count, next task: one 64-bit word, release) and raises the epoch, waking the sleeping workers. Everyone takes
 * tasks by a compare-and-swap on the ticket, which fails for a thread that comes late (another run's number or
 * no task left), so a worker the machine has not scheduled yet never holds the caller back: the run ends when
 * every task is done, not when every worker has come. A waiter spins spin_ns on its word first (the next step
 * usually comes within microseconds), then sleeps on it; the sleeper counts and the futex value check close the
 * gap between the check and the sleep. */
#define _GNU_SOURCE
#include "pool.h"

#include <limits.h>
#include <sched.h>
#include <linux/futex.h>
#include <pthread.h>
#include <stdlib.h>
#include <sys/syscall.h>
#include <time.h>
#include <unistd.h>

#define LINE 64

/* ticket: run number (high 32 bits), task count (16 bits), next task (low 16 bits) */
#define TICKET(run, count, next) (((uint64_t)(uint32_t)(run) << 32) | ((uint64_t)(count) << 16) | (uint64_t)(next))
#define TICKET_COUNT(t) ((int32_t)(((t) >> 16) & 0xffff))
#define TICKET_NEXT(t) ((int32_t)((t) & 0xffff))

struct StepPool {
    int32_t n_threads;       /* the caller and n_threads - 1 workers */
    int64_t spin_ns;
    pthread_t *threads;
    PoolTask task;           /* the job of the current run (written before the ticket is published) */
    void *context;
    uint32_t run;            /* wraps (unsigned) */
    int32_t stop;
    uint64_t ticket __attribute__((aligned(LINE)));
    int32_t epoch __attribute__((aligned(LINE)));      /* workers wait on it */
    int32_t sleepers;
    int32_t done __attribute__((aligned(LINE)));       /* tasks done in the current run (the caller waits) */
    int32_t caller_sleeping;
    int64_t sleeps;
};

static void futex_wait(int32_t *word, int32_t value)
{
    syscall(SYS_futex, word, FUTEX_WAIT_PRIVATE, value, NULL, NULL, 0);
}

static void futex_wake(int32_t *word, int32_t count)
{
    syscall(SYS_futex, word, FUTEX_WAKE_PRIVATE, count, NULL, NULL, 0);
}

int64_t pool_now_ns(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (int64_t)t.tv_sec * 1000000000 + t.tv_nsec;
}

static void relax(void)
{
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();
#endif
}

/* Spins until (*word == value) == equal, at most spin_ns: 1 if it came, 0 if not (yet). */
static int spin(const int32_t *word, int32_t value, int equal, int64_t spin_ns)
{
    int64_t start = 0;
    for (uint32_t i = 0;; i++) {
        if ((__atomic_load_n(word, __ATOMIC_ACQUIRE) == value) == equal)
            return 1;
        if ((i & 63) == 0) {
            int64_t t = pool_now_ns();
            if (i == 0)
                start = t;
            else if (t - start >= spin_ns)
                return 0;
        }
        relax();
    }
}

/* One round of a wait for another task: a pause; every 256, a look at the clock: after WAIT_SLOW ns the core
 * is yielded (its writer may wait for it), after WAIT_NAP ns the waiter naps (a loaded machine: the writer may
 * be runnable but not running, and a yield often gives it no core). 1 once the wait is slow. */
#define WAIT_SLOW 30000
#define WAIT_NAP 200000
static int wait_round(uint32_t i, int64_t *started)
{
    relax();
    if ((i & 255) != 0)
        return 0;
    int64_t now = pool_now_ns();
    if (*started == 0)
        *started = now;
    if (now - *started < WAIT_SLOW)
        return 0;
    if (now - *started < WAIT_NAP) {
        sched_yield();
        return 1;
    }
    struct timespec nap = {0, 20000};
    nanosleep(&nap, NULL);
    return 1;
}

int pool_wait_for(const int64_t *word, int64_t value)
{
    int64_t started = 0;
    int slow = 0;
    for (uint32_t i = 1; __atomic_load_n(word, __ATOMIC_ACQUIRE) != value; i++)
        slow |= wait_round(i, &started);
    return slow;
}

int pool_wait_until(const int64_t *word, int64_t value, const int64_t *abort)
{
    int64_t started = 0;
    int slow = 0;
    for (uint32_t i = 1; __atomic_load_n(word, __ATOMIC_ACQUIRE) < value; i++) {
        if (__atomic_load_n(abort, __ATOMIC_ACQUIRE))
            return 0;
        slow |= wait_round(i, &started);
    }
    return 1 + slow;
}

/* Takes and runs tasks of the current run until none is left. */
static void take_tasks(StepPool *p)
{
    uint64_t t = __atomic_load_n(&p->ticket, __ATOMIC_ACQUIRE);
    while (TICKET_NEXT(t) < TICKET_COUNT(t)) {
        if (!__atomic_compare_exchange_n(&p->ticket, &t, t + 1, 1, __ATOMIC_ACQ_REL, __ATOMIC_ACQUIRE))
            continue;                /* t is the ticket now: try again */
        p->task(p->context, TICKET_NEXT(t));
        if (__atomic_add_fetch(&p->done, 1, __ATOMIC_SEQ_CST) == TICKET_COUNT(t) &&
            __atomic_load_n(&p->caller_sleeping, __ATOMIC_SEQ_CST))
            futex_wake(&p->done, 1);
        t = __atomic_load_n(&p->ticket, __ATOMIC_ACQUIRE);
    }
}

static void wait_epoch(StepPool *p, int32_t seen)
{
    if (spin(&p->epoch, seen, 0, p->spin_ns))
        return;
    for (;;) {
        __atomic_add_fetch(&p->sleepers, 1, __ATOMIC_SEQ_CST);
        if (__atomic_load_n(&p->epoch, __ATOMIC_SEQ_CST) == seen) {
            futex_wait(&p->epoch, seen);
            __atomic_add_fetch(&p->sleeps, 1, __ATOMIC_RELAXED);
        }
        __atomic_sub_fetch(&p->sleepers, 1, __ATOMIC_SEQ_CST);
        if (__atomic_load_n(&p->epoch, __ATOMIC_SEQ_CST) != seen)
            return;
    }
}

static void *worker(void *argument)
{
    StepPool *p = argument;
    for (;;) {
        int32_t seen = __atomic_load_n(&p->epoch, __ATOMIC_ACQUIRE);
        if (__atomic_load_n(&p->stop, __ATOMIC_ACQUIRE))
            return NULL;
        take_tasks(p);
        wait_epoch(p, seen);
    }
}

static void raise_epoch(StepPool *p)
{
    __atomic_add_fetch(&p->epoch, 1, __ATOMIC_SEQ_CST);
    if (__atomic_load_n(&p->sleepers, __ATOMIC_SEQ_CST))
        futex_wake(&p->epoch, INT_MAX);
}

void pool_run(StepPool *p, PoolTask task, void *context, int32_t n_tasks)
{
    if (n_tasks <= 0)
        return;
    p->task = task;                  /* no thread reads these now: every task of the last run is done */
    p->context = context;
    p->run++;
    __atomic_store_n(&p->done, 0, __ATOMIC_RELAXED);
    __atomic_store_n(&p->ticket, TICKET(p->run, n_tasks, 0), __ATOMIC_RELEASE);
    raise_epoch(p);
    take_tasks(p);
    if (spin(&p->done, n_tasks, 1, p->spin_ns))
        return;
    __atomic_store_n(&p->caller_sleeping, 1, __ATOMIC_SEQ_CST);
    for (;;) {
        int32_t done = __atomic_load_n(&p->done, __ATOMIC_SEQ_CST);
        if (done == n_tasks)
            break;
        futex_wait(&p->done, done);
        __atomic_add_fetch(&p->sleeps, 1, __ATOMIC_RELAXED);
    }
    __atomic_store_n(&p->caller_sleeping, 0, __ATOMIC_RELAXED);
}

void pool_stop(StepPool *p)
{
    if (p == NULL)
        return;
    __atomic_store_n(&p->stop, 1, __ATOMIC_RELEASE);
    raise_epoch(p);
    for (int32_t i = 0; i < p->n_threads - 1; i++)
        pthread_join(p->threads[i], NULL);
    free(p->threads);
    free(p);
}

StepPool *pool_start(int32_t n_threads, int64_t spin_ns)
{
    StepPool *p = NULL;
    if (n_threads < 2 || posix_memalign((void **)&p, LINE, sizeof *p) != 0)
        return NULL;
    *p = (StepPool){.n_threads = 1, .spin_ns = spin_ns};
    p->threads = calloc((size_t)n_threads - 1, sizeof *p->threads);
    if (p->threads == NULL) {
        free(p);
        return NULL;
    }
    for (int32_t i = 0; i < n_threads - 1; i++) {
        if (pthread_create(&p->threads[i], NULL, worker, p) != 0) {
            pool_stop(p);            /* the ones made so far */
            return NULL;
        }
        p->n_threads++;
    }
    return p;
}

int32_t pool_threads(const StepPool *p)
{
    return p == NULL ? 1 : p->n_threads;
}

int64_t pool_sleeps(const StepPool *p)
{
    return p == NULL ? 0 : __atomic_load_n(&p->sleeps, __ATOMIC_RELAXED);
}
