/* The limit of a co-simulation step: the master's loop in bare C, no Python in it.
 *
 * It dlopens the same plant FMU binary and the same compiled control-law library that
 * `delta-cosim run` uses and, per communication step n (t = n*h), does what the master does:
 * fmi2GetReal of the outputs, the law (CasADi calling convention) on those outputs and the reference
 * row n, the controller state update, fmi2SetReal of the torque, recording of (y, tau, S), and
 * fmi2DoStep over [t_n, t_n + h]. Only the loop is timed; instantiation and initialisation are not.
 *
 * Built as a shared library, so the benchmark calls it in its own process (ctypes):
 *   int cosim_loop_run(const char* config, double* step_us, int max_repeats, int* repeats,
 *                      long long* evaluations, char* error, size_t error_size);
 * It returns 0 and fills step_us[r] for r < *repeats (µs per step) and *evaluations (RHS evaluations of
 * the last repeat, -1 unless the FMU is the instrumented build of bench_fmu_rhs.py), or returns 2
 * with a one-line reason in error. The config file is written by benchmarks/bench_step.py (format:
 * read_config). The last repeat's record (rows of y, tau, S as doubles) goes to the config's record
 * path, so the benchmark can check that this loop computes exactly what the master computes.
 * Compiled with -DCOSIM_LOOP_MAIN it is also a program: `cosim_loop CONFIG` prints the figures as JSON.
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "bench_util.h"
#include "fmi2FunctionTypes.h"

#define MAX_VARS 64
#define MAX_PATH 4096
#define MAX_REPEATS 1000

typedef long long int casadi_int;
typedef int (*law_fn)(const double** arg, double** res, casadi_int* iw, double* w, int mem);
typedef int (*law_work_fn)(casadi_int* sz_arg, casadi_int* sz_res, casadi_int* sz_iw, casadi_int* sz_w);
typedef int (*law_checkout_fn)(void);
typedef void (*law_release_fn)(int);
typedef long long (*counter_fn)(void);

typedef struct {
    char fmu_library[MAX_PATH], guid[256], resource_uri[MAX_PATH], law_library[MAX_PATH], law_symbol[256];
    char reference[MAX_PATH], record[MAX_PATH];
    long steps;
    int repeats, n_reals, n_integers, n_out, n_in, state_size, n_gains;
    double h, dt;
    fmi2ValueReference real_vr[MAX_VARS], integer_vr[MAX_VARS], out_vr[MAX_VARS], in_vr[3];
    double real_value[MAX_VARS], gains[MAX_VARS], nominal[13];
    int integer_value[MAX_VARS];
} Config;

/* Everything one call acquires, released on success and on failure alike (static: survives longjmp). */
static struct {
    void *fmu, *law_lib;
    fmi2Component component;
    fmi2FreeInstanceTYPE* free_instance;
    void* blocks[9];
} held;

static jmp_buf bail;
static char failure[512];

/* Record the reason and unwind to cosim_loop_run. */
static void die(const char* fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(failure, sizeof failure, fmt, ap);
    va_end(ap);
    longjmp(bail, 1);
}

static void* held_alloc(int slot, size_t count, size_t size)
{
    void* block = calloc(count ? count : 1, size);
    if (!block) die("out of memory");
    held.blocks[slot] = block;
    return block;
}

static void release_held(void)
{
    int k;
    if (held.component) held.free_instance(held.component);
    for (k = 0; k < 9; k++) free(held.blocks[k]);
    if (held.law_lib) dlclose(held.law_lib);
    if (held.fmu) dlclose(held.fmu);
    memset(&held, 0, sizeof held);
}

static void expect(FILE* f, const char* key)
{
    char word[256];
    if (fscanf(f, "%255s", word) != 1 || strcmp(word, key) != 0) die("config: expected key '%s'", key);
}

static int read_count(FILE* f, const char* key, int max)
{
    int n;
    expect(f, key);
    if (fscanf(f, "%d", &n) != 1 || n < 0 || n > max) die("config: bad count for '%s'", key);
    return n;
}

