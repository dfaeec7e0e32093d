/* block.h for a control law: the CasADi-generated C of the law (the same file the co-simulation
 * master compiles and calls) evaluated on the FMU's variables.
 *
 * config.h names the law's function (LAW_FUNCTION), its work sizes (LAW_SZ_*) and the number of
 * gain entries (N_GAIN_ENTRIES) and nominal parameters (N_NOMINAL). Inputs u are theta, theta_dot,
 * theta_d, theta_dot_d, theta_ddot_d (3 each); parameters p are the gains, the nominal model and
 * the sample period dt; outputs y are tau and S (3 each); the state z is the law's own.
 */
#include "block.h"

int LAW_FUNCTION(const double** arg, double** res, long long int* iw, double* w, int mem);

int block_load(const char* resources, void** data, char* msg, size_t size)
{
    (void)resources; (void)msg; (void)size;
    *data = NULL; /* the law needs nothing but its parameters */
    return 0;
}

void block_free(void* data) { (void)data; }

int block_eval(void* data, double t, const double* u, const double* z, const double* p, double* y, double* z_next)
{
    long long int iw[LAW_SZ_IW + 1];
    double w[LAW_SZ_W + 1];
    /* The law's signature (delta_cosim/control/signals.py):
     * (theta, dtheta, theta_d, dtheta_d, ddtheta_d, state, gains, nominal, dt) -> (tau, S, state_next) */
    const double* arg[LAW_SZ_ARG + 9] = {u, u + 3, u + 6, u + 9, u + 12, z, p, p + N_GAIN_ENTRIES,
                                         p + N_GAIN_ENTRIES + N_NOMINAL};
    double* res[LAW_SZ_RES + 3] = {y, y + 3, z_next};
    (void)data; (void)t;
    return LAW_FUNCTION(arg, res, iw, w, 0);
}
