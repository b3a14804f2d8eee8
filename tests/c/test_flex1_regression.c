/* Flex1 regression: the flex1 loop of §8 (master, slave plant, slave controller sampled at 0.5 ms, 30 s, the
 * FMUs' default parameters = robots.md) run on the n = 1 chain of src_c/flex/flexible_chain.c reproduces the
 * former 1-DOF numerics (tests/c/flex1_reference.c, kept only as this test's reference) within 1e-9,
 * for the four observer designs (torque recomputed or held, measurements extrapolated or held). */
#include "flex/flexible_chain.h"
#include "flex1_reference.c"
#include "unit.h"
#include <string.h>

typedef struct { const FlexMaster *m; FlexWorkspace *ws; } MasterCtx;
typedef struct { const FlexModel *m; FlexWorkspace *ws; double tau; } PlantCtx;
typedef struct { const RefFlexJointParams *p; double tau; } RefPlantCtx;

static void master_rhs(const void *ctx, double t, const double *x, double *dx)
{
    const MasterCtx *c = (const MasterCtx *)ctx;
    double tau;
    flex_master_torque(c->m, c->ws, t, x, &tau);
    flex_plant_derivatives(&c->m->plant, c->ws, x, &tau, dx);
}

static void ref_master_rhs(const void *ctx, double t, const double *x, double *dx)
{
    const RefFlexMaster *m = (const RefFlexMaster *)ctx;
    ref_flex_plant_derivatives(&m->plant, x, ref_flex_master_torque(m, t, x), dx);
}

static void plant_rhs(const void *ctx, double t, const double *x, double *dx)
{
    const PlantCtx *c = (const PlantCtx *)ctx;
    (void)t;
    flex_plant_derivatives(c->m, c->ws, x, &c->tau, dx);
}

static void ref_plant_rhs(const void *ctx, double t, const double *x, double *dx)
{
    const RefPlantCtx *c = (const RefPlantCtx *)ctx;
    (void)t;
    ref_flex_plant_derivatives(c->p, x, c->tau, dx);
}

static double run_and_compare(int held_torque, int held_measurements)
{
    const Flex1Params mp = {0.5, 75.0, 2.0, 1.4, 1.0, 0.04, 9.81}, sp = {0.4, 100.0, 5.0, 1.0, 1.0, 0.02, 9.81};
    const RefFlexJointParams rmp = {0.5, 75.0, 2.0, 1.4, 1.0, 0.04, 9.81}, rsp = {0.4, 100.0, 5.0, 1.0, 1.0, 0.02, 9.81};
    FlexMaster master;
    FlexSlaveController ctrl;
    FlexModel plant;
    FlexWorkspace ws;
    RefFlexMaster rmaster = {rmp, {1.0, 3.0, 6.0, 3.0}, {1.0, 0.5, 1.0}};
    RefFlexSlaveController rctrl = {rsp, {65, 40, 10, 4}, {40, 700, 4000, 1000}, {1, 5, 1, 5}};
    double xm[4] = {1, 0, 1.1, 0}, xs[4] = {0.5, 0, 0.51, 0}, z[8] = {-0.1, 0, 0, 0, 0.4, 0, 0.4, 0};
    double rxm[4], rxs[4], rz[8], h = 5e-4, worst = 0.0;
    const FlexSlaveGains g = {{65, 40, 10, 4}, {40, 700, 4000, 1000}, {1, 5, 1, 5}};
    Rk4Workspace w;
    int i, k;
    memset(&master, 0, sizeof master);
    memset(&ctrl, 0, sizeof ctrl);   /* tau_max = 0: no actuator limit */
    flex_model_flex1(&mp, &master.plant);
    master.k[0][0] = 1; master.k[0][1] = 3; master.k[0][2] = 6; master.k[0][3] = 3;
    master.traj[0].offset = 1.0; master.traj[0].amplitude = 0.5; master.traj[0].omega = 1.0;
    flex_model_flex1(&sp, &plant);
    flex_model_flex1(&sp, &ctrl.model);
    ctrl.gain[0] = g;
    memcpy(rxm, xm, sizeof xm);
    memcpy(rxs, xs, sizeof xs);
    memcpy(rz, z, sizeof z);
    for (i = 0; i < 60000; i++) {
        double t = i * h, tau, rtau, qm = xm[0], qs = xs[0], rqm = rxm[0], rqs = rxs[0];
        MasterCtx mc = {&master, &ws};
        PlantCtx pc;
        RefPlantCtx rpc;
        flex_slave_torque(&ctrl, &ws, z, &qm, &qs, &tau);
        rtau = ref_flex_slave_torque(&rctrl, rz, rqm, rqs);
        worst = fmax(worst, fabs(tau - rtau));
        pc.m = &plant; pc.ws = &ws; pc.tau = tau;
        rpc.p = &rsp; rpc.tau = rtau;
        rk4_integrate(master_rhs, &mc, t, h, 1, 4, xm, &w);
        rk4_integrate(ref_master_rhs, &rmaster, t, h, 1, 4, rxm, &w);
        rk4_integrate(plant_rhs, &pc, t, h, 1, 4, xs, &w);
        rk4_integrate(ref_plant_rhs, &rpc, t, h, 1, 4, rxs, &w);
        flex_slave_step(&ctrl, &ws, z, &qm, &qs, &tau,
                        (held_torque ? FLEX_HOLD_TORQUE : 0u) | (held_measurements ? FLEX_HOLD_MEASUREMENTS : 0u), h, 1, &w);
        ref_flex_slave_step(&rctrl, rz, rqm, rqs, rtau, held_torque, held_measurements, h, 1, &w);
        for (k = 0; k < 4; k++) worst = fmax(worst, fmax(fabs(xm[k] - rxm[k]), fabs(xs[k] - rxs[k])));
        for (k = 0; k < 8; k++) worst = fmax(worst, fabs(z[k] - rz[k]));
    }
    /* the loop really ran: the slave follows the master (|e| at the end well below the initial 0.5) */
    CHECK(fabs(xs[0] - xm[0]) < 0.1);
    return worst;
}

int main(void)
{
    int held_torque, held_measurements;
    for (held_torque = 0; held_torque <= 1; held_torque++)
        for (held_measurements = 0; held_measurements <= 1; held_measurements++) {
            double worst = run_and_compare(held_torque, held_measurements);
            printf("flex1 chain vs reference: max difference %.3g (%s torque, %s measurements)\n", worst,
                   held_torque ? "held" : "recomputed", held_measurements ? "held" : "extrapolated");
            CHECK(worst <= 1e-9);
        }
    return UNIT_DONE();
}
