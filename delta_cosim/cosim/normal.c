/* Standard normal draws, bit for bit those of NumPy's Generator(PCG64(seed)).standard_normal, in
 * about a third of its time. NumPy reads every 64-bit word through a function pointer and fills
 * an array draw by draw; here the PCG64 step is inlined beside the ziggurat that consumes it.
 *
 * PCG64 (O'Neill's PCG XSL RR 128/64, NumPy's default multiplier): the 128-bit state advances as
 * state = state * MULTIPLIER + inc, then the word is the state's two halves xor-ed and rotated
 * right by its top 6 bits; NumPy steps first and outputs from the new state. A double in [0, 1)
 * is the word's top 53 bits times 2^-53.
 *
 * The ziggurat (Marsaglia & Tsang, 256 layers, 52-bit magnitudes, in NumPy's order of
 * operations): a word gives the layer idx (its low 8 bits), the sign (the next bit) and the
 * magnitude rabs (the next 52 bits); x = rabs * w[idx]. Inside the layer's rectangle
 * (rabs < k[idx]) x is the draw. Otherwise layer 0 is the tail beyond R, drawn by Marsaglia's
 * exponential method from two uniforms, and any other layer is a wedge, where x is kept when a
 * uniform point under the layer's top edge lies below the density, else a new word is drawn.
 * The tables k, w, f are NumPy's own, read once from the installed NumPy (normal_tables.py) and
 * passed with every call.
 *
 * The seed is turned into the generator's state as NumPy's default_rng(seed) does (pcg64_seed):
 * O'Neill's seed_seq as NumPy's SeedSequence implements it (its 4-word pool and constants), four
 * 64-bit words from that pool, and PCG64's own seeding from them (NumPy's own seeding costs ~8 us
 * warm, but ~0.1 ms in a sweep task, where stepping has left the caches cold).
 *
 * The scripted source (script_*) is a NumPy bit generator (NumPy's public bitgen_t) that serves
 * given words and uniforms and counts what was asked of it: normal_tables.py reads NumPy's tables
 * through it, and the tests feed the same chosen words to NumPy and to this file.
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

typedef unsigned __int128 u128;

/* NumPy's bit generator interface (numpy/random/bitgen.h): what Generator calls through. */
typedef struct {
    void *state;
    uint64_t (*next_uint64)(void *state);
    uint32_t (*next_uint32)(void *state);
    double (*next_double)(void *state);
    uint64_t (*next_raw)(void *state);
} bitgen_t;

typedef struct {
    u128 state, inc;
} pcg64_t;

static inline uint64_t pcg64_next(pcg64_t *g) {
    const u128 multiplier = ((u128)2549297995355413924ULL << 64) | 4865540595714422341ULL;
    g->state = g->state * multiplier + g->inc;
    uint64_t word = (uint64_t)(g->state >> 64) ^ (uint64_t)g->state;
    unsigned rot = (unsigned)(g->state >> 122);
    return (word >> rot) | (word << ((-rot) & 63u));
}

/* SeedSequence's hash of one word (its multiplier advances at every use)... */
static uint32_t hashmix(uint32_t value, uint32_t *hash_const) {
    value ^= *hash_const;
    *hash_const *= 0x931e8875u;
    value *= *hash_const;
    return value ^ (value >> 16);
}

/* ...and its mix of two words. */
static uint32_t mix(uint32_t x, uint32_t y) {
    uint32_t result = 0xca01f9ddu * x - 0x4973f715u * y;
    return result ^ (result >> 16);
}

#define POOL 4

static uint32_t entropy_word(const unsigned char *bytes, long i) {
    const unsigned char *b = bytes + 4 * i;
    return (uint32_t)b[0] | (uint32_t)b[1] << 8 | (uint32_t)b[2] << 16 | (uint32_t)b[3] << 24;
}

/* The generator of default_rng(seed), from the seed's n_bytes little-endian bytes (a multiple of 4:
 * its 32-bit words, low first). */
