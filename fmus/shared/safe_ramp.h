/* Safe behaviour of the slave controllers while sensor_fault is set: a linear ramp over fault_ramp_time from
 * the last valid torque to a holding torque (gravity compensation at the held estimate). */
#ifndef SAFE_RAMP_H
#define SAFE_RAMP_H

static void safe_ramp(int n, const double *tau_last_valid, const double *hold, double elapsed, double ramp_time,
                      double *tau)
{
    double r = elapsed / ramp_time;
    int i;
    if (r > 1.0) r = 1.0;
    for (i = 0; i < n; i++) tau[i] = tau_last_valid[i] + (hold[i] - tau_last_valid[i]) * r;
}
#endif
