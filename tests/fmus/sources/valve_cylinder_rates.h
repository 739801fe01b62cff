/* The valve-controlled cylinder's state rates, shared by its FMI 2.0 and FMI 3.0 C sources.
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
#include <math.h>

typedef struct {
    double Ps, Pt, m, d, beta, k, A, V0, rho, Cd, w, L, dp_lam, xv_max;
} CylinderParameters;

/* Flow through one metering edge [m^3/s] of opening xv [m] and pressure drop dp [Pa]. */
static double cylinder_edge_flow(const CylinderParameters* p, double xv, double dp) {
    return p->Cd * p->w * xv * sqrt(2.0 / p->rho) * dp / sqrt(sqrt(dp * dp + p->dp_lam * p->dp_lam));
}

/* rates = d/dt of state = {x [m], v [m/s], p1 [Pa], p2 [Pa]} with spool [m] and load_force [N]. */
static void cylinder_rates(const CylinderParameters* p, const double state[4], double spool, double load_force,
                           double rates[4]) {
    double xv = fmin(fmax(spool, -p->xv_max), p->xv_max);
    double x = state[0], v = state[1], p1 = state[2], p2 = state[3];
    double q1 = xv >= 0 ? cylinder_edge_flow(p, xv, p->Ps - p1) : cylinder_edge_flow(p, xv, p1 - p->Pt);
    double q2 = xv >= 0 ? cylinder_edge_flow(p, xv, p2 - p->Pt) : cylinder_edge_flow(p, xv, p->Ps - p2);
    rates[0] = v;
    rates[1] = (p->A * (p1 - p2) - p->d * v - p->k * x - load_force) / p->m;
    rates[2] = p->beta / (p->V0 + p->A * x) * (q1 - p->A * v);
    rates[3] = p->beta / (p->V0 + p->A * (p->L - x)) * (p->A * v - q2);
}

/* The rest state at position x [m] without load force: A (p1 - p2) = k x, p1 + p2 = Ps. */
static void cylinder_rest_state(const CylinderParameters* p, double x, double state[4]) {
    state[0] = x;
    state[1] = 0.0;
    state[2] = (p->Ps + p->k * x / p->A) / 2;
    state[3] = (p->Ps - p->k * x / p->A) / 2;
}
