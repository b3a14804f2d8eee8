/* The floor of `make bench-hil`: a bare C loop waking at absolute 0.5 ms deadlines (clock_nanosleep
 * TIMER_ABSTIME on CLOCK_MONOTONIC, SCHED_FIFO and mlockall when permitted, no work), as the hil nodes'
 * can_node.c wakes. Prints, as JSON, the wake-up period jitter p50/p99/max (|interval - period|), the
 * lateness p99 and the fraction of wake-ups later than one period: what the machine's timer alone gives.
 *
 *     sleep_floor [seconds] [period_us]
 */
#define _GNU_SOURCE
#include <sched.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <time.h>

static int64_t now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000 + ts.tv_nsec;
}

static int compare(const void *a, const void *b)
{
    int64_t x = *(const int64_t *)a, y = *(const int64_t *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv)
{
    double seconds = argc > 1 ? atof(argv[1]) : 10.0;
    int64_t period = (argc > 2 ? atoll(argv[2]) : 500) * 1000;
    int64_t n = (int64_t)(seconds * 1e9 / (double)period);
    if (n < 2)
        n = 2;
    int64_t *wake = malloc(sizeof(int64_t) * (size_t)n), *jitter = malloc(sizeof(int64_t) * (size_t)n),
            *late = malloc(sizeof(int64_t) * (size_t)n);
    if (!wake || !jitter || !late)
        return 1;
    struct sched_param param = {.sched_priority = 10};
    int fifo = sched_setscheduler(0, SCHED_FIFO, &param) == 0;
    int locked = mlockall(MCL_CURRENT | MCL_FUTURE) == 0;
    prctl(PR_SET_TIMERSLACK, 1000, 0, 0, 0);
    int64_t origin = now_ns() + 1000000, missed = 0;
    for (int64_t i = 0; i < n; i++) {
        int64_t deadline = origin + i * period;
        struct timespec ts = {.tv_sec = (time_t)(deadline / 1000000000), .tv_nsec = (long)(deadline % 1000000000)};
        while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) != 0)
            ;
        wake[i] = now_ns();
        late[i] = wake[i] - deadline;
        if (late[i] > period)
            missed++;
    }
    for (int64_t i = 1; i < n; i++)
        jitter[i - 1] = llabs(wake[i] - wake[i - 1] - period);
    qsort(jitter, (size_t)(n - 1), sizeof(int64_t), compare);
    qsort(late, (size_t)n, sizeof(int64_t), compare);
    printf("{\"points\": %lld, \"sched_fifo\": %s, \"mlockall\": %s, \"jitter_p50_us\": %.1f, "
           "\"jitter_p99_us\": %.1f, \"jitter_max_us\": %.1f, \"lateness_p99_us\": %.1f, "
           "\"later_than_one_period\": %.6f}\n", (long long)n, fifo ? "true" : "false", locked ? "true" : "false",
           (double)jitter[(n - 1) / 2] / 1e3, (double)jitter[(n - 1) * 99 / 100] / 1e3,
           (double)jitter[n - 2] / 1e3, (double)late[n * 99 / 100] / 1e3, (double)missed / (double)n);
    return 0;
}
