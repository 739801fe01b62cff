/* Valve-controlled symmetric cylinder as an FMI 2.0 FMU (co-simulation and model exchange).

   States: x piston position [m], v piston velocity [m/s], p_a, p_b chamber pressures [Pa].
   Inputs: u spool opening [fraction of xv_max], F_load load force [N], p_s supply pressure [Pa].
   Outputs: the states and spool, the ideal spool position clip(u, -1, 1) [fraction of xv_max].

     xv      = clip(u, -1, 1) xv_max
     Q_a,Q_b = Cd w xv sqrt(2/rho) r(dp),    r(dp) = dp / (dp^2 + dp_lam^2)^(1/4)
     dp_a/dt = beta / (V0 + A x)       (Q_a - A v)
     dp_b/dt = beta / (V0 + A (L - x)) (A v - Q_b)
     dv/dt   = (A (p_a - p_b) - d v - k x - F_load) / m

   Co-simulation integrates a communication step with classical RK4 substeps of at most h_max.
   Initialisation fails (fmi2Error) on a mass, volume, area or substep that is not positive.
   Test hooks: fmi2DoStep returns fmi2Error from time fail_at on (a negative value: never),
   the outputs are NaN from time nan_at on. */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

enum { X, V, PA, PB, NX };
enum {
    vr_x, vr_v, vr_p_a, vr_p_b, vr_der_x, vr_der_v, vr_der_p_a, vr_der_p_b,
    vr_u, vr_F_load, vr_p_s,
    vr_A, vr_m, vr_d, vr_k, vr_beta, vr_V0, vr_L, vr_rho, vr_Cd, vr_w, vr_xv_max, vr_p_t, vr_dp_lam,
    vr_x0, vr_h_max, vr_fail_at, vr_nan_at, vr_spool, vr_count
};

typedef struct {
    double time;
    double s[NX];
    double value[vr_count];   /* inputs and parameters by value reference */
    fmi2CallbackFunctions callbacks;
} Model;

static double orifice_root(double dp, double dp_lam) {
    return dp / sqrt(sqrt(dp * dp + dp_lam * dp_lam));
}

static double spool(const Model *m) {
    double u = m->value[vr_u];
    return u > 1.0 ? 1.0 : (u < -1.0 ? -1.0 : u);
}

static void rates(const Model *m, const double *s, double *ds) {
    const double *p = m->value;
    double xv = spool(m) * p[vr_xv_max];
    double gain = p[vr_Cd] * p[vr_w] * xv * sqrt(2.0 / p[vr_rho]);
    double qa, qb;
    if (xv >= 0.0) {
        qa = gain * orifice_root(p[vr_p_s] - s[PA], p[vr_dp_lam]);
        qb = gain * orifice_root(s[PB] - p[vr_p_t], p[vr_dp_lam]);
    } else {
        qa = gain * orifice_root(s[PA] - p[vr_p_t], p[vr_dp_lam]);
        qb = gain * orifice_root(p[vr_p_s] - s[PB], p[vr_dp_lam]);
    }
    ds[X] = s[V];
    ds[V] = (p[vr_A] * (s[PA] - s[PB]) - p[vr_d] * s[V] - p[vr_k] * s[X] - p[vr_F_load]) / p[vr_m];
    ds[PA] = p[vr_beta] / (p[vr_V0] + p[vr_A] * s[X]) * (qa - p[vr_A] * s[V]);
    ds[PB] = p[vr_beta] / (p[vr_V0] + p[vr_A] * (p[vr_L] - s[X])) * (p[vr_A] * s[V] - qb);
}

