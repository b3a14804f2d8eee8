#include "rigid/trajectory.h"
#include <math.h>
#include <stddef.h>

#define TWO_PI 6.283185307179586476925

void trajectory15(const double a[5], double sf, double omega_hz, double t, double *x, double *xd, double *xdd)
{
    double p = a[0], v = 0.0, acc = 0.0;
    int i;
    for (i = 1; i <= 4; i++) {
        /* (15): a_i sin(2 i s_f pi omega t) */
        double w = TWO_PI * i * sf * omega_hz, s = sin(w * t), c = cos(w * t);
        p += a[i] * s;
        v += a[i] * w * c;
        acc -= a[i] * w * w * s;
    }
    *x = p;
    *xd = v;
    *xdd = acc;
}

Cft4Trajectory cft4_trajectory_default(void)
{
    /* Table 1 of the paper, verbatim */
    static const double table1[4][5] = {
        {-0.1343, -0.05, -0.015, -0.005, -0.01},
        {0.2766, 0.05, 0.03, -0.03, 0.02},
        {2.4, 0.15, 0.05, -0.03, 0.02},
        {-0.265, 0.2, 0.1, -0.05, 0.05},
    };
    Cft4Trajectory tr;
    int i, j;
    for (j = 0; j < 4; j++)
        for (i = 0; i < 5; i++) tr.a[j][i] = table1[j][i];
    tr.sf[0] = tr.sf[1] = tr.sf[2] = 1.0;
    tr.sf[3] = 0.25;
    tr.omega_hz = 0.4;
    return tr;
}

void cft4_cartesian_desired(const Cft4Trajectory *traj, double t, double xc[4], double xcd[4], double xcdd[4])
{
    int j;
    for (j = 0; j < 4; j++) trajectory15(traj->a[j], traj->sf[j], traj->omega_hz, t, &xc[j], &xcd[j], &xcdd[j]);
}

void cft4_forward_kinematics(const Cft4Kinematics *kin, const double q[4], double xc[4])
{
    double q4 = q[2], q45 = q[2] + q[3];
    xc[0] = kin->l4 * sin(q4) + kin->l5 * sin(q45);
    xc[1] = kin->l4 * cos(q4) + kin->l5 * cos(q45);
    xc[2] = q[1] + kin->delta2;
    xc[3] = q[0] + kin->delta1;
}

/* (q4, q5) of the planar two-link arm reaching height z and reach r on the chosen elbow branch. */
static RigidStatus planar_ik(const Cft4Kinematics *kin, double z, double r, double *q4, double *q5)
{
    double l4 = kin->l4, l5 = kin->l5, c5, s5;
    if (!(l4 > 0.0) || !(l5 > 0.0)) return RIGID_ERR_UNREACHABLE;
    c5 = (z * z + r * r - l4 * l4 - l5 * l5) / (2.0 * l4 * l5);
    if (!(c5 > -1.0 + 1e-12 && c5 < 1.0 - 1e-12)) return RIGID_ERR_UNREACHABLE;
    s5 = (kin->elbow >= 0 ? 1.0 : -1.0) * sqrt(1.0 - c5 * c5);
    *q5 = atan2(s5, c5);
    *q4 = atan2(z, r) - atan2(l5 * s5, l4 + l5 * c5);
    return RIGID_OK;
}

