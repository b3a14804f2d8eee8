/* The FMI 3 functions no orchestrator test FMU supports (Model Exchange, Scheduled Execution, configuration
 * mode, FMU state, derivatives, interval fractions and shifts, continuous states): included by fmi3_glue.c
 * and lsbus/LsNode.c after they define REFUSED(instance) (log, return fmi3Error). */
fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String resources,
                                          fmi3Boolean visible, fmi3Boolean logging_on,
                                          fmi3InstanceEnvironment environment, fmi3LogMessageCallback log_message)
{
    (void)name; (void)token; (void)resources; (void)visible; (void)logging_on; (void)environment; (void)log_message;
    return NULL;
}
fmi3Instance fmi3InstantiateScheduledExecution(fmi3String name, fmi3String token, fmi3String resources,
                                               fmi3Boolean visible, fmi3Boolean logging_on,
                                               fmi3InstanceEnvironment environment,
                                               fmi3LogMessageCallback log_message, fmi3ClockUpdateCallback clock_update,
                                               fmi3LockPreemptionCallback lock, fmi3UnlockPreemptionCallback unlock)
{
    (void)name; (void)token; (void)resources; (void)visible; (void)logging_on; (void)environment; (void)log_message;
    (void)clock_update; (void)lock; (void)unlock;
    return NULL;
}
fmi3Status fmi3EnterConfigurationMode(fmi3Instance i) { REFUSED(i); }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance i) { REFUSED(i); }
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance i) { REFUSED(i); }
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance i, fmi3ValueReference vr, size_t *n)
{ (void)vr; (void)n; REFUSED(i); }
fmi3Status fmi3GetVariableDependencies(fmi3Instance i, fmi3ValueReference dependent, size_t e[],
                                       fmi3ValueReference independents[], size_t k[], fmi3DependencyKind d[], size_t n)
{ (void)dependent; (void)e; (void)independents; (void)k; (void)d; (void)n; REFUSED(i); }
fmi3Status fmi3GetFMUState(fmi3Instance i, fmi3FMUState *s) { (void)s; REFUSED(i); }
fmi3Status fmi3SetFMUState(fmi3Instance i, fmi3FMUState s) { (void)s; REFUSED(i); }
fmi3Status fmi3FreeFMUState(fmi3Instance i, fmi3FMUState *s) { (void)s; REFUSED(i); }
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance i, fmi3FMUState s, size_t *n) { (void)s; (void)n; REFUSED(i); }
fmi3Status fmi3SerializeFMUState(fmi3Instance i, fmi3FMUState s, fmi3Byte b[], size_t n)
{ (void)s; (void)b; (void)n; REFUSED(i); }
fmi3Status fmi3DeserializeFMUState(fmi3Instance i, const fmi3Byte b[], size_t n, fmi3FMUState *s)
{ (void)s; (void)b; (void)n; REFUSED(i); }
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance i, const fmi3ValueReference u[], size_t nu,
                                        const fmi3ValueReference k[], size_t nk, const fmi3Float64 s[], size_t ns,
                                        fmi3Float64 r[], size_t nr)
{ (void)u; (void)nu; (void)k; (void)nk; (void)s; (void)ns; (void)r; (void)nr; REFUSED(i); }
fmi3Status fmi3GetAdjointDerivative(fmi3Instance i, const fmi3ValueReference u[], size_t nu,
                                    const fmi3ValueReference k[], size_t nk, const fmi3Float64 s[], size_t ns,
                                    fmi3Float64 r[], size_t nr)
{ (void)u; (void)nu; (void)k; (void)nk; (void)s; (void)ns; (void)r; (void)nr; REFUSED(i); }
fmi3Status fmi3GetIntervalFraction(fmi3Instance i, const fmi3ValueReference vr[], size_t n, fmi3UInt64 c[],
                                   fmi3UInt64 r[], fmi3IntervalQualifier q[])
{ (void)vr; (void)n; (void)c; (void)r; (void)q; REFUSED(i); }
fmi3Status fmi3GetShiftDecimal(fmi3Instance i, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[])
{ (void)vr; (void)n; (void)v; REFUSED(i); }
fmi3Status fmi3GetShiftFraction(fmi3Instance i, const fmi3ValueReference vr[], size_t n, fmi3UInt64 c[],
                                fmi3UInt64 r[])
{ (void)vr; (void)n; (void)c; (void)r; REFUSED(i); }
fmi3Status fmi3SetIntervalDecimal(fmi3Instance i, const fmi3ValueReference vr[], size_t n, const fmi3Float64 v[])
{ (void)vr; (void)n; (void)v; REFUSED(i); }
fmi3Status fmi3SetIntervalFraction(fmi3Instance i, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 c[],
                                   const fmi3UInt64 r[])
{ (void)vr; (void)n; (void)c; (void)r; REFUSED(i); }
fmi3Status fmi3SetShiftDecimal(fmi3Instance i, const fmi3ValueReference vr[], size_t n, const fmi3Float64 v[])
{ (void)vr; (void)n; (void)v; REFUSED(i); }
fmi3Status fmi3SetShiftFraction(fmi3Instance i, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 c[],
                                const fmi3UInt64 r[])
{ (void)vr; (void)n; (void)c; (void)r; REFUSED(i); }
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance i) { REFUSED(i); }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance i, fmi3Boolean n, fmi3Boolean *e, fmi3Boolean *t)
{ (void)n; (void)e; (void)t; REFUSED(i); }
fmi3Status fmi3SetTime(fmi3Instance i, fmi3Float64 t) { (void)t; REFUSED(i); }
fmi3Status fmi3SetContinuousStates(fmi3Instance i, const fmi3Float64 x[], size_t n) { (void)x; (void)n; REFUSED(i); }
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance i, fmi3Float64 d[], size_t n) { (void)d; (void)n; REFUSED(i); }
fmi3Status fmi3GetEventIndicators(fmi3Instance i, fmi3Float64 e[], size_t n) { (void)e; (void)n; REFUSED(i); }
fmi3Status fmi3GetContinuousStates(fmi3Instance i, fmi3Float64 x[], size_t n) { (void)x; (void)n; REFUSED(i); }
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance i, fmi3Float64 x[], size_t n) { (void)x; (void)n; REFUSED(i); }
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance i, size_t *n) { (void)n; REFUSED(i); }
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance i, size_t *n) { (void)n; REFUSED(i); }
fmi3Status fmi3GetOutputDerivatives(fmi3Instance i, const fmi3ValueReference vr[], size_t n, const fmi3Int32 o[],
                                    fmi3Float64 v[], size_t nv)
{ (void)vr; (void)n; (void)o; (void)v; (void)nv; REFUSED(i); }
fmi3Status fmi3ActivateModelPartition(fmi3Instance i, fmi3ValueReference vr, fmi3Float64 t)
{ (void)vr; (void)t; REFUSED(i); }
