#include "rigid/defaults.h"
#include <string.h>

static void copy4(double *dst, const double src[4], int n) { memcpy(dst, src, (size_t)n * sizeof *dst); }

static PidGains pid_gains(int n, const double Kp[4], const double Kd[4], const double Ki[4])
{
    PidGains g;
    memset(&g, 0, sizeof g);
    g.n = n;
    copy4(g.Kp, Kp, n);
    copy4(g.Kd, Kd, n);
    copy4(g.Ki, Ki, n);
    return g;
}

static RigidSlaveGains slave_gains(const double Kp[4], const double Kd[4], const double Lp1[4], const double Lp2[4])
{
    RigidSlaveGains g;
    copy4(g.Kp, Kp, 4);
    copy4(g.Kd, Kd, 4);
    copy4(g.Lp1, Lp1, 4);
    copy4(g.Lp2, Lp2, 4);
    return g;
}

PidGains cft4_master_pid_gains_default(void)   /* Table 2 */
{
    static const double Kp[4] = {11000, 10000, 40000, 40000}, Kd[4] = {50, 50, 600, 600};
    static const double Ki[4] = {2000, 1000, 1000, 1000};
    return pid_gains(4, Kp, Kd, Ki);
}

PidGains arm2_master_pid_gains_default(void)   /* robots.md */
{
    static const double Kp[4] = {400, 300, 0, 0}, Kd[4] = {40, 30, 0, 0}, Ki[4] = {100, 80, 0, 0};
    return pid_gains(2, Kp, Kd, Ki);
}

RigidSlaveGains cft4_slave_gains_default(void)   /* Table 3 */
{
    static const double Kp[4] = {10000, 8000, 8000, 8000}, Kd[4] = {1200, 100, 100, 100};
    static const double Lp1[4] = {500, 500, 500, 500}, Lp2[4] = {100000, 100000, 100000, 100000};
    return slave_gains(Kp, Kd, Lp1, Lp2);
}

RigidSlaveGains arm2_slave_gains_default(void)   /* robots.md */
{
    static const double Kp[4] = {400, 400, 0, 0}, Kd[4] = {40, 40, 0, 0};
    static const double Lp1[4] = {50, 50, 0, 0}, Lp2[4] = {2000, 2000, 0, 0};
    return slave_gains(Kp, Kd, Lp1, Lp2);
}

void cft4_initial_positions(double q_master[4], double q_slave[4], double qs_hat[4])
{
    static const double table4[4] = {-0.095, -0.4, -0.9615, 2.1473};
    static const double table5_q[4] = {-0.079, 0.0, -1.0355, 2.1165}, table5_qhat[4] = {-0.07, 0.1, -1.0, 2.0};
    copy4(q_master, table4, 4);
    copy4(q_slave, table5_q, 4);
    copy4(qs_hat, table5_qhat, 4);
}

void arm2_initial_positions(double q_master[2], double q_slave[2], double qs_hat[2])
{
    q_master[0] = 0.5;
    q_master[1] = 0.8;
    q_slave[0] = q_master[0] + 0.1;
    q_slave[1] = q_master[1] - 0.1;
    qs_hat[0] = q_slave[0] + 0.05;
    qs_hat[1] = q_slave[1] + 0.05;
}
