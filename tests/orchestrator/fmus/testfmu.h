/* Small standalone test FMUs of the orchestrator tests (not the project's FMU framework): a value store
 * indexed by value reference, one model file per FMU, FMI 2 and FMI 3 glue (fmi2_glue.c, fmi3_glue.c). */
#ifndef TESTFMU_H
#define TESTFMU_H

#include <stddef.h>
#include <stdint.h>

#define TF_MAX_VARS 64
#define TF_TEXT 256

typedef enum {
    TF_FLOAT64, TF_FLOAT32, TF_INT8, TF_UINT8, TF_INT16, TF_UINT16, TF_INT32, TF_UINT32, TF_INT64, TF_UINT64,
    TF_BOOLEAN, TF_STRING, TF_BINARY, TF_ENUMERATION
} TfType;

typedef enum { TF_OK = 0, TF_WARNING = 1, TF_DISCARD = 2, TF_ERROR = 3, TF_FATAL = 4 } TfStatus;

typedef struct {
    TfType type;
    int settable;               /* parameter or input */
    double real;                /* Float64, Float32 */
    int64_t integer;            /* signed integers, Enumeration */
    uint64_t unsigned_integer;  /* unsigned integers */
    int boolean;
    char text[TF_TEXT];         /* String */
    unsigned char bytes[TF_TEXT];
    size_t n_bytes;             /* Binary */
} TfValue;

typedef struct TfModel {
    TfValue v[TF_MAX_VARS];
    size_t n_vars;
    int logging_on;
    int step_count;
    void (*log)(struct TfModel *model, TfStatus status, const char *category, const char *message);
    void *host;                 /* the glue's instance */
} TfModel;

/* generated from the model's variable table (build_test_fmus.py): types, settable flags, start values */
void tf_start_values(TfModel *model);

/* the model */
TfStatus tf_initialize(TfModel *model);                 /* leaving initialization mode */
/* one communication step; returns TF_OK, or TF_DISCARD with *terminate = 1 and *end_time set when the model
 * ends the simulation inside [t, t + h], or TF_ERROR */
TfStatus tf_do_step(TfModel *model, double t, double h, int *terminate, double *end_time);

void tf_log(TfModel *model, TfStatus status, const char *format, ...);

/* shared by both glues (common.c) */
void tf_init_model(TfModel *model, void *host,
                   void (*log)(TfModel *model, TfStatus status, const char *category, const char *message),
                   int logging_on);                                    /* after instantiation: start values */
void tf_reset_model(TfModel *model);                                    /* reset: start values, no steps */
/* the variable with value reference vr, or NULL (logged) when there is none or it cannot be set */
TfValue *tf_value(TfModel *model, unsigned vr, int for_set, const char *function);

#endif
