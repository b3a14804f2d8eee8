/* The link chain of a generated (URDF) variable table -> RigidModel, shared by the rigid (chain_family.h) and the
 * flexible (chain_flex_family.h) adapters. Per joint i: joint_type (0 revolute, 1 prismatic; the table's range
 * is 0..1), axis_x/y/z (frame i), rot_11..rot_33 and origin_x/y/z (fixed transform in the parent frame), mass,
 * com_x/y/z (frame i), inertia_xx..inertia_zz (about the centre of mass, frame i axes), rotor_inertia; g0 along
 * -z of the base. The conventions of src_c/rigid/serial_chain.h. */
#ifndef CHAIN_LINKS_H
#define CHAIN_LINKS_H
#include <string.h>
#include "rigid/serial_chain.h"

#define N MODEL_NUM_JOINTS

static void chain_links_of(const ModelData *d, RigidModel *model)
{
    int i;
    memset(model, 0, sizeof *model);
    model->n = N;
    for (i = 0; i < N; i++) {
        RigidJoint *j = &model->joint[i];
        j->type = d->joint_type[i] == RIGID_PRISMATIC ? RIGID_PRISMATIC : RIGID_REVOLUTE;   /* table range 0..1 */
        j->axis[0] = d->axis_x[i]; j->axis[1] = d->axis_y[i]; j->axis[2] = d->axis_z[i];
        j->rot[0] = d->rot_11[i]; j->rot[1] = d->rot_12[i]; j->rot[2] = d->rot_13[i];
        j->rot[3] = d->rot_21[i]; j->rot[4] = d->rot_22[i]; j->rot[5] = d->rot_23[i];
        j->rot[6] = d->rot_31[i]; j->rot[7] = d->rot_32[i]; j->rot[8] = d->rot_33[i];
        j->origin[0] = d->origin_x[i]; j->origin[1] = d->origin_y[i]; j->origin[2] = d->origin_z[i];
        j->mass = d->mass[i];
        j->com[0] = d->com_x[i]; j->com[1] = d->com_y[i]; j->com[2] = d->com_z[i];
        j->inertia[0] = d->inertia_xx[i]; j->inertia[1] = d->inertia_xy[i]; j->inertia[2] = d->inertia_xz[i];
        j->inertia[3] = d->inertia_xy[i]; j->inertia[4] = d->inertia_yy[i]; j->inertia[5] = d->inertia_yz[i];
        j->inertia[6] = d->inertia_xz[i]; j->inertia[7] = d->inertia_yz[i]; j->inertia[8] = d->inertia_zz[i];
        j->rotor_inertia = d->rotor_inertia[i];
    }
    model->gravity[2] = -d->g0;
}

#endif
