/* Logging, value look-up and model set-up shared by the glue of both FMI versions. */
#include <stdarg.h>
#include <stdio.h>

#include "testfmu.h"

void tf_log(TfModel *model, TfStatus status, const char *format, ...)
{
    char message[512];
    va_list args;
    if (!model->log || (status == TF_OK && !model->logging_on))
        return;
    va_start(args, format);
    vsnprintf(message, sizeof message, format, args);
    va_end(args);
    model->log(model, status, status == TF_OK ? "logEvents" : status == TF_WARNING ? "logStatusWarning"
               : status == TF_DISCARD ? "logStatusDiscard" : status == TF_ERROR ? "logStatusError"
               : "logStatusFatal", message);
}

void tf_init_model(TfModel *model, void *host,
                   void (*log)(TfModel *model, TfStatus status, const char *category, const char *message),
                   int logging_on)
{
    model->host = host;
    model->log = log;
    model->logging_on = logging_on;
    tf_start_values(model);
}

void tf_reset_model(TfModel *model)
{
    tf_start_values(model);
    model->step_count = 0;
}

TfValue *tf_value(TfModel *model, unsigned vr, int for_set, const char *function)
{
    if (vr >= model->n_vars) {
        tf_log(model, TF_ERROR, "%s: no variable with value reference %u", function, vr);
        return NULL;
    }
    if (for_set && !model->v[vr].settable) {
        tf_log(model, TF_ERROR, "%s: variable %u cannot be set", function, vr);
        return NULL;
    }
    return &model->v[vr];
}
