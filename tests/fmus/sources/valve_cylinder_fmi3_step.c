/* What FMPy's FMI 3.0 source-FMU template (fmpy.template.create_fmu) needs written in to be the
 * valve-controlled cylinder: the rest state at initialisation and the step. The template holds
 * every variable as a field of its Model struct; the state lives in the outputs position,
 * velocity, pressure_a and pressure_b. The step integrates valve_cylinder_rates.h with RK4
 * substeps no longer than max_step, the inputs held over the step.
 */
#include "valve_cylinder_rates.h"

static CylinderParameters cylinder_parameters(const Model* model) {
    CylinderParameters p = {model->Ps, model->Pt, model->m, model->d, model->beta, model->k, model->A,
                            model->V0, model->rho, model->Cd, model->w, model->L, model->dp_lam, model->xv_max};
    return p;
}

/* At rest at 5 cm without load force. */
static void cylinder_initialize(Model* model) {
    CylinderParameters p = cylinder_parameters(model);
    double state[4];
    cylinder_rest_state(&p, 0.05, state);
    model->position = state[0]; model->velocity = state[1]; model->pressure_a = state[2]; model->pressure_b = state[3];
}

/* From t [s] over h [s]. */
static void cylinder_step(Model* model, double t, double h) {
    CylinderParameters p = cylinder_parameters(model);
    double s[4] = {model->position, model->velocity, model->pressure_a, model->pressure_b};
    double k1[4], k2[4], k3[4], k4[4], y[4];
    int n = (int)ceil(h / model->max_step - 1e-9);
    double dt = h / (n > 1 ? n : 1);
    for (int step = 0; step < (n > 1 ? n : 1); step++) {
        cylinder_rates(&p, s, model->spool, model->load_force, k1);
        for (int i = 0; i < 4; i++) y[i] = s[i] + dt / 2 * k1[i];
        cylinder_rates(&p, y, model->spool, model->load_force, k2);
        for (int i = 0; i < 4; i++) y[i] = s[i] + dt / 2 * k2[i];
        cylinder_rates(&p, y, model->spool, model->load_force, k3);
        for (int i = 0; i < 4; i++) y[i] = s[i] + dt * k3[i];
        cylinder_rates(&p, y, model->spool, model->load_force, k4);
        for (int i = 0; i < 4; i++) s[i] += dt / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
    }
    model->position = s[0]; model->velocity = s[1]; model->pressure_a = s[2]; model->pressure_b = s[3];
    model->time = t + h;
}
