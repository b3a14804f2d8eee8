#include "flex1_reference.h"
#include <math.h>

double ref_flex_gravity(const RefFlexJointParams *p, double q)
{
    return 0.5 * p->m * p->g0 * p->l * sin(q);
}

double ref_flex_gravity_d1(const RefFlexJointParams *p, double q, double qd)
{
    return 0.5 * p->m * p->g0 * p->l * cos(q) * qd;
}

double ref_flex_gravity_d2(const RefFlexJointParams *p, double q, double qd, double qdd)
{
    return 0.5 * p->m * p->g0 * p->l * (cos(q) * qdd - sin(q) * qd * qd);
}

double ref_flex_link_accel(const RefFlexJointParams *p, double q, double theta)
{
    return -(ref_flex_gravity(p, q) + p->K * (q - theta)) / p->M;                 /* (11) */
}

double ref_flex_link_jerk(const RefFlexJointParams *p, double q, double qd, double thetad)
{
    return -(ref_flex_gravity_d1(p, q, qd) + p->K * (qd - thetad)) / p->M;        /* (12), M' = 0 */
}

/* (9) with (10) for constant M: alpha = K q'' + N''. */
static double ref_linearizing_torque(const RefFlexJointParams *p, double q, double qd, double qdd, double theta,
                                 double thetad, double v)
{
    double alpha = p->K * qdd + ref_flex_gravity_d2(p, q, qd, qdd);              /* (10) */
    return p->K * (theta - q) + p->B * thetad + p->J / p->K * (p->M * v + alpha);
}

double ref_flex_linearizing_torque(const RefFlexJointParams *p, const double x[REF_FLEX_NX], double v)
{
    double qdd = ref_flex_link_accel(p, x[REF_FLEX_Q], x[REF_FLEX_THETA]);
    return ref_linearizing_torque(p, x[REF_FLEX_Q], x[REF_FLEX_QD], qdd, x[REF_FLEX_THETA], x[REF_FLEX_THETAD], v);
}

void ref_flex_plant_derivatives(const RefFlexJointParams *p, const double x[REF_FLEX_NX], double tau, double dx[REF_FLEX_NX])
{
    double spring = p->K * (x[REF_FLEX_Q] - x[REF_FLEX_THETA]);
    dx[REF_FLEX_Q] = x[REF_FLEX_QD];
    dx[REF_FLEX_QD] = -(ref_flex_gravity(p, x[REF_FLEX_Q]) + spring) / p->M;             /* (1) */
    dx[REF_FLEX_THETA] = x[REF_FLEX_THETAD];
    dx[REF_FLEX_THETAD] = (tau + spring - p->B * x[REF_FLEX_THETAD]) / p->J;          /* (2) */
}

double ref_flex_energy(const RefFlexJointParams *p, const double x[REF_FLEX_NX])
{
    double dq = x[REF_FLEX_Q] - x[REF_FLEX_THETA];
    return 0.5 * p->M * x[REF_FLEX_QD] * x[REF_FLEX_QD] + 0.5 * p->J * x[REF_FLEX_THETAD] * x[REF_FLEX_THETAD]
         + 0.5 * p->K * dq * dq - 0.5 * p->m * p->g0 * p->l * cos(x[REF_FLEX_Q]);
}

double ref_flex_holding_torque(const RefFlexJointParams *p, double q)
{
    return ref_flex_gravity(p, q);
}

void ref_flex_trajectory(const RefFlexTrajectory *traj, double t, double d[5])
{
    double w = traj->omega, a = traj->amplitude, s = sin(w * t), c = cos(w * t);
    d[0] = traj->offset + a * s;
    d[1] = a * w * c;
    d[2] = -a * w * w * s;
    d[3] = -a * w * w * w * c;
    d[4] = a * w * w * w * w * s;
}

double ref_flex_master_torque(const RefFlexMaster *master, double t, const double x[REF_FLEX_NX])
{
    const RefFlexJointParams *p = &master->plant;
    double d[5], e[4], v;
    double qdd = ref_flex_link_accel(p, x[REF_FLEX_Q], x[REF_FLEX_THETA]);
    double qddd = ref_flex_link_jerk(p, x[REF_FLEX_Q], x[REF_FLEX_QD], x[REF_FLEX_THETAD]);
    ref_flex_trajectory(&master->traj, t, d);
    e[0] = x[REF_FLEX_Q] - d[0];
    e[1] = x[REF_FLEX_QD] - d[1];
    e[2] = qdd - d[2];
    e[3] = qddd - d[3];
    v = d[4] - master->k[3] * e[3] - master->k[2] * e[2] - master->k[1] * e[1] - master->k[0] * e[0]; /* (15) */
    return ref_linearizing_torque(p, x[REF_FLEX_Q], x[REF_FLEX_QD], qdd, x[REF_FLEX_THETA], x[REF_FLEX_THETAD], v);      /* (9) */
}

