/* FMI 2.0 Co-Simulation wrapper of the generated controller PREFIX (gearforge). One
 * fmi2DoStep runs one controller sample: it takes the inputs set since the last step (the
 * reference w .. w^(N_W-1), then the measurement), and sets the outputs u, s, the N_EST
 * estimates and the fault flags. With the model's reference filter, a last Real
 * input, the set-point, and a Boolean parameter `use_setpoint` (value reference 0): when it
 * is true, each step runs the generated filter on the set-point and the law takes its
 * w .. w^(N_W-1), the w inputs unread. The FMI types are declared here (the platform's
 * standard ones: fmi2Real is double, fmi2Integer and fmi2Boolean int). */
#include <stdlib.h>
#include <string.h>
#include "PREFIX.h"

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;
typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef void *(*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void *);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);
typedef struct {
    const fmi2CallbackLogger logger;
    const fmi2CallbackAllocateMemory allocateMemory;
    const fmi2CallbackFreeMemory freeMemory;
    const fmi2StepFinished stepFinished;
    const fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

#define EXPORT __attribute__((visibility("default")))

/* Value references: 0 .. N_IN-1 the inputs, then u, s, the estimates; integer 0 the faults;
 * boolean 0 `use_setpoint` (with the filter). */
#define VR_SETPOINT (N_W + N_X)
#define N_IN (N_W + N_X + FILTERED)
#define VR_U N_IN
#define VR_S (N_IN + 1)
#define VR_EST (N_IN + 2)
#define N_REAL (N_IN + 2 + N_EST)

typedef struct {
    PREFIX_state st;
#if FILTERED
    PREFIX_reference_state ref;
#endif
    int use_setpoint;
    double real[N_REAL];
    double time;
} instance;

static void outputs(instance *c, double u)
{
    int i;
    c->real[VR_U] = u;
    c->real[VR_S] = PREFIX_surface(&c->st);
    for (i = 0; i < N_EST; i++) {
        c->real[VR_EST + i] = PREFIX_estimates(&c->st)[i];
    }
}

static void restart(instance *c)
{
    memset(c->real, 0, sizeof c->real);
    PREFIX_init(&c->st);
#if FILTERED
    PREFIX_reference_init(&c->ref);
#endif
    c->use_setpoint = 0;
    outputs(c, 0.0);
    c->time = 0.0;
}

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }
EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[])
{
    (void)c; (void)on; (void)n; (void)cat;
    return fmi2OK;
}

EXPORT fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                                     const fmi2CallbackFunctions *functions, fmi2Boolean visible, fmi2Boolean logging)
{
    instance *c;
    (void)name; (void)location; (void)functions; (void)visible; (void)logging;
    if (type != fmi2CoSimulation || guid == NULL || strcmp(guid, "GUID") != 0) {
        return NULL;
    }
    c = (instance *)calloc(1, sizeof(instance));
    if (c != NULL) {
        restart(c);
    }
    return c;
}

EXPORT void fmi2FreeInstance(fmi2Component c) { free(c); }
EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol, fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop)
{
    (void)tol_defined; (void)tol; (void)stop_defined; (void)stop;
    ((instance *)c)->time = start;
    return fmi2OK;
}
EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
EXPORT fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
EXPORT fmi2Status fmi2Reset(fmi2Component c) { restart((instance *)c); return fmi2OK; }

EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[])
{
    size_t i;
    for (i = 0; i < n; i++) {
        if (vr[i] >= N_REAL) {
            return fmi2Error;
        }
        value[i] = ((instance *)c)->real[vr[i]];
    }
    return fmi2OK;
}
EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer value[])
{
    size_t i;
    for (i = 0; i < n; i++) {
        if (vr[i] != 0u) {
            return fmi2Error;
        }
        value[i] = (fmi2Integer)PREFIX_faults(&((instance *)c)->st);
    }
    return fmi2OK;
}
EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean value[])
{
    size_t i;
    for (i = 0; i < n; i++) {
        if (!FILTERED || vr[i] != 0u) {
            return fmi2Error;
        }
        value[i] = ((instance *)c)->use_setpoint;
    }
    return fmi2OK;
}
EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String value[])
{
    (void)c; (void)vr; (void)value;
    return n == 0 ? fmi2OK : fmi2Error;
}
EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[])
{
    size_t i;
    for (i = 0; i < n; i++) {
        if (vr[i] >= N_IN) {
            return fmi2Error;
        }
        ((instance *)c)->real[vr[i]] = value[i];
    }
    return fmi2OK;
}
EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer value[])
{
    (void)c; (void)vr; (void)value;
    return n == 0 ? fmi2OK : fmi2Error;
}
EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean value[])
{
    size_t i;
    for (i = 0; i < n; i++) {
        if (!FILTERED || vr[i] != 0u) {
            return fmi2Error;
        }
        ((instance *)c)->use_setpoint = value[i] != 0;
    }
    return fmi2OK;
}
EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String value[])
{
    (void)c; (void)vr; (void)value;
    return n == 0 ? fmi2OK : fmi2Error;
}
EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)c; (void)s; return fmi2Error; }
EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) { (void)c; (void)s; (void)n; return fmi2Error; }
EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) { (void)c; (void)s; (void)b; (void)n; return fmi2Error; }
EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) { (void)c; (void)b; (void)n; (void)s; return fmi2Error; }
EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[])
{
    (void)c; (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    return fmi2Error;
}
EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[], const fmi2Real value[])
{
    (void)c; (void)vr; (void)n; (void)order; (void)value;
    return fmi2Error;
}
EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[], fmi2Real value[])
{
    (void)c; (void)vr; (void)n; (void)order; (void)value;
    return fmi2Error;
}

/* One controller sample per communication step (the step size is the sample time). */
EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior)
{
    instance *inst = (instance *)c;
    REAL w[N_W];
    REAL x[N_X];
    int i;
    (void)no_prior;
    for (i = 0; i < N_W; i++) {
        w[i] = (REAL)inst->real[i];
    }
#if FILTERED
    if (inst->use_setpoint) {
        PREFIX_reference_step(&inst->ref, (REAL)inst->real[VR_SETPOINT], w);
    }
#endif
    for (i = 0; i < N_X; i++) {
        x[i] = (REAL)inst->real[N_W + i];
    }
    outputs(inst, (double)PREFIX_step(&inst->st, w, x));
    inst->time = t + h;
    return fmi2OK;
}
EXPORT fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }
EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) { (void)c; (void)s; (void)v; return fmi2Discard; }
EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v)
{
    if (s != fmi2LastSuccessfulTime) {
        return fmi2Discard;
    }
    *v = ((instance *)c)->time;
    return fmi2OK;
}
EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) { (void)c; (void)s; (void)v; return fmi2Discard; }
EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) { (void)c; (void)s; (void)v; return fmi2Discard; }
EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) { (void)c; (void)s; (void)v; return fmi2Discard; }