static pcg64_t pcg64_seeded(const unsigned char *entropy, long n_bytes) {
    long n = n_bytes / 4;
    uint32_t pool[POOL], hash_const = 0x43b0d7e5u;
    for (long i = 0; i < POOL; i++)
        pool[i] = hashmix(i < n ? entropy_word(entropy, i) : 0, &hash_const);
    for (int src = 0; src < POOL; src++)  /* late words affect early ones */
        for (int dst = 0; dst < POOL; dst++)
            if (src != dst)
                pool[dst] = mix(pool[dst], hashmix(pool[src], &hash_const));
    for (long src = POOL; src < n; src++) {
        uint32_t word = entropy_word(entropy, src);
        for (int dst = 0; dst < POOL; dst++)
            pool[dst] = mix(pool[dst], hashmix(word, &hash_const));
    }
    /* generate_state(4, uint64): eight 32-bit words from the pool in turn, paired low word first. */
    uint32_t hash = 0x8b51f9ddu;
    uint64_t seed[4] = {0, 0, 0, 0};
    for (int i = 0; i < 8; i++) {
        uint32_t value = pool[i % POOL] ^ hash;
        hash *= 0x58f38dedu;
        value *= hash;
        seed[i / 2] |= (uint64_t)(value ^ (value >> 16)) << (32 * (i % 2));
    }
    /* PCG64's seeding: increment from the sequence, then step, add the initial state, step. */
    pcg64_t g = {0, ((((u128)seed[2] << 64) | seed[3]) << 1) | 1u};
    pcg64_next(&g);
    g.state += ((u128)seed[0] << 64) | seed[1];
    pcg64_next(&g);
    return g;
}

/* The state and increment of pcg64_seeded as 64-bit halves (state high, low, inc high, low), to
 * check them against NumPy's. */
void pcg64_seed(const unsigned char *entropy, long n_bytes, uint64_t *out) {
    pcg64_t g = pcg64_seeded(entropy, n_bytes);
    out[0] = (uint64_t)(g.state >> 64);
    out[1] = (uint64_t)g.state;
    out[2] = (uint64_t)(g.inc >> 64);
    out[3] = (uint64_t)g.inc;
}

static inline double to_unit(uint64_t word) { return (double)(word >> 11) * (1.0 / 9007199254740992.0); }

/* One source of words and uniforms: the inlined PCG64, or (script != NULL) a NumPy bit generator.
 * Every caller passes a constant for script, so the compiler keeps only one branch. */
typedef struct {
    pcg64_t *pcg;
    const bitgen_t *script;
} source_t;

static inline uint64_t next_word(source_t s) {
    return s.script ? s.script->next_uint64(s.script->state) : pcg64_next(s.pcg);
}

static inline double next_unit(source_t s) {
    return s.script ? s.script->next_double(s.script->state) : to_unit(pcg64_next(s.pcg));
}

static inline double flip_sign(double x, uint64_t negative) {
    uint64_t bits;
    memcpy(&bits, &x, sizeof bits);
    bits ^= negative << 63;
    memcpy(&x, &bits, sizeof x);
    return x;
}

typedef struct {
    const uint64_t *k;
    const double *w, *f;
} ziggurat_t;

/* One draw; slow[0] and slow[1] count the words that reached the tail and a wedge. Inlined into
 * each caller (not left to the compiler's judgement): only then do the generator's state and the
 * tables stay in registers, which is most of the gain over NumPy. */
static inline __attribute__((always_inline)) double normal_draw(source_t s, ziggurat_t z, long *slow) {
    for (;;) {
        uint64_t r = next_word(s);
        int idx = (int)(r & 0xff);
        r >>= 8;
        uint64_t rabs = (r >> 1) & 0x000fffffffffffffULL;
        /* The sign bit flipped without a branch (the same bits as NumPy's -x): a branch on a
         * random bit is mispredicted every other draw, which would cost more than all the rest. */
        double x = flip_sign((double)rabs * z.w[idx], r & 1);
        if (rabs < z.k[idx])
            return x;  /* inside the layer's rectangle: ~99 % of draws */
        if (idx == 0) {
            /* The tail starts at R, the outermost layer's edge: w[255] = R / 2^52 exactly, and
             * 1 / R rounds to NumPy's constant. */
            const double edge = z.w[255] * 4503599627370496.0, inv_edge = 1.0 / edge;
            slow[0]++;
            for (;;) {
                /* 1 - u, never log(0); the sign comes from a bit of rabs, as NumPy takes it. */
                double xx = -inv_edge * log1p(-next_unit(s));
                double yy = -log1p(-next_unit(s));
                if (yy + yy > xx * xx)
                    return ((rabs >> 8) & 0x1) ? -(edge + xx) : edge + xx;
            }
        }
        slow[1]++;
        if ((z.f[idx - 1] - z.f[idx]) * next_unit(s) + z.f[idx] < exp(-0.5 * x * x))
            return x;
    }
}

