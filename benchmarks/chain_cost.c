/* Cost per communication step of the generic rigid chain (src_c/rigid) for n = 1..RIGID_MAX_DOF joints:
 * one plant step (RK4, 1 substep: 4 forward dynamics) and one slave-controller step (evaluate (2), (4), (6),
 * (8) + RK4 observer step), and for n >= 3 one Cartesian reference of a generated master (rigid/chain_ik.h: IK from
 * the hold posture to a tip 3 cm away, q_d' and q_d''). Random chains with random axes, fixed rotations and offset
 * inertias.
 *     make chain-bench        (prints a table; not a test: no timing assertion) */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <string.h>
#include <time.h>
#include "rigid/chain_ik.h"
#include "rigid/sampled.h"
#include "test_rigid_util.h"

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int main(void)
{
    int n, i, k, r;
    double sink = 0.0;
    printf("  n   fwd dynamics [us]   plant step [us]   controller step [us]   Cartesian q_d [us]\n");
    for (n = 1; n <= RIGID_MAX_DOF; n++) {
        RigidModel m;
        RigidSlaveGains g;
        RigidSlaveOutput out;
        Rk4Workspace w;
        double q[RIGID_MAX_DOF], qd[RIGID_MAX_DOF], tau[RIGID_MAX_DOF], qdd[RIGID_MAX_DOF];
        double z[4 * RIGID_MAX_DOF], qm[RIGID_MAX_DOF], qs[RIGID_MAX_DOF];
        double t0, t_fd, t_plant, t_ctrl, t_ik = 0.0;
        const double tip[3] = {0.05, 0.02, 0.1}, xd[3] = {0.01, -0.02, 0.01}, xdd[3] = {0.0, 0.1, 0.0};
        double x[3], qi[RIGID_MAX_DOF], qid[RIGID_MAX_DOF], qidd[RIGID_MAX_DOF];
        ChainIkTask task;
        RigidKinematics kin;
        int ik = 0;
        const int reps = 5000;
        lcg_state = 7u + (unsigned long)n;
        random_chain(n, &m);
        memset(&g, 0, sizeof g);
        for (i = 0; i < n; i++) {
            g.Kp[i] = 400; g.Kd[i] = 40; g.Lp1[i] = 50; g.Lp2[i] = 2000;
            m.joint[i].rotor_inertia = 0.01;
        }
        random_vector(n, -1, 1, q);
        random_vector(n, -0.1, 0.1, qd);
        random_vector(n, -1, 1, tau);
        random_vector(4 * n, -0.01, 0.01, z);
        for (i = 0; i < n; i++) { qm[i] = q[i]; qs[i] = q[i] + 0.01; z[2 * n + i] += q[i]; }
        if (n >= 3 && chain_ik_task(&m, tip, q, &task) == RIGID_OK) {
            rigid_kinematics(&m, q, &kin);
            chain_tip_position(&kin, n, tip, x);
            x[0] += 0.03;
            ik = chain_ik_desired(&m, &task, x, xd, xdd, qi, qid, qidd) == RIGID_OK;
            t_ik = 1e30;
        }
        t_fd = t_plant = t_ctrl = 1e30;
        for (r = 0; r < 7; r++) {   /* best of 7: the machine is shared */
            t0 = now();
            for (k = 0; k < reps; k++) { rigid_forward_dynamics(&m, NULL, q, qd, tau, qdd); sink += qdd[0]; }
            t_fd = fmin(t_fd, (now() - t0) / reps);
            t0 = now();
            for (k = 0; k < reps; k++) { rigid_plant_step(&m, NULL, q, qd, tau, 1e-5, 1, &w); sink += q[0]; }
            t_plant = fmin(t_plant, (now() - t0) / reps);
            t0 = now();
            for (k = 0; k < reps; k++) {
                rigid_slave_evaluate(&m, &g, z, qm, qs, &out);
                rigid_slave_step(&m, &g, z, qm, qs, NULL, 1e-5, 1, &w);
                sink += out.tau[0];
            }
            t_ctrl = fmin(t_ctrl, (now() - t0) / reps);
            if (ik) {
                t0 = now();
                for (k = 0; k < reps; k++) {
                    chain_ik_desired(&m, &task, x, xd, xdd, qi, qid, qidd);
                    sink += qidd[0];
                }
                t_ik = fmin(t_ik, (now() - t0) / reps);
            }
        }
        printf("%3d   %17.2f   %15.2f   %20.2f", n, 1e6 * t_fd, 1e6 * t_plant, 1e6 * t_ctrl);
        if (ik) printf("   %18.2f\n", 1e6 * t_ik);
        else printf("   %18s\n", "-");
    }
    fprintf(stderr, "(checksum %g)\n", sink);   /* keeps the loops from being optimized away */
    return 0;
}
