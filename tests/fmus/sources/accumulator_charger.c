/* Accumulator charging circuit, FMI 2.0 Model Exchange and Co-Simulation.
 *
 * A pump charges an accumulator of hydraulic capacitance V / beta while a consumer draws
 * the input flow `demand`:  dp/dt = beta / V (pump_flow pump_on - demand).
 * Exercises what a real user's FMU has beyond smooth dynamics:
 *   time event      the pump controller is enabled at t_enable (nextEventTime);
 *   state events    a pressure switch with hysteresis: pump on when p falls to p_low,
 *                   off when it reaches p_high (one event indicator);
 *   discrete states pump_on (Boolean) and starts (Integer, pump starts counted);
 *   feedthrough     net_flow = pump_flow pump_on - demand depends directly on the input.
 * SI units throughout.
 */
#define MODEL_GUID "{9d41c2aa-hydrahil-test-accumulator-charger-c}"

enum {
    VR_DEMAND,                                   /* input */
    VR_PRESSURE, VR_NET_FLOW,                    /* outputs */
    VR_P, VR_DP,                                 /* state, derivative */
    VR_BETA, VR_VOLUME, VR_PUMP_FLOW, VR_P_LOW, VR_P_HIGH, VR_T_ENABLE, VR_MAX_STEP,  /* parameters */
    N_REALS
};
enum { VR_STARTS, N_INTEGERS };
enum { VR_PUMP_ON, VR_ENABLED, N_BOOLEANS };
#define N_STATES 1
#define N_EVENT_INDICATORS 1
#define STATE_VR VR_P
#define DERIVATIVE_VR VR_DP

/* A switching point reached within this relative distance counts as reached (event location). */
#define SWITCH_TOLERANCE 1e-9

#include "fmi2_frame.c"

static void model_reset(ModelValues* m) {
    double* r = m->r;
    memset(m, 0, sizeof(*m));
    r[VR_BETA] = 1e9; r[VR_VOLUME] = 1e-3; r[VR_PUMP_FLOW] = 2e-5; r[VR_P_LOW] = 10e6; r[VR_P_HIGH] = 12e6;
    r[VR_T_ENABLE] = 0.1; r[VR_MAX_STEP] = 1e-3;
    r[VR_P] = 5.25e6;  /* switchings fall a third of a millisecond off the 1 ms grid */
}

static void model_update(ModelValues* m) {
    double* r = m->r;
    r[VR_NET_FLOW] = r[VR_PUMP_FLOW] * m->b[VR_PUMP_ON] - r[VR_DEMAND];
    r[VR_DP] = r[VR_BETA] / r[VR_VOLUME] * r[VR_NET_FLOW];
    r[VR_PRESSURE] = r[VR_P];
}

static void model_event_indicators(const ModelValues* m, double z[]) {
    const double* r = m->r;
    if (!m->b[VR_ENABLED]) z[0] = 1.0;
    else z[0] = m->b[VR_PUMP_ON] ? r[VR_P_HIGH] - r[VR_P] : r[VR_P] - r[VR_P_LOW];
}

static void model_event_update(ModelValues* m) {
    const double* r = m->r;
    if (!m->b[VR_ENABLED] && m->time >= r[VR_T_ENABLE] * (1 - SWITCH_TOLERANCE)) m->b[VR_ENABLED] = 1;
    if (m->b[VR_ENABLED]) {
        if (!m->b[VR_PUMP_ON] && r[VR_P] <= r[VR_P_LOW] * (1 + SWITCH_TOLERANCE)) {
            m->b[VR_PUMP_ON] = 1;
            m->i[VR_STARTS] += 1;
        } else if (m->b[VR_PUMP_ON] && r[VR_P] >= r[VR_P_HIGH] * (1 - SWITCH_TOLERANCE)) {
            m->b[VR_PUMP_ON] = 0;
        }
    }
    m->next_event_defined = !m->b[VR_ENABLED];
    m->next_event_time = r[VR_T_ENABLE];
}

static double model_max_step(const ModelValues* m) { return m->r[VR_MAX_STEP]; }
