/* Logging shared by the glue of both FMI versions. */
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