static inline ziggurat_t tables(const uint64_t *k, const double *w, const double *f) {
    ziggurat_t z = {k, w, f};
    return z;
}

/* n draws of default_rng(seed) (the seed's bytes as in pcg64_seeded) into out; slow as normal_draw. */
void normal_fill(const unsigned char *entropy, long n_bytes, long n, double *out, const uint64_t *k, const double *w,
                 const double *f, long *slow) {
    pcg64_t g = pcg64_seeded(entropy, n_bytes);
    source_t s = {&g, 0};
    ziggurat_t z = tables(k, w, f);
    for (long i = 0; i < n; i++)
        out[i] = normal_draw(s, z, slow);
}

/* n words of the same stream (NumPy's random_raw), to check the generator on its own. */
void normal_raw(const unsigned char *entropy, long n_bytes, long n, uint64_t *out) {
    pcg64_t g = pcg64_seeded(entropy, n_bytes);
    for (long i = 0; i < n; i++)
        out[i] = pcg64_next(&g);
}

/* n draws from a NumPy bit generator (a scripted one, or NumPy's own). */
void normal_fill_bitgen(const bitgen_t *bitgen, long n, double *out, const uint64_t *k, const double *w,
                        const double *f, long *slow) {
    source_t s = {0, bitgen};
    ziggurat_t z = tables(k, w, f);
    for (long i = 0; i < n; i++)
        out[i] = normal_draw(s, z, slow);
}

/* One word from a NumPy bit generator: checks that bitgen_t mirrors NumPy's struct. */
uint64_t bitgen_next_uint64(const bitgen_t *bitgen) { return bitgen->next_uint64(bitgen->state); }

/* The scripted bit generator: words[i] for the i-th word asked (0 past the end), units[j] for
 * the j-th uniform (unit_default past the end); used[0], used[1] count the words and uniforms asked. */
typedef struct {
    bitgen_t bitgen;
    const uint64_t *words;
    const double *units;
    long n_words, n_units, used[2];
    double unit_default;
} script_t;

static uint64_t script_word(void *state) {
    script_t *s = state;
    long i = s->used[0]++;
    return i < s->n_words ? s->words[i] : 0;
}

static uint32_t script_word32(void *state) { return (uint32_t)(script_word(state) >> 32); }

static double script_unit(void *state) {
    script_t *s = state;
    long i = s->used[1]++;
    return i < s->n_units ? s->units[i] : s->unit_default;
}

long script_size(void) { return (long)sizeof(script_t); }

/* Start (or restart) the script in the caller's buffer; returns its bitgen_t for a PyCapsule. */
bitgen_t *script_start(script_t *s, const uint64_t *words, long n_words, const double *units, long n_units,
                       double unit_default) {
    s->bitgen.state = s;
    s->bitgen.next_uint64 = script_word;
    s->bitgen.next_uint32 = script_word32;
    s->bitgen.next_double = script_unit;
    s->bitgen.next_raw = script_word;
    s->words = words;
    s->units = units;
    s->n_words = n_words;
    s->n_units = n_units;
    s->used[0] = s->used[1] = 0;
    s->unit_default = unit_default;
    return &s->bitgen;
}

/* How many words (used[0]) and uniforms (used[1]) the script has served since its start. */
void script_used(const script_t *s, long *used) {
    used[0] = s->used[0];
    used[1] = s->used[1];
}
