#include "flex/flexible_joint.h"
#include <math.h>

double flex_gravity(const FlexJointParams *p, double q)
{
    return 0.5 * p->m * p->g0 * p->l * sin(q);
}

double flex_gravity_d1(const FlexJointParams *p, double q, double qd)
{
    return 0.5 * p->m * p->g0 * p->l * cos(q) * qd;
}

double flex_gravity_d2(const FlexJointParams *p, double q, double qd, double qdd)
{
    return 0.5 * p->m * p->g0 * p->l * (cos(q) * qdd - sin(q) * qd * qd);
}

double flex_link_accel(const FlexJointParams *p, double q, double theta)
{
    return -(flex_gravity(p, q) + p->K * (q - theta)) / p->M;                 /* (11) */
}

double flex_link_jerk(const FlexJointParams *p, double q, double qd, double thetad)
{
    return -(flex_gravity_d1(p, q, qd) + p->K * (qd - thetad)) / p->M;        /* (12), M' = 0 */
}

/* (9) with (10) for constant M: alpha = K q'' + N''. */
static double linearizing_torque(const FlexJointParams *p, double q, double qd, double qdd, double theta,
                                 double thetad, double v)
{
    double alpha = p->K * qdd + flex_gravity_d2(p, q, qd, qdd);              /* (10) */
    return p->K * (theta - q) + p->B * thetad + p->J / p->K * (p->M * v + alpha);
}

double flex_linearizing_torque(const FlexJointParams *p, const double x[FLEX_NX], double v)
{
    double qdd = flex_link_accel(p, x[FLEX_Q], x[FLEX_THETA]);
    return linearizing_torque(p, x[FLEX_Q], x[FLEX_QD], qdd, x[FLEX_THETA], x[FLEX_THETAD], v);
}

void flex_plant_derivatives(const FlexJointParams *p, const double x[FLEX_NX], double tau, double dx[FLEX_NX])
{
    double spring = p->K * (x[FLEX_Q] - x[FLEX_THETA]);
    dx[FLEX_Q] = x[FLEX_QD];
    dx[FLEX_QD] = -(flex_gravity(p, x[FLEX_Q]) + spring) / p->M;             /* (1) */
    dx[FLEX_THETA] = x[FLEX_THETAD];
    dx[FLEX_THETAD] = (tau + spring - p->B * x[FLEX_THETAD]) / p->J;          /* (2) */
}

double flex_energy(const FlexJointParams *p, const double x[FLEX_NX])
{
    double dq = x[FLEX_Q] - x[FLEX_THETA];
    return 0.5 * p->M * x[FLEX_QD] * x[FLEX_QD] + 0.5 * p->J * x[FLEX_THETAD] * x[FLEX_THETAD]
         + 0.5 * p->K * dq * dq - 0.5 * p->m * p->g0 * p->l * cos(x[FLEX_Q]);
}

double flex_holding_torque(const FlexJointParams *p, double q)
{
    return flex_gravity(p, q);
}

void flex_trajectory(const FlexTrajectory *traj, double t, double d[5])
{
    double w = traj->omega, a = traj->amplitude, s = sin(w * t), c = cos(w * t);
    d[0] = traj->offset + a * s;
    d[1] = a * w * c;
    d[2] = -a * w * w * s;
    d[3] = -a * w * w * w * c;
    d[4] = a * w * w * w * w * s;
}

double flex_master_torque(const FlexMaster *master, double t, const double x[FLEX_NX])
{
    const FlexJointParams *p = &master->plant;
    double d[5], e[4], v;
    double qdd = flex_link_accel(p, x[FLEX_Q], x[FLEX_THETA]);
    double qddd = flex_link_jerk(p, x[FLEX_Q], x[FLEX_QD], x[FLEX_THETAD]);
    flex_trajectory(&master->traj, t, d);
    e[0] = x[FLEX_Q] - d[0];
    e[1] = x[FLEX_QD] - d[1];
    e[2] = qdd - d[2];
    e[3] = qddd - d[3];
    v = d[4] - master->k[3] * e[3] - master->k[2] * e[2] - master->k[1] * e[1] - master->k[0] * e[0]; /* (15) */
    return linearizing_torque(p, x[FLEX_Q], x[FLEX_QD], qdd, x[FLEX_THETA], x[FLEX_THETAD], v);      /* (9) */
}

double flex_slave_outer_input(const FlexSlaveController *c, const double z[FLEX_NZ], double q_m, double q_s)
{
    double e_tilde = (q_s - q_m) - z[FLEX_Z_E_HAT];
    /* (20): the estimates of e', e'', e''' are the right-hand sides of (21); q_m'''' is unknown. */
    return -c->k[3] * (z[FLEX_Z_W3] + c->gamma[2] * e_tilde) - c->k[2] * (z[FLEX_Z_W2] + c->gamma[1] * e_tilde)
           - c->k[1] * (z[FLEX_Z_W1] + c->gamma[0] * e_tilde) - c->k[0] * z[FLEX_Z_E_HAT];
}

