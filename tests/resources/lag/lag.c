/* A first-order lag, dy/dt = (K u - y) / T, as an FMI 2.0 co-simulation FMU.
 *
 * doStep integrates exactly for an input held over the step (zero-order hold):
 *   y(t + h) = K u + (y(t) - K u) exp(-h / T)
 * so the step response K (1 - exp(-t / T)) is reproduced to rounding, whatever the
 * communication step. It exists so that the co-simulation master's own cost shows:
 * one doStep is an exp() and a few flops.
 *
 * Value references (Real): 0 u (input), 1 y (output), 2 K, 3 T [s], 4 y0, 5 fail_at [s];
 * (Integer): 6 n_steps (output). fail_at >= 0 makes doStep return fmi2Error from
 * that communication point on (for the tests of failure handling).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

enum { VR_U = 0, VR_Y = 1, VR_K = 2, VR_T = 3, VR_Y0 = 4, VR_FAIL_AT = 5, VR_N_STEPS = 6 };

typedef struct {
    double u, y, K, T, y0, fail_at, time;
    int n_steps;
} State;

typedef struct {
    State s;
    fmi2CallbackFunctions cb;
    char name[128];
    int initializing;
} Lag;

static void log_error(Lag *c, const char *msg) {
    if (c->cb.logger) c->cb.logger(c->cb.componentEnvironment, c->name, fmi2Error, "logError", msg);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) {
    (void)c; (void)on; (void)n; (void)cats;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean logging) {
    (void)guid; (void)location; (void)visible; (void)logging;
    if (type != fmi2CoSimulation) return NULL;
    Lag *c = (Lag *)calloc(1, sizeof(Lag));
    if (!c) return NULL;
    if (functions) c->cb = *functions;
    snprintf(c->name, sizeof c->name, "%s", name ? name : "lag");
    c->s.K = 1.0; c->s.T = 0.1; c->s.fail_at = -1.0;
    return c;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stop_defined, fmi2Real stop) {
    (void)tol_defined; (void)tol; (void)stop_defined; (void)stop;
    ((Lag *)c)->s.time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { ((Lag *)c)->initializing = 1; return fmi2OK; }

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Lag *l = (Lag *)c;
    if (l->s.T <= 0.0) { log_error(l, "T must be > 0 s"); return fmi2Error; }
    l->s.y = l->s.y0;
    l->initializing = 0;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2Reset(fmi2Component c) {
    Lag *l = (Lag *)c;
    memset(&l->s, 0, sizeof l->s);
    l->s.K = 1.0; l->s.T = 0.1; l->s.fail_at = -1.0;
    return fmi2OK;
}

static double real_value(const Lag *l, fmi2ValueReference vr, int *ok) {
    *ok = 1;
    switch (vr) {
    case VR_U: return l->s.u;
    case VR_Y: return l->initializing ? l->s.y0 : l->s.y;
    case VR_K: return l->s.K;
    case VR_T: return l->s.T;
    case VR_Y0: return l->s.y0;
    case VR_FAIL_AT: return l->s.fail_at;
    default: *ok = 0; return 0.0;
    }
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    int ok;
    for (size_t i = 0; i < nvr; i++) {
        value[i] = real_value((Lag *)c, vr[i], &ok);
        if (!ok) return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    State *s = &((Lag *)c)->s;
    for (size_t i = 0; i < nvr; i++) {
        switch (vr[i]) {
        case VR_U: s->u = value[i]; break;
        case VR_K: s->K = value[i]; break;
        case VR_T: s->T = value[i]; break;
        case VR_Y0: s->y0 = value[i]; break;
        case VR_FAIL_AT: s->fail_at = value[i]; break;
        default: return fmi2Error;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != VR_N_STEPS) return fmi2Error;
        value[i] = ((Lag *)c)->s.n_steps;
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer v[]) {
    (void)c; (void)vr; (void)v;
    return nvr == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean v[]) {
    (void)c; (void)vr; (void)v;
    return nvr == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean v[]) {
    (void)c; (void)vr; (void)v;
    return nvr == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String v[]) {
    (void)c; (void)vr; (void)v;
    return nvr == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String v[]) {
    (void)c; (void)vr; (void)v;
    return nvr == 0 ? fmi2OK : fmi2Error;
}

/* The whole state is the State struct: copying it is getting it. */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    if (*state == NULL) *state = malloc(sizeof(State));
    if (*state == NULL) return fmi2Error;
    memcpy(*state, &((Lag *)c)->s, sizeof(State));
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    if (state == NULL) return fmi2Error;
    memcpy(&((Lag *)c)->s, state, sizeof(State));
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    (void)c;
    free(*state);
    *state = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    (void)c; (void)state;
    *size = sizeof(State);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    (void)c;
    if (size < sizeof(State)) return fmi2Error;
    memcpy(bytes, state, sizeof(State));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state) {
    if (size != sizeof(State)) { log_error((Lag *)c, "serialized state has the wrong size"); return fmi2Error; }
    if (*state == NULL) *state = malloc(sizeof(State));
    if (*state == NULL) return fmi2Error;
    memcpy(*state, bytes, sizeof(State));
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vu[], size_t nu,
                                        const fmi2ValueReference vk[], size_t nk, const fmi2Real dvk[],
                                        fmi2Real dvu[]) {
    (void)c; (void)vu; (void)nu; (void)vk; (void)nk; (void)dvk; (void)dvu;
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)c; (void)vr; (void)nvr; (void)order; (void)value;
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)c; (void)vr; (void)nvr; (void)order; (void)value;
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior_state) {
    (void)no_prior_state;
    Lag *l = (Lag *)c;
    State *s = &l->s;
    if (s->fail_at >= 0.0 && t >= s->fail_at) {
        log_error(l, "doStep failed on purpose (t >= fail_at)");
        return fmi2Error;
    }
    double target = s->K * s->u;
    s->y = target + (s->y - target) * exp(-h / s->T);
    s->time = t + h;
    s->n_steps += 1;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) {
    (void)c; (void)k; (void)v;
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    if (k != fmi2LastSuccessfulTime) return fmi2Discard;
    *v = ((Lag *)c)->s.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) {
    (void)c; (void)k; (void)v;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    (void)c; (void)k; (void)v;
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) {
    (void)c; (void)k; (void)v;
    return fmi2Discard;
}