/* The config is whitespace-separated "key value..." in exactly this order (paths without spaces). */
static void read_config(const char* path, Config* c)
{
    int k;
    FILE* f = fopen(path, "r");
    if (!f) die("cannot open config %s", path);
    expect(f, "fmu_library"); if (fscanf(f, "%4095s", c->fmu_library) != 1) die("config: fmu_library");
    expect(f, "guid"); if (fscanf(f, "%255s", c->guid) != 1) die("config: guid");
    expect(f, "resource_uri"); if (fscanf(f, "%4095s", c->resource_uri) != 1) die("config: resource_uri");
    expect(f, "law_library"); if (fscanf(f, "%4095s", c->law_library) != 1) die("config: law_library");
    expect(f, "law_symbol"); if (fscanf(f, "%255s", c->law_symbol) != 1) die("config: law_symbol");
    expect(f, "steps"); if (fscanf(f, "%ld", &c->steps) != 1 || c->steps < 1) die("config: steps");
    expect(f, "h"); if (fscanf(f, "%lf", &c->h) != 1 || !(c->h > 0)) die("config: h");
    expect(f, "repeats"); if (fscanf(f, "%d", &c->repeats) != 1 || c->repeats < 1) die("config: repeats");
    c->n_reals = read_count(f, "reals", MAX_VARS);
    for (k = 0; k < c->n_reals; k++)
        if (fscanf(f, "%u %lf", &c->real_vr[k], &c->real_value[k]) != 2) die("config: reals[%d]", k);
    c->n_integers = read_count(f, "integers", MAX_VARS);
    for (k = 0; k < c->n_integers; k++)
        if (fscanf(f, "%u %d", &c->integer_vr[k], &c->integer_value[k]) != 2) die("config: integers[%d]", k);
    c->n_out = read_count(f, "outputs", MAX_VARS);
    if (c->n_out < 6) die("config: at least 6 outputs (theta, omega) are needed");
    for (k = 0; k < c->n_out; k++)
        if (fscanf(f, "%u", &c->out_vr[k]) != 1) die("config: outputs[%d]", k);
    c->n_in = read_count(f, "inputs", 3);
    if (c->n_in != 3) die("config: exactly 3 inputs (tau) are needed");
    for (k = 0; k < 3; k++)
        if (fscanf(f, "%u", &c->in_vr[k]) != 1) die("config: inputs[%d]", k);
    c->state_size = read_count(f, "state_size", MAX_VARS);
    c->n_gains = read_count(f, "gains", MAX_VARS);
    for (k = 0; k < c->n_gains; k++)
        if (fscanf(f, "%lf", &c->gains[k]) != 1) die("config: gains[%d]", k);
    if (read_count(f, "nominal", 13) != 13) die("config: 13 nominal parameters are needed");
    for (k = 0; k < 13; k++)
        if (fscanf(f, "%lf", &c->nominal[k]) != 1) die("config: nominal[%d]", k);
    expect(f, "dt"); if (fscanf(f, "%lf", &c->dt) != 1) die("config: dt");
    expect(f, "reference"); if (fscanf(f, "%4095s", c->reference) != 1) die("config: reference");
    expect(f, "record"); if (fscanf(f, "%4095s", c->record) != 1) die("config: record");
    fclose(f);
}

static void* symbol(void* lib, const char* name, int required)
{
    void* s = dlsym(lib, name);
    if (!s && required) die("symbol %s not found: %s", name, dlerror());
    return s;
}

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    va_list ap;
    (void)env;
    va_start(ap, message);
    fprintf(stderr, "cosim_loop: [%s] %s: ", category, name);
    vfprintf(stderr, message, ap);
    fputc('\n', stderr);
    va_end(ap);
    (void)status;
}

/* Rows n = 0..steps of (theta_d, dtheta_d, ddtheta_d). */
static double* read_reference(const char* path, long steps)
{
    long count;
    double* ref = read_doubles(path, &count);
    if (!ref) die("cannot read reference %s", path);
    held.blocks[8] = ref;
    if (count < 9 * (steps + 1)) die("reference %s is too short", path);
    return ref;
}

#define CHECK(call, what) do { if ((call) > fmi2Warning) die("%s failed at step %ld", what, n); } while (0)

