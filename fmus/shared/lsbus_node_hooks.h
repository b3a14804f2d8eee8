/* The framework hooks both LS-BUS nodes (CanEncoderTx, CanEncoderRx) implement alike: included at the end of
 * their binding.c, where TERMINAL names their one terminal. Triggered clocks only; Tx_Data is emptied once the
 * importer has read it (fmi3UpdateDiscreteStates; LSBUS_NODE_FLUSH first, if the node defines it). */
#ifndef LSBUS_NODE_HOOKS_H
#define LSBUS_NODE_HOOKS_H
#ifndef LSBUS_NODE_FLUSH
#define LSBUS_NODE_FLUSH(inst) ((void)(inst))
#endif
Status model_update_discrete_states(ModelInstance *inst)
{
    LSBUS_NODE_FLUSH(inst);      /* a node's Tx work of this event not read yet (CanEncoderTx: its due frames) */
    TERMINAL.Tx_Data.size = 0;   /* read by the importer in this event */
    TERMINAL.Tx_Clock = 0;
    return STATUS_OK;
}

void model_enter_step_mode(ModelInstance *inst)
{
    (void)inst;
}

Status model_clock_interval(ModelInstance *inst, unsigned vr, double *interval, int *qualifier)
{
    (void)vr; (void)interval; (void)qualifier;
    fmu_log_error(inst, "fmi3GetIntervalDecimal: this FMU has only triggered clocks");
    return STATUS_ERROR;
}

Status model_servo_sample(ModelInstance *inst, double t, double period)
{
    (void)inst; (void)t; (void)period;
    return STATUS_OK;
}
#endif
