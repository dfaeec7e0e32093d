/* block.h for a reference trajectory: the master's own samples of it, a table on its time grid.
 *
 * resources/reference.bin holds TABLE_ROWS rows of NY doubles (little-endian), row n the sample at
 * t_n = n * TABLE_STEP, exactly the values the co-simulation master computes for its grid. At a
 * grid time (to 1e-9 of a step) the output is that row; between grid times it is interpolated
 * linearly; before the first and after the last row it holds the end row (the trajectory rests).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "block.h"

int block_load(const char* resources, void** data, char* msg, size_t size)
{
    char path[4096];
    FILE* f;
    double* table;
    size_t n = (size_t)TABLE_ROWS * NY, got;
    *data = NULL;
    if (!resources) {
        snprintf(msg, size, "no resource location (a file:// URI) given: the reference table cannot be found");
        return 1;
    }
    snprintf(path, sizeof path, "%s%sreference.bin", resources,
             resources[0] && resources[strlen(resources) - 1] == '/' ? "" : "/");
    if (!(f = fopen(path, "rb"))) {
        snprintf(msg, size, "cannot open %s: the FMU's resources are incomplete", path);
        return 1;
    }
    table = (double*)malloc(sizeof(double) * n);
    got = table ? fread(table, sizeof(double), n, f) : 0;
    fclose(f);
    if (got != n) {
        free(table);
        snprintf(msg, size, "%s holds %zu of the %zu values this build expects", path, got, n);
        return 1;
    }
    *data = table;
    return 0;
}

void block_free(void* data) { free(data); }

int block_eval(void* data, double t, const double* u, const double* z, const double* p, double* y, double* z_next)
{
    const double* table = (const double*)data;
    double x = t / TABLE_STEP, n = nearbyint(x), w;
    long lo;
    int k;
    (void)u; (void)z; (void)p; (void)z_next;
    if (fabs(x - n) <= 1e-9 * (1.0 + fabs(x))) {
        lo = n < 0 ? 0 : n > TABLE_ROWS - 1 ? TABLE_ROWS - 1 : (long)n;
        memcpy(y, table + lo * NY, sizeof(double) * NY);
        return 0;
    }
    if (x <= 0 || x >= TABLE_ROWS - 1) {
        memcpy(y, table + (x <= 0 ? 0 : (long)(TABLE_ROWS - 1) * NY), sizeof(double) * NY);
        return 0;
    }
    lo = (long)floor(x);
    w = x - (double)lo;
    for (k = 0; k < NY; k++) y[k] = (1.0 - w) * table[lo * NY + k] + w * table[(lo + 1) * NY + k];
    return 0;
}
