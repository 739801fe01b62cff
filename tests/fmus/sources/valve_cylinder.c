/* Valve-controlled symmetric cylinder, FMI 2.0 Model Exchange and Co-Simulation: the rates of
 * valve_cylinder_rates.h in the frame of fmi2_frame.c. SI units throughout.
 */
#define MODEL_GUID "{5b0e3f6c-hydrahil-test-valve-cylinder-c}"

enum {
    VR_SPOOL, VR_LOAD_FORCE,                                    /* inputs */
    VR_POSITION, VR_VELOCITY, VR_PRESSURE_A, VR_PRESSURE_B,     /* outputs */
    VR_X, VR_V, VR_P1, VR_P2,                                   /* states */
    VR_DX, VR_DV, VR_DP1, VR_DP2,                               /* derivatives */
    VR_PS, VR_PT, VR_M, VR_D, VR_BETA, VR_K, VR_A, VR_V0, VR_RHO, VR_CD, VR_W, VR_L, VR_DP_LAM, VR_XV_MAX,
    VR_MAX_STEP,                                                /* parameters */
    N_REALS
};
#define N_INTEGERS 0
#define N_BOOLEANS 0
#define N_STATES 4
#define N_EVENT_INDICATORS 0
#define STATE_VR VR_X
#define DERIVATIVE_VR VR_DX

#include "fmi2_frame.c"
#include "valve_cylinder_rates.h"

static CylinderParameters parameters(const double* r) {
    CylinderParameters p = {r[VR_PS], r[VR_PT], r[VR_M], r[VR_D], r[VR_BETA], r[VR_K], r[VR_A], r[VR_V0],
                            r[VR_RHO], r[VR_CD], r[VR_W], r[VR_L], r[VR_DP_LAM], r[VR_XV_MAX]};
    return p;
}

static void model_reset(ModelValues* m) {
    double* r = m->r;
    memset(m, 0, sizeof(*m));
    r[VR_PS] = 17e6; r[VR_PT] = 0.0; r[VR_M] = 12.3; r[VR_D] = 250.0; r[VR_BETA] = 689e6; r[VR_K] = 30e3;
    r[VR_A] = 6.33e-4; r[VR_V0] = 88.7e-6; r[VR_RHO] = 847.0; r[VR_CD] = 0.6; r[VR_W] = 20.75e-3; r[VR_L] = 0.5;
    r[VR_DP_LAM] = 1e5; r[VR_XV_MAX] = 1e-3; r[VR_MAX_STEP] = 1e-5;
    CylinderParameters p = parameters(r);
    cylinder_rest_state(&p, 0.05, &r[VR_X]);
}

static void model_update(ModelValues* m) {
    double* r = m->r;
    CylinderParameters p = parameters(r);
    cylinder_rates(&p, &r[VR_X], r[VR_SPOOL], r[VR_LOAD_FORCE], &r[VR_DX]);
    r[VR_POSITION] = r[VR_X]; r[VR_VELOCITY] = r[VR_V]; r[VR_PRESSURE_A] = r[VR_P1]; r[VR_PRESSURE_B] = r[VR_P2];
}

static void model_event_indicators(const ModelValues* m, double z[]) { (void)m; (void)z; }

static void model_event_update(ModelValues* m) { m->next_event_defined = 0; }

static double model_max_step(const ModelValues* m) { return m->r[VR_MAX_STEP]; }
