/* Cost per frame of the CAN bus timing model alone (src_c/lsbus/can_bus.c): two nodes, one classic 8-byte frame
 * each per 1 ms period at 500 kbit/s, submit + advance + events (benchmarks/bench_lsbus.py prints it). */
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>
#include <string.h>
#include <time.h>

#include "lsbus/can_bus.h"

int main(void)
{
    static can_bus bus;
    can_bus_event ev[16];
    can_frame a, b;
    struct timespec t0, t1;
    long k, frames = 1000000, delivered = 0;
    memset(&a, 0, sizeof a);
    a.id = 0x101; a.length = 8;
    b = a; b.id = 0x102;
    can_bus_init(&bus, 2, 500000, 0, 0.01, 1);
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (k = 0; k < frames / 2; k++) {
        double t = (double)k * 1e-3;
        int n, i;
        a.data[0] = (unsigned char)k; b.data[0] = (unsigned char)k;
        can_bus_submit(&bus, t, 0, &a);
        can_bus_submit(&bus, t, 1, &b);
        n = can_bus_advance(&bus, t + 0.9e-3, ev, 16);
        for (i = 0; i < n; i++) delivered += ev[i].kind == CAN_EV_DELIVERED;
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    printf("can_bus model: %.3f us per frame (%ld delivered, load %.3f)\n",
           1e6 * ((double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec)) / (double)frames,
           delivered, can_bus_load(&bus, (double)(frames / 2) * 1e-3));
    return 0;
}