double flex_slave_torque(const FlexSlaveController *c, const double z[FLEX_NZ], double q_m, double q_s)
{
    const FlexJointParams *p = &c->model;
    double q_hat = z[FLEX_Z_Q_HAT], qd_hat = z[FLEX_Z_QD_HAT];
    double theta_hat = z[FLEX_Z_THETA_HAT], thetad_hat = z[FLEX_Z_THETAD_HAT];
    double v = flex_slave_outer_input(c, z, q_m, q_s);
    double qdd_hat = -(flex_gravity(p, q_s) + p->K * (q_hat - theta_hat)) / p->M;          /* (18) */
    double alpha = p->K * qdd_hat + flex_gravity_d2(p, q_s, qd_hat, qdd_hat);               /* (10) at estimates */
    return p->K * (theta_hat - q_hat) + p->B * thetad_hat + p->J / p->K * (p->M * v + alpha); /* (17) */
}

void flex_slave_observer_derivatives(const FlexSlaveController *c, const double z[FLEX_NZ], double q_m,
                                     double q_s, double tau, double dz[FLEX_NZ])
{
    const FlexJointParams *p = &c->model;
    double e_tilde = (q_s - q_m) - z[FLEX_Z_E_HAT];
    double q_tilde = q_s - z[FLEX_Z_Q_HAT];
    double spring = p->K * (z[FLEX_Z_Q_HAT] - z[FLEX_Z_THETA_HAT]);
    dz[FLEX_Z_E_HAT] = z[FLEX_Z_W1] + c->gamma[0] * e_tilde;                                  /* (21) */
    dz[FLEX_Z_W1] = z[FLEX_Z_W2] + c->gamma[1] * e_tilde;
    dz[FLEX_Z_W2] = z[FLEX_Z_W3] + c->gamma[2] * e_tilde;
    dz[FLEX_Z_W3] = c->gamma[3] * e_tilde;
    dz[FLEX_Z_Q_HAT] = z[FLEX_Z_QD_HAT] + c->mu[0] * q_tilde;                                /* (23) */
    dz[FLEX_Z_QD_HAT] = -(flex_gravity(p, q_s) + spring) / p->M + c->mu[1] * q_tilde;
    dz[FLEX_Z_THETA_HAT] = z[FLEX_Z_THETAD_HAT] + c->mu[2] * q_tilde;                        /* (24) */
    dz[FLEX_Z_THETAD_HAT] = (tau + spring - p->B * z[FLEX_Z_THETAD_HAT]) / p->J + c->mu[3] * q_tilde;
}

typedef struct {
    const FlexSlaveController *c;
    double q_m, q_s, tau_held;
    int held_torque;
} SlaveStepContext;

static void slave_rhs(const void *ctx, double t, const double *z, double *dz)
{
    const SlaveStepContext *s = (const SlaveStepContext *)ctx;
    double tau = s->held_torque ? s->tau_held : flex_slave_torque(s->c, z, s->q_m, s->q_s);
    (void)t;
    flex_slave_observer_derivatives(s->c, z, s->q_m, s->q_s, tau, dz);
}

void flex_slave_step(const FlexSlaveController *c, double z[FLEX_NZ], double q_m, double q_s, double tau_held,
                     int held_torque, double h, int substeps, Rk4Workspace *w)
{
    SlaveStepContext ctx;
    ctx.c = c;
    ctx.q_m = q_m;
    ctx.q_s = q_s;
    ctx.tau_held = tau_held;
    ctx.held_torque = held_torque;
    rk4_integrate(slave_rhs, &ctx, 0.0, h, substeps, FLEX_NZ, z, w);
}

void flex_lambda_coefficients(const FlexSlaveController *c, double coeff[9])
{
    const double *k = c->k, *g = c->gamma;
    coeff[0] = 1.0;                                                          /* (39) */
    coeff[1] = g[0];
    coeff[2] = g[1];
    coeff[3] = g[2];
    coeff[4] = g[3] + k[1] * g[0] + k[2] * g[1] + k[3] * g[2];
    coeff[5] = k[0] * g[0] + k[1] * g[1] + k[2] * g[2] + k[3] * g[3];
    coeff[6] = k[0] * g[1] + k[1] * g[2] + k[2] * g[3];
    coeff[7] = k[0] * g[2] + k[1] * g[3];
    coeff[8] = k[0] * g[3];
}

int polynomial_is_hurwitz(const double *coeff, int degree)
{
    /* Routh array, rows of length cols; strict test: any non-positive first-column entry fails. */
    double r[10][6] = {{0.0}};
    int cols = degree / 2 + 1, i, j;
    if (degree < 1 || degree > 8 || !(coeff[0] > 0.0)) return 0;
    for (j = 0; j < cols; j++) {
        if (2 * j <= degree) r[0][j] = coeff[2 * j];
        if (2 * j + 1 <= degree) r[1][j] = coeff[2 * j + 1];
    }
    for (i = 2; i <= degree; i++) {
        if (!(r[i - 1][0] > 0.0)) return 0;
        for (j = 0; j < cols - 1; j++)
            r[i][j] = (r[i - 1][0] * r[i - 2][j + 1] - r[i - 2][0] * r[i - 1][j + 1]) / r[i - 1][0];
    }
    return r[degree][0] > 0.0;
}
