/* Prints the rigid default parameter sets of src_c/rigid (robots.c, defaults.c) as JSON, for
 * tests/fmu/test_rigid_table_defaults.py: the FMUs' variable tables must declare the same robots. */
#include <stdio.h>
#include "rigid/robots.h"
#include "rigid/defaults.h"
#include "rigid/trajectory.h"
static void vec(const char *name, const double *v, int n) { printf("\"%s\": [", name); for (int i = 0; i < n; i++) printf("%s%.17g", i ? ", " : "", v[i]); printf("],\n"); }
int main(void) {
    Arm2Params am = arm2_master_params_default(), as = arm2_slave_params_default();
    Cft4Params cm = cft4_master_params_default(), cs = cft4_slave_params_default();
    printf("{\n");
    for (int k = 0; k < 2; k++) { Arm2Params a = k ? as : am; printf("\"arm2_%s\": {\"m1\": %.17g, \"m2\": %.17g, \"l1\": %.17g, \"lc1\": %.17g, \"lc2\": %.17g, \"I1\": %.17g, \"I2\": %.17g, \"g0\": %.17g},\n", k ? "slave" : "master", a.m1, a.m2, a.l1, a.lc1, a.lc2, a.I1, a.I2, a.g0); }
    for (int k = 0; k < 2; k++) { Cft4Params c = k ? cs : cm; double r[4]; cft4_encoder_resolution(&c, r);
        printf("\"cft4_%s\": {\"l4\": %.17g, \"l5\": %.17g, \"delta1\": %.17g, \"delta2\": %.17g, \"shoulder_height\": %.17g, \"m1\": %.17g, \"m2\": %.17g, \"c2\": %.17g, \"I2\": %.17g, \"m4\": %.17g, \"c4\": %.17g, \"I4\": %.17g, \"m5\": %.17g, \"c5\": %.17g, \"I5\": %.17g, \"m_tool\": %.17g, \"encoder_ppr\": %.17g, \"g0\": %.17g,\n", k ? "slave" : "master", c.l4, c.l5, c.delta1, c.delta2, c.shoulder_height, c.m1, c.m2, c.c2, c.I2, c.m4, c.c4, c.I4, c.m5, c.c5, c.I5, c.m_tool, c.encoder_ppr, c.g0);
        vec("motor_inertia", c.motor_inertia, 4); vec("gear_ratio", c.gear_ratio, 4); vec("Bv", c.friction.Bv, 4); vec("Bf1", c.friction.Bf1, 4); vec("w1", c.friction.w1, 4); vec("Bf2", c.friction.Bf2, 4); vec("w2", c.friction.w2, 4); vec("encoder_resolution", r, 4); printf("\"end\": 0},\n"); }
    PidGains pc = cft4_master_pid_gains_default(), pa = arm2_master_pid_gains_default();
    RigidSlaveGains sc = cft4_slave_gains_default(), sa = arm2_slave_gains_default();
    printf("\"cft4_pid\": {"); vec("Kp", pc.Kp, 4); vec("Kd", pc.Kd, 4); vec("Ki", pc.Ki, 4); printf("\"end\":0},\n");
    printf("\"arm2_pid\": {"); vec("Kp", pa.Kp, 2); vec("Kd", pa.Kd, 2); vec("Ki", pa.Ki, 2); printf("\"end\":0},\n");
    printf("\"cft4_slave_gains\": {"); vec("Kp", sc.Kp, 4); vec("Kd", sc.Kd, 4); vec("Lp1", sc.Lp1, 4); vec("Lp2", sc.Lp2, 4); printf("\"end\":0},\n");
    printf("\"arm2_slave_gains\": {"); vec("Kp", sa.Kp, 2); vec("Kd", sa.Kd, 2); vec("Lp1", sa.Lp1, 2); vec("Lp2", sa.Lp2, 2); printf("\"end\":0},\n");
    double qm[4], qs[4], qh[4]; cft4_initial_positions(qm, qs, qh);
    printf("\"cft4_init\": {"); vec("qm", qm, 4); vec("qs", qs, 4); vec("qh", qh, 4); printf("\"end\":0},\n");
    cft4_initial_positions(qm, qs, qh); double am2[2], as2[2], ah2[2]; arm2_initial_positions(am2, as2, ah2);
    printf("\"arm2_init\": {"); vec("qm", am2, 2); vec("qs", as2, 2); vec("qh", ah2, 2); printf("\"end\":0},\n");
    Cft4Trajectory tr = cft4_trajectory_default();
    printf("\"cft4_traj\": {"); for (int i = 0; i < 5; i++) { char nm[8]; snprintf(nm, 8, "a%d", i); double col[4]; for (int j = 0; j < 4; j++) col[j] = tr.a[j][i]; vec(nm, col, 4);} vec("sf", tr.sf, 4); printf("\"omega_hz\": %.17g}\n", tr.omega_hz);
    printf("}\n");
    return 0;
}
