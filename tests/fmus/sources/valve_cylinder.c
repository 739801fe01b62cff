/* Valve-controlled symmetric cylinder, FMI 2.0 Model Exchange and Co-Simulation.
 *
 * Sharp-edged orifices of a critically lapped spool (laminar below dp_lam), two chamber
 * pressures with the oil's bulk modulus, a piston with viscous friction, load stiffness
 * and an external load force:
 *   q      = Cd w xv sqrt(2/rho) dp / (dp^2 + dp_lam^2)^(1/4)   per metering edge
 *   dp1/dt = beta / (V0 + A x)       (q1 - A v)
 *   dp2/dt = beta / (V0 + A (L - x)) (A v - q2)
 *   m dv/dt = A (p1 - p2) - d v - k x - load_force
 * The spool input is clipped to +-xv_max. SI units throughout.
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

static void model_reset(ModelValues* m) {
    double* r = m->r;
    memset(m, 0, sizeof(*m));
    r[VR_PS] = 17e6; r[VR_PT] = 0.0; r[VR_M] = 12.3; r[VR_D] = 250.0; r[VR_BETA] = 689e6; r[VR_K] = 30e3;
    r[VR_A] = 6.33e-4; r[VR_V0] = 88.7e-6; r[VR_RHO] = 847.0; r[VR_CD] = 0.6; r[VR_W] = 20.75e-3; r[VR_L] = 0.5;
    r[VR_DP_LAM] = 1e5; r[VR_XV_MAX] = 1e-3; r[VR_MAX_STEP] = 1e-5;
    /* at rest at 5 cm, no load force: A (p1 - p2) = k x, p1 + p2 = Ps */
    r[VR_X] = 0.05;
    r[VR_P1] = (r[VR_PS] + r[VR_K] * r[VR_X] / r[VR_A]) / 2;
    r[VR_P2] = (r[VR_PS] - r[VR_K] * r[VR_X] / r[VR_A]) / 2;
}

/* Flow through one metering edge [m^3/s] of opening xv [m] and pressure drop dp [Pa]. */
static double orifice(const double* r, double xv, double dp) {
    return r[VR_CD] * r[VR_W] * xv * sqrt(2.0 / r[VR_RHO]) * dp / sqrt(sqrt(dp * dp + r[VR_DP_LAM] * r[VR_DP_LAM]));
}

static void model_update(ModelValues* m) {
    double* r = m->r;
    double xv = fmin(fmax(r[VR_SPOOL], -r[VR_XV_MAX]), r[VR_XV_MAX]);
    double x = r[VR_X], v = r[VR_V], p1 = r[VR_P1], p2 = r[VR_P2];
    double q1 = xv >= 0 ? orifice(r, xv, r[VR_PS] - p1) : orifice(r, xv, p1 - r[VR_PT]);
    double q2 = xv >= 0 ? orifice(r, xv, p2 - r[VR_PT]) : orifice(r, xv, r[VR_PS] - p2);
    r[VR_DX] = v;
    r[VR_DV] = (r[VR_A] * (p1 - p2) - r[VR_D] * v - r[VR_K] * x - r[VR_LOAD_FORCE]) / r[VR_M];
    r[VR_DP1] = r[VR_BETA] / (r[VR_V0] + r[VR_A] * x) * (q1 - r[VR_A] * v);
    r[VR_DP2] = r[VR_BETA] / (r[VR_V0] + r[VR_A] * (r[VR_L] - x)) * (r[VR_A] * v - q2);
    r[VR_POSITION] = x; r[VR_VELOCITY] = v; r[VR_PRESSURE_A] = p1; r[VR_PRESSURE_B] = p2;
}

static void model_event_indicators(const ModelValues* m, double z[]) { (void)m; (void)z; }

static void model_event_update(ModelValues* m) { m->next_event_defined = 0; }

static double model_max_step(const ModelValues* m) { return m->r[VR_MAX_STEP]; }