RigidStatus cft4_inverse_kinematics(const Cft4Kinematics *kin, const double xc[4], const double xcd[4],
                                    const double xcdd[4], double q[4], double qd[4], double qdd[4])
{
    double l4, l5, s4, c4, s45, c45, J[4], det, w4, w45, bz, br;
    RigidStatus status;
    if (kin == NULL || xc == NULL || q == NULL) return RIGID_ERR_ARGUMENT;
    status = planar_ik(kin, xc[0], xc[1], &q[2], &q[3]);
    if (status != RIGID_OK) return status;
    q[0] = xc[3] - kin->delta1;
    q[1] = xc[2] - kin->delta2;
    if (xcd == NULL || qd == NULL) return RIGID_OK;
    l4 = kin->l4;
    l5 = kin->l5;
    s4 = sin(q[2]); c4 = cos(q[2]); s45 = sin(q[2] + q[3]); c45 = cos(q[2] + q[3]);
    /* d(z, r)/d(q4, q5), row-major; det = -l4 l5 sin q5 */
    J[0] = l4 * c4 + l5 * c45;  J[1] = l5 * c45;
    J[2] = -l4 * s4 - l5 * s45; J[3] = -l5 * s45;
    det = J[0] * J[3] - J[1] * J[2];
    if (!(fabs(det) > 1e-9)) return RIGID_ERR_UNREACHABLE;
    qd[0] = xcd[3];
    qd[1] = xcd[2];
    qd[2] = (J[3] * xcd[0] - J[1] * xcd[1]) / det;
    qd[3] = (-J[2] * xcd[0] + J[0] * xcd[1]) / det;
    if (xcdd == NULL || qdd == NULL) return RIGID_OK;
    /* (z'', r'') = J q'' + J' q': J' q' = (-l4 s4 w4^2 - l5 s45 w45^2, -l4 c4 w4^2 - l5 c45 w45^2) */
    w4 = qd[2];
    w45 = qd[2] + qd[3];
    bz = xcdd[0] + l4 * s4 * w4 * w4 + l5 * s45 * w45 * w45;
    br = xcdd[1] + l4 * c4 * w4 * w4 + l5 * c45 * w45 * w45;
    qdd[0] = xcdd[3];
    qdd[1] = xcdd[2];
    qdd[2] = (J[3] * bz - J[1] * br) / det;
    qdd[3] = (-J[2] * bz + J[0] * br) / det;
    return RIGID_OK;
}

RigidStatus cft4_desired_joint(const Cft4Trajectory *traj, const Cft4Kinematics *kin, double t, double q[4],
                               double qd[4], double qdd[4])
{
    double xc[4], xcd[4], xcdd[4];
    cft4_cartesian_desired(traj, t, xc, xcd, xcdd);
    return cft4_inverse_kinematics(kin, xc, xcd, xcdd, q, qd, qdd);
}

void arm2_desired_joint(double omega, double t, double q[2], double qd[2], double qdd[2])
{
    double s1 = sin(omega * t), c1 = cos(omega * t), s2 = sin(2 * omega * t), c2 = cos(2 * omega * t);
    double s3 = sin(3 * omega * t), c3 = cos(3 * omega * t), w2 = omega * omega;
    q[0] = 0.5 + 0.4 * s1 + 0.1 * s2;
    q[1] = 0.8 + 0.3 * s1 - 0.1 * s3;
    qd[0] = omega * (0.4 * c1 + 0.2 * c2);
    qd[1] = omega * (0.3 * c1 - 0.3 * c3);
    qdd[0] = -w2 * (0.4 * s1 + 0.4 * s2);
    qdd[1] = -w2 * (0.3 * s1 - 0.9 * s3);
}

void joint_harmonic_desired(const JointHarmonicTrajectory *traj, double t, double *q, double *qd, double *qdd)
{
    double w[JOINT_HARMONICS], s[JOINT_HARMONICS], c[JOINT_HARMONICS];
    int j, k;
    for (k = 1; k <= JOINT_HARMONICS; k++) {   /* the same k w t for every joint: its sine and cosine once */
        w[k - 1] = k * traj->omega;
        s[k - 1] = sin(w[k - 1] * t);
        c[k - 1] = cos(w[k - 1] * t);
    }
    for (j = 0; j < traj->n; j++) {
        q[j] = traj->offset[j];
        qd[j] = qdd[j] = 0.0;
        for (k = 0; k < JOINT_HARMONICS; k++) {
            double a = traj->a[k][j];
            q[j] += a * s[k];
            qd[j] += a * w[k] * c[k];
            qdd[j] -= a * w[k] * w[k] * s[k];
        }
    }
}

int joint_harmonic_violation(const JointHarmonicTrajectory *traj, const double *lower, const double *upper,
                             const double *velocity_max)
{
    int j, k;
    for (j = 0; j < traj->n; j++) {
        double amplitude = 0.0, speed = 0.0;
        for (k = 1; k <= JOINT_HARMONICS; k++) {
            amplitude += fabs(traj->a[k - 1][j]);
            speed += k * fabs(traj->omega) * fabs(traj->a[k - 1][j]);
        }
        if (!(traj->offset[j] - amplitude >= lower[j] && traj->offset[j] + amplitude <= upper[j])) return j;
        if (velocity_max[j] > 0.0 && !(speed <= velocity_max[j])) return j;
    }
    return -1;
}
