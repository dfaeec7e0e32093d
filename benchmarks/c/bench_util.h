/* What the benchmark programs share: a monotonic clock and reading a file of doubles. */
#ifndef DELTA_COSIM_BENCH_UTIL_H
#define DELTA_COSIM_BENCH_UTIL_H

#include <stdio.h>
#include <stdlib.h>
#include <time.h>

/* Seconds on the monotonic clock. */
static double seconds(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

/* The whole file as doubles (native byte order, malloc'd); *count receives their number. NULL if
 * the file cannot be read. */
static double* read_doubles(const char* path, long* count)
{
    FILE* f = fopen(path, "rb");
    double* data = NULL;
    long bytes;
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    bytes = ftell(f);
    fseek(f, 0, SEEK_SET);
    *count = bytes / (long)sizeof(double);
    data = malloc(sizeof(double) * (*count + 1));
    if (data && fread(data, sizeof(double), *count, f) != (size_t)*count) {
        free(data);
        data = NULL;
    }
    fclose(f);
    return data;
}

#endif