double ref_flex_slave_outer_input(const RefFlexSlaveController *c, const double z[REF_FLEX_NZ], double q_m, double q_s)
{
    double e_tilde = (q_s - q_m) - z[REF_FLEX_Z_E_HAT];
    /* (20): the estimates of e', e'', e''' are the right-hand sides of (21); q_m'''' is unknown. */
    return -c->k[3] * (z[REF_FLEX_Z_W3] + c->gamma[2] * e_tilde) - c->k[2] * (z[REF_FLEX_Z_W2] + c->gamma[1] * e_tilde)
           - c->k[1] * (z[REF_FLEX_Z_W1] + c->gamma[0] * e_tilde) - c->k[0] * z[REF_FLEX_Z_E_HAT];
}

double ref_flex_slave_torque(const RefFlexSlaveController *c, const double z[REF_FLEX_NZ], double q_m, double q_s)
{
    const RefFlexJointParams *p = &c->model;
    double q_hat = z[REF_FLEX_Z_Q_HAT], qd_hat = z[REF_FLEX_Z_QD_HAT];
    double theta_hat = z[REF_FLEX_Z_THETA_HAT], thetad_hat = z[REF_FLEX_Z_THETAD_HAT];
    double v = ref_flex_slave_outer_input(c, z, q_m, q_s);
    double qdd_hat = -(ref_flex_gravity(p, q_s) + p->K * (q_hat - theta_hat)) / p->M;          /* (18) */
    double alpha = p->K * qdd_hat + ref_flex_gravity_d2(p, q_s, qd_hat, qdd_hat);               /* (10) at estimates */
    return p->K * (theta_hat - q_hat) + p->B * thetad_hat + p->J / p->K * (p->M * v + alpha); /* (17) */
}

void ref_flex_slave_observer_derivatives(const RefFlexSlaveController *c, const double z[REF_FLEX_NZ], double q_m,
                                     double q_s, double tau, double dz[REF_FLEX_NZ])
{
    const RefFlexJointParams *p = &c->model;
    double e_tilde = (q_s - q_m) - z[REF_FLEX_Z_E_HAT];
    double q_tilde = q_s - z[REF_FLEX_Z_Q_HAT];
    double spring = p->K * (z[REF_FLEX_Z_Q_HAT] - z[REF_FLEX_Z_THETA_HAT]);
    dz[REF_FLEX_Z_E_HAT] = z[REF_FLEX_Z_W1] + c->gamma[0] * e_tilde;                                  /* (21) */
    dz[REF_FLEX_Z_W1] = z[REF_FLEX_Z_W2] + c->gamma[1] * e_tilde;
    dz[REF_FLEX_Z_W2] = z[REF_FLEX_Z_W3] + c->gamma[2] * e_tilde;
    dz[REF_FLEX_Z_W3] = c->gamma[3] * e_tilde;
    dz[REF_FLEX_Z_Q_HAT] = z[REF_FLEX_Z_QD_HAT] + c->mu[0] * q_tilde;                                /* (23) */
    dz[REF_FLEX_Z_QD_HAT] = -(ref_flex_gravity(p, q_s) + spring) / p->M + c->mu[1] * q_tilde;
    dz[REF_FLEX_Z_THETA_HAT] = z[REF_FLEX_Z_THETAD_HAT] + c->mu[2] * q_tilde;                        /* (24) */
    dz[REF_FLEX_Z_THETAD_HAT] = (tau + spring - p->B * z[REF_FLEX_Z_THETAD_HAT]) / p->J + c->mu[3] * q_tilde;
}

typedef struct {
    const RefFlexSlaveController *c;
    double q_m, q_s, tau_held;
    int held_torque, held_measurements;
} RefSlaveStepContext;

static void ref_slave_rhs(const void *ctx, double t, const double *z, double *dz)
{
    const RefSlaveStepContext *s = (const RefSlaveStepContext *)ctx;
    double q_m = s->q_m, q_s = s->q_s, tau;
    if (!s->held_measurements) {   /* t after the sample: q_s' ~ qd_hat (23), e' ~ w1 (21) */
        double e = (s->q_s - s->q_m) + t * z[REF_FLEX_Z_W1];
        q_s += t * z[REF_FLEX_Z_QD_HAT];
        q_m = q_s - e;
    }
    tau = s->held_torque ? s->tau_held : ref_flex_slave_torque(s->c, z, q_m, q_s);
    ref_flex_slave_observer_derivatives(s->c, z, q_m, q_s, tau, dz);
}

void ref_flex_slave_step(const RefFlexSlaveController *c, double z[REF_FLEX_NZ], double q_m, double q_s, double tau_held,
                     int held_torque, int held_measurements, double h, int substeps, Rk4Workspace *w)
{
    RefSlaveStepContext ctx;
    ctx.c = c;
    ctx.q_m = q_m;
    ctx.q_s = q_s;
    ctx.tau_held = tau_held;
    ctx.held_torque = held_torque;
    ctx.held_measurements = held_measurements;
    rk4_integrate(ref_slave_rhs, &ctx, 0.0, h, substeps, REF_FLEX_NZ, z, w);
}

void ref_flex_lambda_coefficients(const RefFlexSlaveController *c, double coeff[9])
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

int ref_polynomial_is_hurwitz(const double *coeff, int degree)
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