/* The work of cosim_loop_run; failures longjmp out through die(). */
static void run_loop(const char* config, double* step_us, int max_repeats, int* repeats, long long* evaluations)
{
    static Config cfg;
    static fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2InstantiateTYPE* instantiate;
    fmi2SetupExperimentTYPE* setup;
    fmi2EnterInitializationModeTYPE* enter_init;
    fmi2ExitInitializationModeTYPE* exit_init;
    fmi2SetRealTYPE* set_real;
    fmi2GetRealTYPE* get_real;
    fmi2SetIntegerTYPE* set_integer;
    fmi2DoStepTYPE* do_step;
    fmi2TerminateTYPE* terminate;
    law_fn law;
    law_work_fn law_work;
    law_checkout_fn checkout;
    law_release_fn release;
    counter_fn rhs_count;
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    const double** arg;
    double **res, *w, *ref, *rec, *y, tau[3], S[3], *state, *state_next;
    casadi_int* iw;
    long n = 0;
    int r, mem = 0, row;
    FILE* out;

    read_config(config, &cfg);
    if (cfg.repeats > max_repeats) die("config asks for %d repeats, room for %d", cfg.repeats, max_repeats);

    held.fmu = dlopen(cfg.fmu_library, RTLD_NOW | RTLD_LOCAL);
    if (!held.fmu) die("cannot load FMU binary: %s", dlerror());
    held.law_lib = dlopen(cfg.law_library, RTLD_NOW | RTLD_LOCAL);
    if (!held.law_lib) die("cannot load law library: %s", dlerror());
    instantiate = (fmi2InstantiateTYPE*)symbol(held.fmu, "fmi2Instantiate", 1);
    setup = (fmi2SetupExperimentTYPE*)symbol(held.fmu, "fmi2SetupExperiment", 1);
    enter_init = (fmi2EnterInitializationModeTYPE*)symbol(held.fmu, "fmi2EnterInitializationMode", 1);
    exit_init = (fmi2ExitInitializationModeTYPE*)symbol(held.fmu, "fmi2ExitInitializationMode", 1);
    set_real = (fmi2SetRealTYPE*)symbol(held.fmu, "fmi2SetReal", 1);
    get_real = (fmi2GetRealTYPE*)symbol(held.fmu, "fmi2GetReal", 1);
    set_integer = (fmi2SetIntegerTYPE*)symbol(held.fmu, "fmi2SetInteger", 1);
    do_step = (fmi2DoStepTYPE*)symbol(held.fmu, "fmi2DoStep", 1);
    terminate = (fmi2TerminateTYPE*)symbol(held.fmu, "fmi2Terminate", 1);
    held.free_instance = (fmi2FreeInstanceTYPE*)symbol(held.fmu, "fmi2FreeInstance", 1);
    /* Present only in the instrumented FMU build of bench_fmu_rhs.py. */
    rhs_count = (counter_fn)symbol(held.fmu, "bench_rhs_evaluations", 0);

    law = (law_fn)symbol(held.law_lib, cfg.law_symbol, 1);
    {
        char name[300];
        snprintf(name, sizeof name, "%s_work", cfg.law_symbol);
        law_work = (law_work_fn)symbol(held.law_lib, name, 1);
        snprintf(name, sizeof name, "%s_checkout", cfg.law_symbol);
        checkout = (law_checkout_fn)symbol(held.law_lib, name, 0);
        snprintf(name, sizeof name, "%s_release", cfg.law_symbol);
        release = (law_release_fn)symbol(held.law_lib, name, 0);
    }
    law_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    arg = held_alloc(0, sz_arg > 9 ? sz_arg : 9, sizeof *arg);
    res = held_alloc(1, sz_res > 3 ? sz_res : 3, sizeof *res);
    iw = held_alloc(2, sz_iw + 1, sizeof *iw);
    w = held_alloc(3, sz_w + 1, sizeof *w);
    state = held_alloc(4, cfg.state_size + 1, sizeof *state);
    state_next = held_alloc(5, cfg.state_size + 1, sizeof *state_next);
    y = held_alloc(6, cfg.n_out, sizeof *y);
    row = cfg.n_out + 6;
    rec = held_alloc(7, (size_t)row * (cfg.steps + 1), sizeof *rec);
    ref = read_reference(cfg.reference, cfg.steps);
    if (checkout) mem = checkout();

    for (r = 0; r < cfg.repeats; r++) {
        double start, stop;
        int k;
        fmi2Component c = instantiate("cosim_loop", fmi2CoSimulation, cfg.guid, cfg.resource_uri, &callbacks,
                                      fmi2False, fmi2False);
        if (!c) die("fmi2Instantiate failed");
        held.component = c;
        n = 0;
        CHECK(setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), "fmi2SetupExperiment");
        for (k = 0; k < cfg.n_reals; k++) CHECK(set_real(c, &cfg.real_vr[k], 1, &cfg.real_value[k]), "fmi2SetReal");
        for (k = 0; k < cfg.n_integers; k++)
            CHECK(set_integer(c, &cfg.integer_vr[k], 1, &cfg.integer_value[k]), "fmi2SetInteger");
        CHECK(enter_init(c), "fmi2EnterInitializationMode");
        CHECK(exit_init(c), "fmi2ExitInitializationMode");
        memset(state, 0, sizeof(double) * (cfg.state_size + 1));
        /* The law reads theta and omega straight from the output buffer: nothing to copy. */
        arg[0] = y; arg[1] = y + 3; arg[5] = state; arg[6] = cfg.gains; arg[7] = cfg.nominal; arg[8] = &cfg.dt;
        res[0] = tau; res[1] = S; res[2] = state_next;
        if (rhs_count) *evaluations = -rhs_count();

        start = seconds();
        for (n = 0; n <= cfg.steps; n++) {
            double* out_row = rec + (size_t)row * n;
            CHECK(get_real(c, cfg.out_vr, cfg.n_out, y), "fmi2GetReal");
            arg[2] = ref + 9 * n; arg[3] = ref + 9 * n + 3; arg[4] = ref + 9 * n + 6;
            if (law(arg, res, iw, w, mem)) die("the law failed at step %ld", n);
            memcpy(state, state_next, sizeof(double) * cfg.state_size);
            CHECK(set_real(c, cfg.in_vr, 3, tau), "fmi2SetReal");
            memcpy(out_row, y, sizeof(double) * cfg.n_out);
            memcpy(out_row + cfg.n_out, tau, sizeof tau);
            memcpy(out_row + cfg.n_out + 3, S, sizeof S);
            if (n < cfg.steps) CHECK(do_step(c, n * cfg.h, cfg.h, fmi2True), "fmi2DoStep");
        }
        stop = seconds();

        if (rhs_count) *evaluations += rhs_count();
        terminate(c);
        held.free_instance(c);
        held.component = NULL;
        step_us[r] = 1e6 * (stop - start) / cfg.steps;
        *repeats = r + 1;
    }
    if (release) release(mem);

    out = fopen(cfg.record, "wb");
    if (!out) die("cannot write record %s", cfg.record);
    if (fwrite(rec, sizeof(double) * row, cfg.steps + 1, out) != (size_t)(cfg.steps + 1)) {
        fclose(out);
        die("cannot write record %s", cfg.record);
    }
    fclose(out);
}

/* Run the loop of CONFIG; see the header comment. */
int cosim_loop_run(const char* config, double* step_us, int max_repeats, int* repeats, long long* evaluations,
                   char* error, size_t error_size)
{
    release_held();
    *evaluations = -1;
    *repeats = 0;
    if (setjmp(bail)) {
        snprintf(error, error_size, "cosim_loop: %s", failure);
        release_held();
        return 2;
    }
    run_loop(config, step_us, max_repeats, repeats, evaluations);
    release_held();
    return 0;
}

#ifdef COSIM_LOOP_MAIN
int main(int argc, char** argv)
{
    double step_us[MAX_REPEATS];
    long long evaluations;
    char error[600];
    int r, rc, repeats;
    if (argc != 2) { fputs("usage: cosim_loop CONFIG\n", stderr); return 2; }
    rc = cosim_loop_run(argv[1], step_us, MAX_REPEATS, &repeats, &evaluations, error, sizeof error);
    if (rc) { fprintf(stderr, "%s\n", error); return rc; }
    printf("{\"step_us\": [");
    for (r = 0; r < repeats; r++) printf("%s%.6f", r ? ", " : "", step_us[r]);
    printf("], \"rhs_evaluations\": %lld}\n", evaluations);
    return 0;
}
#endif