static void rk4(Model *m, double h) {
    double k1[NX], k2[NX], k3[NX], k4[NX], y[NX];
    int i;
    rates(m, m->s, k1);
    for (i = 0; i < NX; i++) y[i] = m->s[i] + 0.5 * h * k1[i];
    rates(m, y, k2);
    for (i = 0; i < NX; i++) y[i] = m->s[i] + 0.5 * h * k2[i];
    rates(m, y, k3);
    for (i = 0; i < NX; i++) y[i] = m->s[i] + h * k3[i];
    rates(m, y, k4);
    for (i = 0; i < NX; i++) m->s[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

static void rest_state(Model *m) {
    const double *p = m->value;
    double load = (p[vr_k] * p[vr_x0] + p[vr_F_load]) / p[vr_A];
    m->s[X] = p[vr_x0];
    m->s[V] = 0.0;
    m->s[PA] = (p[vr_p_s] + p[vr_p_t] + load) / 2.0;
    m->s[PB] = (p[vr_p_s] + p[vr_p_t] - load) / 2.0;
}

static double output(const Model *m, fmi2ValueReference vr) {
    double ds[NX];
    int nan_now = m->value[vr_nan_at] >= 0.0 && m->time >= m->value[vr_nan_at];
    if (vr <= vr_p_b) return nan_now ? NAN : m->s[vr];
    if (vr <= vr_der_p_b) {
        rates(m, m->s, ds);
        return ds[vr - vr_der_x];
    }
    if (vr == vr_spool) return spool(m);
    return m->value[vr];
}

static const double defaults[vr_count] = {
    0, 0, 0, 0, 0, 0, 0, 0,
    0.0, 0.0, 17e6,
    6.33e-4, 12.3, 250.0, 30e3, 689e6, 88.7e-6, 0.5, 847.0, 0.6, 20.75e-3, 1e-3, 0.0, 1e5,
    0.0, 1e-5, -1.0, -1.0, 0.0
};

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible, fmi2Boolean logging) {
    Model *m;
    (void)name; (void)type; (void)guid; (void)location; (void)visible; (void)logging;
    m = (Model *)calloc(1, sizeof(Model));
    if (!m) return NULL;
    memcpy(m->value, defaults, sizeof(defaults));
    if (functions) m->callbacks = *functions;
    return m;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)c; (void)on; (void)n; (void)cat; return fmi2OK;
}
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDefined, fmi2Real stop) {
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    ((Model *)c)->time = start;
    return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    const double *p = ((Model *)c)->value;
    if (p[vr_m] <= 0.0 || p[vr_V0] <= 0.0 || p[vr_A] <= 0.0 || p[vr_h_max] <= 0.0) return fmi2Error;
    rest_state((Model *)c);
    return fmi2OK;
}
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) {
    Model *m = (Model *)c;
    memcpy(m->value, defaults, sizeof(defaults));
    m->time = 0.0;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    size_t i;
    for (i = 0; i < n; i++) {
        if (vr[i] >= vr_count) return fmi2Error;
        value[i] = output((Model *)c, vr[i]);
    }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    size_t i;
    for (i = 0; i < n; i++) {
        if (vr[i] < vr_u || vr[i] >= vr_spool) return fmi2Error;
        ((Model *)c)->value[vr[i]] = value[i];
    }
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    Model *copy = (Model *)malloc(sizeof(Model));
    if (!copy) return fmi2Error;
    memcpy(copy, c, sizeof(Model));
    *state = copy;
    return fmi2OK;
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    memcpy(c, state, sizeof(Model));
    return fmi2OK;
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    (void)c; free(*state); *state = NULL; return fmi2OK;
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *size) {
    (void)c; (void)s; *size = sizeof(Model); return fmi2OK;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte bytes[], size_t size) {
    (void)c; if (size < sizeof(Model)) return fmi2Error; memcpy(bytes, s, sizeof(Model)); return fmi2OK;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *s) {
    (void)c; if (size < sizeof(Model)) return fmi2Error;
    *s = malloc(sizeof(Model)); if (!*s) return fmi2Error; memcpy(*s, bytes, sizeof(Model)); return fmi2OK;
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[]) {
    (void)c; (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz; return fmi2Error;
}

/* model exchange */
fmi2Status fmi2EnterEventMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    (void)c;
    memset(info, 0, sizeof(*info));
    return fmi2OK;
}
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    (void)c; (void)noSetFMUStatePriorToCurrentPoint;
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) { ((Model *)c)->time = time; return fmi2OK; }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    if (nx != NX) return fmi2Error;
    memcpy(((Model *)c)->s, x, sizeof(double) * NX);
    return fmi2OK;
}
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {
    if (nx != NX) return fmi2Error;
    rates((Model *)c, ((Model *)c)->s, dx);
    return fmi2OK;
}
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz) {
    (void)c; (void)z; return nz ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    if (nx != NX) return fmi2Error;
    memcpy(x, ((Model *)c)->s, sizeof(double) * NX);
    return fmi2OK;
}
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    static const double nominal[NX] = {0.1, 0.1, 1e7, 1e7};
    (void)c;
    if (nx != NX) return fmi2Error;
    memcpy(x_nominal, nominal, sizeof(nominal));
    return fmi2OK;
}

/* co-simulation */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)c; (void)vr; (void)order; (void)value; return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)c; (void)vr; (void)order; (void)value; return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Model *m = (Model *)c;
    int n, i;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (m->value[vr_fail_at] >= 0.0 && t >= m->value[vr_fail_at]) return fmi2Error;
    n = (int)ceil(h / m->value[vr_h_max] - 1e-9);
    if (n < 1) n = 1;
    for (i = 0; i < n; i++) rk4(m, h / n);
    m->time = t + h;
    return fmi2OK;
}
fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}
