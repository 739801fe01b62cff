/* FMI 2.0 frame shared by the C test FMUs: Model Exchange and Co-Simulation.
 *
 * A model file defines, before it includes this file:
 *   MODEL_GUID, N_REALS, N_INTEGERS, N_BOOLEANS, N_STATES, N_EVENT_INDICATORS,
 *   STATE_VR (value reference of the first state; the states are contiguous),
 *   DERIVATIVE_VR (value reference of the first derivative; contiguous),
 * and implements
 *   model_reset(ModelValues*)                  start values of every variable
 *   model_update(ModelValues*)                 derivatives and outputs from time, states and inputs
 *   model_event_indicators(const ModelValues*, z[]) the state event functions
 *   model_event_update(ModelValues*)           discrete update at an event; sets next_event_*
 *   model_max_step(const ModelValues*)         the internal RK4 step of the Co-Simulation [s]
 *
 * Co-Simulation integrates with classic RK4 substeps no longer than model_max_step,
 * stops exactly at time events and locates state events by bisection of the substep
 * (to 1e-13 s), then runs the same event update as Model Exchange.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define EVENT_TIME_TOLERANCE 1e-13

typedef struct {
    double time;
    double r[N_REALS];
    int i[N_INTEGERS > 0 ? N_INTEGERS : 1];
    int b[N_BOOLEANS > 0 ? N_BOOLEANS : 1];
    int next_event_defined;
    double next_event_time;
} ModelValues;

typedef struct {
    ModelValues v;
    fmi2Type type;
    fmi2CallbackFunctions callbacks;
    fmi2String name;
} Model;

static void model_reset(ModelValues* m);
static void model_update(ModelValues* m);
static void model_event_indicators(const ModelValues* m, double z[]);
static void model_event_update(ModelValues* m);
static double model_max_step(const ModelValues* m);

static void log_error(Model* model, const char* message) {
    if (model->callbacks.logger)
        model->callbacks.logger(model->callbacks.componentEnvironment, model->name, fmi2Error, "logStatusError",
                                message);
}

/* ---- common functions ---- */

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)c; (void)loggingOn; (void)nCategories; (void)categories;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions* functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)fmuResourceLocation; (void)visible; (void)loggingOn;
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) return NULL;
    Model* model = (Model*)calloc(1, sizeof(Model));
    if (!model) return NULL;
    model->type = fmuType;
    model->name = instanceName;
    if (functions) model->callbacks = *functions;
    model_reset(&model->v);
    return model;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    ((Model*)c)->v.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Model* model = (Model*)c;
    model_update(&model->v);
    if (model->type == fmi2CoSimulation) {  /* the initial event iteration, which Model Exchange leaves to the importer */
        model_event_update(&model->v);
        model_update(&model->v);
    }
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2Reset(fmi2Component c) {
    model_reset(&((Model*)c)->v);
    return fmi2OK;
}

