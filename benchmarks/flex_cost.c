/* Cost per communication step of the flexible slave controller (torque (17) + observers (21), (23)-(24) over
 * one RK4 step, continuous-time design) and of the master (9)-(15) + plant over one RK4 step, for the n = 1
 * (flex1), n = 2 (flex2) and n = 4 (the cft4 link chain with flexible joints) chains. Not a test.
 * Built and run by benchmarks/flex_cost.py. */
#define _POSIX_C_SOURCE 199309L
#include "flex/flexible_chain.h"
#include "rigid/robots.h"
#include <stdio.h>
#include <string.h>
#include <time.h>

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

typedef struct { const FlexMaster *m; FlexWorkspace *ws; } MasterCtx;
static void master_rhs(const void *ctx, double t, const double *x, double *dx)
{
    const MasterCtx *c = (const MasterCtx *)ctx;
    double tau[FLEX_MAX_DOF] = {0};
    flex_master_torque(c->m, c->ws, t, x, tau);
    flex_plant_derivatives(&c->m->plant, c->ws, x, tau, dx);
}

static void bench(const char *name, const FlexModel *model, const double *q0)
{
    FlexSlaveController c;
    FlexMaster master;
    FlexWorkspace ws;
    Rk4Workspace w;
    double z[FLEX_Z_BLOCKS * FLEX_MAX_DOF] = {0}, x[4 * FLEX_MAX_DOF] = {0}, z0[FLEX_Z_BLOCKS * FLEX_MAX_DOF], x0[4 * FLEX_MAX_DOF], q_m[FLEX_MAX_DOF], tau[FLEX_MAX_DOF];
    const FlexSlaveGains g = {{65, 40, 10, 4}, {40, 700, 4000, 1000}, {1, 5, 1, 5}};
    int n = model->links.n, i, k, steps = 20000;
    double t0, t_ctrl, t_master, sink = 0.0;
    memset(&c, 0, sizeof c);
    memset(&master, 0, sizeof master);
    c.model = *model;
    master.plant = *model;
    for (i = 0; i < n; i++) {
        c.gain[i] = g;
        master.k[i][0] = 1; master.k[i][1] = 3; master.k[i][2] = 6; master.k[i][3] = 3;
        master.traj[i].offset = q0[i]; master.traj[i].amplitude = 0.1; master.traj[i].omega = 1.0;
        z[FLEX_Z_Q_HAT * n + i] = z[FLEX_Z_THETA_HAT * n + i] = q0[i];
        x[i] = x[2 * n + i] = q0[i];
        q_m[i] = q0[i] + 0.01;
    }
    memcpy(z0, z, sizeof z);
    memcpy(x0, x, sizeof x);
    t0 = now();
    for (k = 0; k < steps; k++) {   /* every step from the same state: open loop the observers would run away */
        memcpy(z, z0, sizeof z);
        flex_slave_torque(&c, &ws, z, q_m, q0, tau);
        flex_slave_step(&c, &ws, z, q_m, q0, tau, 0, 5e-4, 1, &w);
        sink += tau[0];
    }
    t_ctrl = (now() - t0) / steps;
    t0 = now();
    for (k = 0; k < steps; k++) {
        MasterCtx mc = {&master, &ws};
        memcpy(x, x0, sizeof x);
        rk4_integrate(master_rhs, &mc, k * 5e-4, 5e-4, 1, 4 * n, x, &w);
    }
    t_master = (now() - t0) / steps;
    printf("{\"robot\": \"%s\", \"joints\": %d, \"controller_us_per_step\": %.2f, \"master_us_per_step\": %.2f, "
           "\"sink\": %g}\n", name, n, 1e6 * t_ctrl, 1e6 * t_master, sink + x[0]);
}

int main(void)
{
    Flex1Params p1 = {0.4, 100.0, 5.0, 1.0, 1.0, 0.02, 9.81};
    Arm2Params a = arm2_slave_params_default();
    Cft4Params cp = cft4_slave_params_default();
    FlexModel m;
    double q1[1] = {0.5}, q2[2] = {0.3, 1.0}, q4[4] = {0.1, 0.2, 0.5, 0.6};
    int i;
    flex_model_flex1(&p1, &m);
    bench("flex1", &m, q1);
    memset(&m, 0, sizeof m);
    rigid_model_arm2(&a, &m.links);
    m.K[0] = 100; m.K[1] = 70; m.B[0] = 5; m.B[1] = 3; m.J[0] = 0.02; m.J[1] = 0.015;
    bench("flex2", &m, q2);
    memset(&m, 0, sizeof m);
    rigid_model_cft4(&cp, &m.links);
    for (i = 0; i < 4; i++) { m.K[i] = 1e4; m.B[i] = 1; m.J[i] = 0.05; }
    bench("cft4 links, flexible joints", &m, q4);
    return 0;
}
