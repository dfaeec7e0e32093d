/* The interface between the shared FMI 2.0 glue of sampled blocks (fmi2Block.c) and one block.
 *
 * A block is a sampled system without continuous states: outputs y and the next state z' are a
 * function of the time t, the inputs u, the state z and the parameters p, evaluated once per sample:
 *
 *     (y, z') = block_eval(t, u, z, p)
 *
 * delta_cosim.export generates config.h (sizes, GUID, value-reference layout, names, start values,
 * bounds) and picks one implementation of the functions below: law_block.c (a control law, CasADi's
 * generated C) or table_block.c (a reference trajectory sampled on the master's grid).
 */
#ifndef DELTA_COSIM_BLOCK_H
#define DELTA_COSIM_BLOCK_H

#include <stddef.h>

#include "config.h"

/* Real value references come in blocks, in this order. */
#define VR_P    0              /* parameters, NP */
#define VR_U    (VR_P + NP)    /* inputs, NU */
#define VR_Y    (VR_U + NU)    /* outputs, NY */
#define VR_Z    (VR_Y + NY)    /* the block's state (local variables), NZ */
#define N_REALS (VR_Z + NZ)

/* Load what the block needs from the FMU's resources folder (a local path); NULL data is allowed.
 * Returns 0 or writes a one-line reason into msg. */
int block_load(const char* resources, void** data, char* msg, size_t size);
void block_free(void* data);
/* (t, u, z, p) -> (y, z_next). Returns 0 on success. */
int block_eval(void* data, double t, const double* u, const double* z, const double* p, double* y, double* z_next);

#endif