static int valid(fmi2ValueReference vr, size_t n) { return vr < n; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Model* model = (Model*)c;
    model_update(&model->v);
    for (size_t k = 0; k < nvr; k++) {
        if (!valid(vr[k], N_REALS)) { log_error(model, "unknown Real value reference"); return fmi2Error; }
        value[k] = model->v.r[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    Model* model = (Model*)c;
    for (size_t k = 0; k < nvr; k++) {
        if (!valid(vr[k], N_INTEGERS)) { log_error(model, "unknown Integer value reference"); return fmi2Error; }
        value[k] = model->v.i[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    Model* model = (Model*)c;
    for (size_t k = 0; k < nvr; k++) {
        if (!valid(vr[k], N_BOOLEANS)) { log_error(model, "unknown Boolean value reference"); return fmi2Error; }
        value[k] = model->v.b[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)vr; (void)value;
    if (nvr == 0) return fmi2OK;
    log_error((Model*)c, "the model has no String variables");
    return fmi2Error;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Model* model = (Model*)c;
    for (size_t k = 0; k < nvr; k++) {
        if (!valid(vr[k], N_REALS)) { log_error(model, "unknown Real value reference"); return fmi2Error; }
        model->v.r[vr[k]] = value[k];
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    Model* model = (Model*)c;
    for (size_t k = 0; k < nvr; k++) {
        if (!valid(vr[k], N_INTEGERS)) { log_error(model, "unknown Integer value reference"); return fmi2Error; }
        model->v.i[vr[k]] = value[k];
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    Model* model = (Model*)c;
    for (size_t k = 0; k < nvr; k++) {
        if (!valid(vr[k], N_BOOLEANS)) { log_error(model, "unknown Boolean value reference"); return fmi2Error; }
        model->v.b[vr[k]] = value[k];
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)vr; (void)value;
    if (nvr == 0) return fmi2OK;
    log_error((Model*)c, "the model has no String variables");
    return fmi2Error;
}

/* ---- FMU state: a copy of the values ---- */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* FMUstate) {
    if (!*FMUstate) *FMUstate = malloc(sizeof(ModelValues));
    if (!*FMUstate) return fmi2Error;
    memcpy(*FMUstate, &((Model*)c)->v, sizeof(ModelValues));
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    memcpy(&((Model*)c)->v, FMUstate, sizeof(ModelValues));
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* FMUstate) {
    (void)c;
    free(*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t* size) {
    (void)c; (void)FMUstate;
    *size = sizeof(ModelValues);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    (void)c;
    if (size < sizeof(ModelValues)) return fmi2Error;
    memcpy(serializedState, FMUstate, sizeof(ModelValues));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate* FMUstate) {
    (void)c;
    if (size != sizeof(ModelValues)) return fmi2Error;
    if (!*FMUstate) *FMUstate = malloc(sizeof(ModelValues));
    if (!*FMUstate) return fmi2Error;
    memcpy(*FMUstate, serializedState, sizeof(ModelValues));
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    log_error((Model*)c, "directional derivatives are not provided");
    return fmi2Error;
}

/* ---- Model Exchange ---- */

fmi2Status fmi2EnterEventMode(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo* info) {
    Model* model = (Model*)c;
    memset(info, 0, sizeof(*info));
    model_event_update(&model->v);
    model_update(&model->v);
    info->nextEventTimeDefined = model->v.next_event_defined;
    info->nextEventTime = model->v.next_event_time;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean* enterEventMode, fmi2Boolean* terminateSimulation) {
    (void)c; (void)noSetFMUStatePriorToCurrentPoint;
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    ((Model*)c)->v.time = time;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    if (nx != N_STATES) return fmi2Error;
    memcpy(&((Model*)c)->v.r[STATE_VR], x, nx * sizeof(double));
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    Model* model = (Model*)c;
    if (nx != N_STATES) return fmi2Error;
    model_update(&model->v);
    memcpy(derivatives, &model->v.r[DERIVATIVE_VR], nx * sizeof(double));
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    if (ni != N_EVENT_INDICATORS) return fmi2Error;
    model_event_indicators(&((Model*)c)->v, eventIndicators);
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    if (nx != N_STATES) return fmi2Error;
    memcpy(x, &((Model*)c)->v.r[STATE_VR], nx * sizeof(double));
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    (void)c;
    for (size_t k = 0; k < nx; k++) x_nominal[k] = 1.0;
    return fmi2OK;
}

/* ---- Co-Simulation: RK4 substeps, time events met, state events located ---- */

static int any_crossing(const double before[], const double after[]) {
    for (int k = 0; k < N_EVENT_INDICATORS; k++)
        if ((before[k] > 0.0) != (after[k] > 0.0)) return 1;
    return 0;
}

/* One RK4 step of h [s] from the values in m (derivatives at m current). */
static void rk4_step(ModelValues* m, double h) {
    double x0[N_STATES], k1[N_STATES], k2[N_STATES], k3[N_STATES], k4[N_STATES];
    double* x = &m->r[STATE_VR];
    const double* dx = &m->r[DERIVATIVE_VR];
    double t0 = m->time;
    memcpy(x0, x, sizeof(x0));
    model_update(m); memcpy(k1, dx, sizeof(k1));
    for (int k = 0; k < N_STATES; k++) x[k] = x0[k] + h / 2 * k1[k];
    m->time = t0 + h / 2; model_update(m); memcpy(k2, dx, sizeof(k2));
    for (int k = 0; k < N_STATES; k++) x[k] = x0[k] + h / 2 * k2[k];
    model_update(m); memcpy(k3, dx, sizeof(k3));
    for (int k = 0; k < N_STATES; k++) x[k] = x0[k] + h * k3[k];
    m->time = t0 + h; model_update(m); memcpy(k4, dx, sizeof(k4));
    for (int k = 0; k < N_STATES; k++) x[k] = x0[k] + h / 6 * (k1[k] + 2 * k2[k] + 2 * k3[k] + k4[k]);
    model_update(m);
}

/* Advance m to t_end: substeps, and at a state event the bisected crossing and the event update. */
static void advance_to(ModelValues* m, double t_end) {
    double z0[N_EVENT_INDICATORS > 0 ? N_EVENT_INDICATORS : 1], z1[N_EVENT_INDICATORS > 0 ? N_EVENT_INDICATORS : 1];
    while (t_end - m->time > 1e-15 * (1.0 + fabs(t_end))) {
        double h = t_end - m->time;
        int n = (int)ceil(h / model_max_step(m) - 1e-9);
        if (n > 1) h /= n;
        ModelValues start = *m;
        model_event_indicators(m, z0);
        rk4_step(m, h);
        model_event_indicators(m, z1);
        if (N_EVENT_INDICATORS > 0 && any_crossing(z0, z1)) {
            double low = 0.0, high = h;
            while (high - low > EVENT_TIME_TOLERANCE) {
                double mid = (low + high) / 2;
                *m = start;
                rk4_step(m, mid);
                model_event_indicators(m, z1);
                if (any_crossing(z0, z1)) high = mid; else low = mid;
            }
            *m = start;
            rk4_step(m, high);
            model_event_update(m);
            model_update(m);
        }
    }
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    ModelValues* m = &((Model*)c)->v;
    double t_end = currentCommunicationPoint + communicationStepSize;
    m->time = currentCommunicationPoint;
    while (m->next_event_defined && m->next_event_time <= t_end) {
        advance_to(m, m->next_event_time);
        m->time = m->next_event_time;
        model_event_update(m);
        model_update(m);
    }
    advance_to(m, t_end);
    m->time = t_end;
    model_update(m);
    for (int k = 0; k < N_REALS; k++)
        if (!isfinite(m->r[k])) { log_error((Model*)c, "a value is not finite"); return fmi2Error; }
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)order; (void)value;
    if (nvr == 0) return fmi2OK;
    log_error((Model*)c, "input derivatives are not used");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)order; (void)value;
    if (nvr == 0) return fmi2OK;
    log_error((Model*)c, "output derivatives are not provided");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status* value) {
    (void)c; (void)s; *value = fmi2OK; return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real* value) {
    (void)s; *value = ((Model*)c)->v.time; return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer* value) {
    (void)c; (void)s; *value = 0; return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean* value) {
    (void)c; (void)s; *value = fmi2False; return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String* value) {
    (void)c; (void)s; *value = ""; return fmi2Discard;
}
