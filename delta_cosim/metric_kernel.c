/* The metrics of PHYSICS.md §7 over a record's windows, compiled (delta_cosim/metric_kernel.py): every
 * sum, extreme and count that the NumPy reference (delta_cosim/metrics.py, _Columns) reduces, in one
 * call per record, with the same arithmetic, so both give bit-identical numbers.
 *
 * Bit-identity rests on three rules.
 * 1. A sum is NumPy's: add.reduce of float64 starts from 0 and adds the pairwise sum of
 *    numpy/_core/src/umath/loops_utils.h.src (pairwise_sum below: the same blocks, accumulators and
 *    order, so the same roundings); a mean is that sum divided by the count.
 * 2. A summand is formed with the operations of NumPy's elementwise expression, in its order:
 *    e*e, (p_d - p)^2, (tau*tau)*dt, |tau[i+1] - tau[i]| and that over dt, with dt = t[i+1] - t[i];
 *    the build passes -ffp-contract=off so that no fused multiply-add skips a rounding.
 * 3. Extremes and counts are exact in any order.
 *
 * The record, cold in the caches after stepping, is read from memory once: one pass, segment by
 * segment (the samples cut at the windows' bounds), forms what all windows share (tau^2 dt and
 * |dtau|/dt, the summands that need dt = t[i+1] - t[i] and a division, and p_d - p, contiguous) and
 * each segment's extremes and sign counts, which a window combines. The tree of a pairwise sum
 * depends only on where the range starts and how long it is, so then every series of a window with
 * the same range is summed in one traversal of that tree, each of its blocks of at most 128 samples
 * staying in L1 while the series' accumulators run over it: a window is two traversals, of its m
 * samples (e^2, (p_d - p)^2, tau^2, tau) and of its m - 1 held intervals (tau^2 dt, |dtau|,
 * |dtau|/dt). The spectrum is pocketfft's (numpy.fft), between its input, formed in metric_windows as
 * NumPy forms it, and spectral_fraction (the power sums of its output).
 */
#include <math.h>

#define JOINTS 3

/* A window's row: the flat columns of metric_table.METRICS in order (per-joint metrics three wide).
 * metric_kernel.py checks this list against METRICS when it loads the library. */
#define SLOTS(X)                                                                                       \
    X(JOINT_RMSE, "joint.rmse", 3) X(JOINT_RMSE_TOTAL, "joint.rmse_total", 1)                          \
    X(JOINT_MAX, "joint.max_abs_error", 3) X(JOINT_MAX_TOTAL, "joint.max_abs_error_total", 1)          \
    X(CART_RMSE, "cartesian.rmse", 3) X(CART_RMSE_TOTAL, "cartesian.rmse_total", 1)                    \
    X(CART_MAX, "cartesian.max_abs_error", 3) X(CART_MAX_TOTAL, "cartesian.max_abs_error_total", 1)    \
    X(TAU_MAX, "torque.max_abs", 3) X(TAU_MAX_TOTAL, "torque.max_abs_total", 1)                        \
    X(TAU_RMS, "torque.rms", 3) X(EFFORT, "torque.effort", 3) X(EFFORT_TOTAL, "torque.effort_total", 1) \
    X(TV, "chattering.total_variation", 3) X(TV_TOTAL, "chattering.total_variation_total", 1)          \
    X(RATE, "chattering.mean_abs_rate", 3) X(HF, "chattering.hf_power_fraction", 3)                    \
    X(FLIPS, "chattering.surface_sign_change_rate", 3)
#define AS_OFFSET(name, text, width) name, name##_LAST = name + (width) - 1,
#define AS_TEXT(name, text, width) text,
#define AS_START(name, text, width) name,
#define AS_WIDTH(name, text, width) width,
enum { SLOTS(AS_OFFSET) N_SLOTS };
static const char *const slot_names[] = {SLOTS(AS_TEXT)};
static const long slot_starts[] = {SLOTS(AS_START)};
static const long slot_widths[] = {SLOTS(AS_WIDTH)};

/* Slot i's name ("joint.rmse"), first column and width; NULL past the last. */
const char *metric_slot(long i, long *start, long *width)
{
    if (i < 0 || i >= (long)(sizeof slot_names / sizeof *slot_names))
        return 0;
    *start = slot_starts[i];
    *width = slot_widths[i];
    return slot_names[i];
}

/* Columns of a window's row. */
long metric_row_size(void) { return N_SLOTS; }

/* NumPy's pairwise summation of a[0..n-1] (loops_utils.h.src, DOUBLE_pairwise_sum, unit stride). */
static double pairwise_sum(const double *a, long n)
{
    if (n < 8) {
        double res = 0.;
        for (long i = 0; i < n; i++)
            res += a[i];
        return res;
    }
    if (n <= 128) {  /* PW_BLOCKSIZE: eight accumulators, combined as NumPy combines them */
        double r[8], res;
        long i;
        for (int k = 0; k < 8; k++)
            r[k] = a[k];
        for (i = 8; i < n - (n % 8); i += 8)
            for (int k = 0; k < 8; k++)
                r[k] += a[i + k];
        res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for (; i < n; i++)
            res += a[i];
        return res;
    }
    long n2 = n / 2;
    n2 -= n2 % 8;  /* halves, split at a multiple of the unroll */
    return pairwise_sum(a, n2) + pairwise_sum(a + n2, n - n2);
}

/* np.sum of a[0..n-1]: the reduction starts from its identity, 0. */
static double sum(const double *a, long n)
{
    double acc = 0.0;
    acc += pairwise_sum(a, n);
    return acc;
}

/* np.sum of the squares of three numbers (a total RMSE's radicand), as sum() of (x0², x1², x2²). */
static double sum_of_squares3(const double *x)
{
    double sq[JOINTS];
    for (int j = 0; j < JOINTS; j++)
        sq[j] = x[j] * x[j];
    return sum(sq, JOINTS);
}

static double max3(const double *x)
{
    double m = x[0];
    for (int j = 1; j < JOINTS; j++)
        m = x[j] > m ? x[j] : m;
    return m;
}

/* Sums over a traversal: up to four series of three joints each. */
#define SERIES 4
typedef double Sums[SERIES][JOINTS];

/* res[j] = NumPy's pairwise sum of F(i + k, j) over k = 0..n-1, n <= 128 (one of NumPy's blocks, as
 * pairwise_sum adds it): eight accumulators per joint, lane (u, j) summing samples u, u + 8, ... */
#define BLOCK(F, res)                                                                                  \
    if (n < 8) {                                                                                       \
        for (int j = 0; j < JOINTS; j++) {                                                             \
            double acc = 0.;                                                                           \
            for (long k = 0; k < n; k++)                                                               \
                acc += F(i + k, j);                                                                    \
            (res)[j] = acc;                                                                            \
        }                                                                                              \
    } else {                                                                                           \
        double a[8][JOINTS];                                                                           \
        long k;                                                                                        \
        for (int u = 0; u < 8; u++)                                                                    \
            for (int j = 0; j < JOINTS; j++)                                                           \
                a[u][j] = F(i + u, j);                                                                 \
        for (k = 8; k < n - (n % 8); k += 8)                                                           \
            for (int u = 0; u < 8; u++)                                                                \
                for (int j = 0; j < JOINTS; j++)                                                       \
                    a[u][j] += F(i + k + u, j);                                                        \
        for (int j = 0; j < JOINTS; j++) {                                                             \
            double acc = ((a[0][j] + a[1][j]) + (a[2][j] + a[3][j])) + ((a[4][j] + a[5][j]) + (a[6][j] + a[7][j])); \
            for (long kk = k; kk < n; kk++)                                                            \
                acc += F(i + kk, j);                                                                   \
            (res)[j] = acc;                                                                            \
        }                                                                                              \
    }

/* A traversal's leaf: the sums of samples i..i+n-1 (n <= 128) into sums. */
typedef void Leaf(const void *data, long i, long n, Sums sums);

/* NumPy's pairwise tree over i..i+n-1 (pairwise_sum's halves, split at a multiple of the unroll),
 * the leaf's first `series` series at once. */
static void traverse(Leaf *leaf, int series, const void *data, long i, long n, Sums sums)
{
    if (n <= 128) {
        leaf(data, i, n, sums);
        return;
    }
    long n2 = n / 2;
    n2 -= n2 % 8;
    Sums left, right;
    traverse(leaf, series, data, i, n2, left);
    traverse(leaf, series, data, i + n2, n - n2, right);
    for (int s = 0; s < series; s++)
        for (int j = 0; j < JOINTS; j++)
            sums[s][j] = left[s][j] + right[s][j];
}

/* np.sum of a traversal's series s (from 0, as sum()), divided by divisor when divisor > 0 (np.mean
 * divides the sum by the count). */
static void finish(const Sums sums, int s, double divisor, double *res)
{
    for (int j = 0; j < JOINTS; j++) {
        double acc = 0.0;
        acc += sums[s][j];
        res[j] = divisor > 0 ? acc / divisor : acc;
    }
}

/* What the windows read: t has n samples (s); e, tau and S are (n, 3) row-major (S NULL without a
 * surface); held, rate and ep, row-major with 3 columns and extent rows (the last sample a window
 * reaches, plus one), are made once for all windows (prepare): tau^2 dt and |dtau|/dt of each held
 * interval (i, i + 1), the summands that need dt and a division, and p_d - p (ep NULL without
 * positions). */
typedef struct {
    const double *t, *e, *tau, *S;
    double *held, *rate, *ep;
} Record;

#define E(i, j) e[JOINTS * (i) + (j)]
#define TAU(i, j) tau[JOINTS * (i) + (j)]
#define EP(i, j) ep[JOINTS * (i) + (j)]
#define HELD(i, j) held[JOINTS * (i) + (j)]
#define RATE(i, j) rate[JOINTS * (i) + (j)]
#define SQUARE_E(i, j) (E(i, j) * E(i, j))
#define SQUARE_EP(i, j) (EP(i, j) * EP(i, j))
#define SQUARE_TAU(i, j) (TAU(i, j) * TAU(i, j))
#define STEP(i, j) fabs(TAU((i) + 1, j) - TAU(i, j))

/* The series of a window's samples: e^2, (p_d - p)^2, tau^2 and tau. */
enum { A_E2, A_EP2, A_TAU2, A_TAU, A_SERIES };

static void samples_leaf(const void *data, long i, long n, Sums sums)
{
    const Record *r = data;
    const double *e = r->e, *tau = r->tau, *ep = r->ep;
    BLOCK(SQUARE_E, sums[A_E2])
    BLOCK(SQUARE_TAU, sums[A_TAU2])
    BLOCK(TAU, sums[A_TAU])
    if (ep) {
        BLOCK(SQUARE_EP, sums[A_EP2])
    } else
        for (int j = 0; j < JOINTS; j++)
            sums[A_EP2][j] = 0.0;
}

/* The series of a window's held intervals (i, i + 1): tau^2 dt, |dtau| and |dtau|/dt. */
enum { B_HELD, B_STEP, B_RATE, B_SERIES };

static void intervals_leaf(const void *data, long i, long n, Sums sums)
{
    const Record *r = data;
    const double *tau = r->tau, *held = r->held, *rate = r->rate;
    BLOCK(HELD, sums[B_HELD])
    BLOCK(STEP, sums[B_STEP])
    BLOCK(RATE, sums[B_RATE])
}

/* What each segment of the samples finds (exact in any order): max |e|, |p_d - p|, |tau|, and S's
 * neighbour pairs (i, i + 1) of opposite sign and its zeros and NaNs. */
enum { SEG_E, SEG_EP = SEG_E + JOINTS, SEG_TAU = SEG_EP + JOINTS, SEG_FLIPS = SEG_TAU + JOINTS,
       SEG_SPECIAL = SEG_FLIPS + JOINTS, SEG_SIZE = SEG_SPECIAL + JOINTS };
#define LARGER(m, v) m = (v) > (m) ? (v) : (m)

/* Values per segment: metric_windows' seg holds 3 n_windows segments of them. */
long metric_segment_size(void) { return SEG_SIZE; }

/* The record's positions: p and p_d with rows p_stride and p_d_stride values apart. */
typedef struct {
    const double *p, *p_d;
    long p_stride, p_d_stride;
} Positions;

/* What a segment finds, in eight lanes per value of seg (lane l of a block of eight samples from sample
 * i: sample i + l / 3, joint l % 3, the value 3 i + l of an (n, 3) array), so that the operations of
 * its samples overlap. */
typedef double Lanes[SEG_SIZE / JOINTS][8 * JOINTS];

/* Samples i..i+k-1 (k <= 8) of a segment: their extremes and counts into lanes, held and rate of the
 * intervals (i, i + 1) that the segment's pairs (i < pairs) start, and ep from the positions. */
static inline __attribute__((always_inline)) void prepare_block(const Record *r, const Positions *pos, long i,
                                                                long k, long pairs, Lanes lanes)
{
    const double *t = r->t, *e = r->e, *tau = r->tau, *S = r->S;
    const long values = JOINTS * k, q0 = JOINTS * i, intervals = pairs - i < k ? (pairs > i ? pairs - i : 0) : k;
    for (long l = 0; l < values; l++) {
        LARGER(lanes[SEG_E / JOINTS][l], fabs(e[q0 + l]));
        LARGER(lanes[SEG_TAU / JOINTS][l], fabs(tau[q0 + l]));
    }
    for (long u = 0; u < intervals; u++) {
        double dt = t[i + u + 1] - t[i + u];
        for (int j = 0; j < JOINTS; j++) {
            long q = q0 + JOINTS * u + j;
            r->held[q] = (tau[q] * tau[q]) * dt;
            r->rate[q] = fabs(tau[q + JOINTS] - tau[q]) / dt;
        }
    }
    if (r->ep)
        for (long u = 0; u < k; u++)
            for (int j = 0; j < JOINTS; j++) {
                double d = pos->p_d[pos->p_d_stride * (i + u) + j] - pos->p[pos->p_stride * (i + u) + j];
                r->ep[q0 + JOINTS * u + j] = d;
                LARGER(lanes[SEG_EP / JOINTS][JOINTS * u + j], fabs(d));
            }
    if (S) {
        /* a pair contributes 0.5 - 0.5 sign(a) sign(b) (exactly 0 or 1); a zero or NaN !(|a| > 0) */
        for (long l = 0; l < JOINTS * intervals; l++)
            lanes[SEG_FLIPS / JOINTS][l] += 0.5 - 0.5 * (copysign(1.0, S[q0 + l]) * copysign(1.0, S[q0 + l + JOINTS]));
        for (long l = 0; l < values; l++)
            lanes[SEG_SPECIAL / JOINTS][l] += fabs(S[q0 + l]) > 0 ? 0.0 : 1.0;
    }
}

/* Once for all windows, segment by segment (the samples cut at every window's i0, i1 and i1 + 1:
 * bounds, sorted, their count returned): held, rate and ep for every window to sum, and each
 * segment's extremes and counts into seg (SEG_SIZE values each), for a window to combine those of
 * the segments it covers. One pass over the record, read cold after stepping. */
static long prepare(const Record *r, const Positions *pos, long n, long n_windows, const long *ranges, long *bounds,
                    double *seg)
{
    long count = 0;
    for (long w = 0; w < n_windows; w++) {
        long cut[3] = {ranges[2 * w], ranges[2 * w + 1], ranges[2 * w + 1] + 1};
        for (int c = 0; c < 3; c++) {  /* insert, keeping bounds sorted and unique */
            long k = count;
            while (k > 0 && bounds[k - 1] > cut[c])
                k--;
            if (k > 0 && bounds[k - 1] == cut[c])
                continue;
            for (long m = count; m > k; m--)
                bounds[m] = bounds[m - 1];
            bounds[k] = cut[c];
            count++;
        }
    }
    for (long s = 0; s + 1 < count; s++) {
        long b = bounds[s], c = bounds[s + 1];
        Lanes lanes = {{0}};
        const long pairs = c < n - 1 ? c : n - 1;
        long i = b;
        for (; i + 8 <= c && i + 8 <= pairs; i += 8)  /* whole blocks, their sizes known to the compiler */
            prepare_block(r, pos, i, 8, i + 8, lanes);
        for (; i < c; i += 8)
            prepare_block(r, pos, i, c - i < 8 ? c - i : 8, pairs, lanes);
        double *found = seg + s * SEG_SIZE;
        for (int v = 0; v < SEG_SIZE; v++) {  /* value v of seg: lanes v / 3, joint v % 3 */
            double combined = 0;
            for (int u = 0; u < 8; u++) {
                double lane = lanes[v / JOINTS][JOINTS * u + v % JOINTS];
                if (v < SEG_FLIPS)
                    LARGER(combined, lane);
                else
                    combined += lane;
            }
            found[v] = combined;
        }
    }
    return count;
}

/* Sign changes of column j of S within samples i0..i1, one sample after the other: exact zeros carry
 * no sign (np.sign, then its nonzero entries); a NaN is nonzero and differs from every sign, itself
 * included. */
static long sign_changes(const double *S, int j, long i0, long i1)
{
    long changes = 0;
    int previous = 0;  /* 0: no nonzero sample yet; 1, -1: a sign; 2: NaN */
    for (long i = i0; i <= i1; i++) {
        double x = S[JOINTS * i + j];
        if (x == 0)
            continue;
        int sign = x > 0 ? 1 : x < 0 ? -1 : 2;
        changes += previous != 0 && (sign != previous || sign == 2);
        previous = sign;
    }
    return changes;
}

/* What metric_windows found finite. */
enum { FINITE_SIGNALS = 1, FINITE_POSITIONS = 2 };
long metric_finite_flags(long which) { return which ? FINITE_POSITIONS : FINITE_SIGNALS; }

/* FINITE_SIGNALS when every value of e and tau is finite, plus FINITE_POSITIONS when every p_d - p
 * is (pos->p NULL: no positions), probed in one pass: their products with 0 sum to NaN exactly when
 * one is not. */
static int finite_flags(const Record *r, const Positions *pos, long n)
{
    double probe[JOINTS] = {0}, probe_ep[JOINTS] = {0};
    const double *e = r->e, *tau = r->tau;
    for (long i = 0; i < n; i++)
        for (int j = 0; j < JOINTS; j++) {
            probe[j] += E(i, j) * 0.0 + TAU(i, j) * 0.0;
            if (pos->p)
                probe_ep[j] += (pos->p_d[pos->p_d_stride * i + j] - pos->p[pos->p_stride * i + j]) * 0.0;
        }
    double all = (probe[0] + probe[1]) + probe[2], all_ep = (probe_ep[0] + probe_ep[1]) + probe_ep[2];
    return (all == all ? FINITE_SIGNALS : 0) | (pos->p && all_ep == all_ep ? FINITE_POSITIONS : 0);
}

long settling_last(long n, const double *e, double band);

/* The row of samples i0..i1 from its traversals' sums (a: samples, b: intervals) and its segments'
 * extremes and counts (covered). */
static void window_row(const Record *r, long i0, long i1, const Sums a, const Sums b, const double *covered,
                       double *row, double *mean)
{
    long m = i1 - i0 + 1;
    double rmse[JOINTS];
    for (long k = 0; k < N_SLOTS; k++)
        row[k] = NAN;
    finish(a, A_E2, (double)m, rmse);
    for (int j = 0; j < JOINTS; j++) {
        row[JOINT_RMSE + j] = sqrt(rmse[j]);
        row[JOINT_MAX + j] = covered[SEG_E + j];
    }
    if (r->ep) {
        finish(a, A_EP2, (double)m, rmse);
        for (int j = 0; j < JOINTS; j++) {
            row[CART_RMSE + j] = sqrt(rmse[j]);
            row[CART_MAX + j] = covered[SEG_EP + j];
        }
    }
    finish(a, A_TAU2, (double)m, rmse);
    for (int j = 0; j < JOINTS; j++) {
        row[TAU_MAX + j] = covered[SEG_TAU + j];
        row[TAU_RMS + j] = sqrt(rmse[j]);
    }
    finish(b, B_HELD, 0, row + EFFORT);
    finish(b, B_STEP, 0, row + TV);
    finish(b, B_RATE, (double)(m - 1), row + RATE);
    finish(a, A_TAU, (double)m, mean);
    if (r->S) {
        double duration = r->t[i1] - r->t[i0];
        for (int j = 0; j < JOINTS; j++) {
            long changes = covered[SEG_SPECIAL + j] > 0 ? sign_changes(r->S, j, i0, i1) : (long)covered[SEG_FLIPS + j];
            row[FLIPS + j] = duration > 0 ? (double)changes / duration : 0.0;
        }
    }
    /* the totals, from the per-joint values as NumPy has them */
    row[JOINT_RMSE_TOTAL] = sqrt(sum_of_squares3(row + JOINT_RMSE));
    row[JOINT_MAX_TOTAL] = max3(row + JOINT_MAX);
    if (r->ep) {
        row[CART_RMSE_TOTAL] = sqrt(sum_of_squares3(row + CART_RMSE));
        row[CART_MAX_TOTAL] = max3(row + CART_MAX);
    }
    row[TAU_MAX_TOTAL] = max3(row + TAU_MAX);
    row[EFFORT_TOTAL] = sum(row + EFFORT, JOINTS);
    row[TV_TOTAL] = sum(row + TV, JOINTS);
}

/* Row j of x (3 rows of n_fft values) = (tau[i0 + k, j] - mean[j]) * hann[k] for k < m, then zeros: one
 * window's torque with its mean removed and a Hann window applied, as NumPy forms it, zero-padded to
 * the FFT length (rfft of rows of that length transforms two at a time, a third faster than
 * rfft(x, n=n_fft), which pads and transforms row by row). */
static void spectral_input(const double *tau, long i0, long m, const double *mean, const double *hann, long n_fft,
                           double *x)
{
    tau += JOINTS * i0;
    for (long k = 0; k < m; k++)  /* one pass over the record's rows */
        for (int j = 0; j < JOINTS; j++)
            x[j * n_fft + k] = (tau[JOINTS * k + j] - mean[j]) * hann[k];
    for (int j = 0; j < JOINTS; j++)
        for (long k = m; k < n_fft; k++)
            x[j * n_fft + k] = 0.0;
}

/* Every metric but the spectral fraction of windows w = 0..n_windows-1, samples ranges[2w]..ranges[2w+1]
 * (inclusive, 0 <= i0 < i1 < n), into out + w stride (N_SLOTS values, NaN where not measured), and,
 * where hann[w] is not NULL, the input of its spectral fraction, zero-padded, into spectral[w] (3 rows
 * of n_fft[w] values; hann[w] holds its m = i1 - i0 + 1 values).
 *
 * t has n samples (s); e, tau and S are (n, 3) row-major: joint error (rad), torque (N m) and sliding
 * surface (NULL without one: its slots stay NaN); p and p_d, the measured and desired platform
 * positions (m, NULL without positions: the Cartesian slots stay NaN), have rows p_stride and
 * p_d_stride values apart (the plant's outputs are a strided view of the recorder's table). scratch
 * holds 9 N doubles, N the largest i1 + 1: the spectral inputs may lie in it, as they are formed once
 * the windows are summed (so that a sweep task's metrics work in one region of memory, warm in the
 * caches); bounds holds 3 n_windows longs, seg 3 n_windows SEG_SIZE doubles and means 3 n_windows. Returns
 * FINITE_SIGNALS when every value of e and tau is finite, plus FINITE_POSITIONS when every p_d - p is
 * (the caller may then measure all n samples at once): a window of all n samples whose sums of
 * squares are finite shows it; otherwise one more pass decides. Where settled is not NULL, it gets
 * settling_last(n, e, band), the last sample outside the settling band (rad).
 */
int metric_windows(long n, const double *t, const double *e, const double *p, long p_stride, const double *p_d,
                   long p_d_stride, const double *tau, const double *S, long n_windows, const long *ranges,
                   const double *const *hann, double *const *spectral, const long *n_fft, double *scratch,
                   long *bounds, double *seg, double *means, double *out, long stride, double band, long *settled)
{
    const Positions pos = {p && p_d ? p : 0, p_d, p_stride, p_d_stride};
    long extent = 0;
    for (long w = 0; w < n_windows; w++)
        extent = ranges[2 * w + 1] + 1 > extent ? ranges[2 * w + 1] + 1 : extent;
    const Record r = {t, e, tau, S, scratch, scratch + JOINTS * extent, pos.p ? scratch + 2 * JOINTS * extent : 0};
    long n_bounds = prepare(&r, &pos, n, n_windows, ranges, bounds, seg);
    if (settled)
        *settled = settling_last(n, e, band);
    int finite = -1;  /* not known yet */
    for (long w = 0; w < n_windows; w++) {
        long i0 = ranges[2 * w], i1 = ranges[2 * w + 1];
        Sums a, b;
        double covered[SEG_SIZE] = {0};  /* its segments combined: maxima (of values >= 0), counts */
        for (long s = 0; s + 1 < n_bounds; s++) {
            const double *values = seg + s * SEG_SIZE;
            if (bounds[s] < i0 || bounds[s + 1] > i1 + 1)
                continue;
            for (int k = SEG_E; k < SEG_FLIPS; k++)
                LARGER(covered[k], values[k]);
            for (int j = 0; j < JOINTS; j++) {
                covered[SEG_SPECIAL + j] += values[SEG_SPECIAL + j];
                if (bounds[s + 1] <= i1)  /* the pairs (i, i + 1) with i < i1 */
                    covered[SEG_FLIPS + j] += values[SEG_FLIPS + j];
            }
        }
        traverse(samples_leaf, A_SERIES, &r, i0, i1 - i0 + 1, a);
        traverse(intervals_leaf, B_SERIES, &r, i0, i1 - i0, b);
        window_row(&r, i0, i1, (const double (*)[JOINTS])a, (const double (*)[JOINTS])b, covered, out + w * stride,
                   means + JOINTS * w);
        if (i0 == 0 && i1 == n - 1 && finite < 0) {  /* a square is finite only where its value is */
            double probe = 0.0;
            for (int j = 0; j < JOINTS; j++)
                probe += a[A_E2][j] * 0.0 + a[A_TAU2][j] * 0.0 + (r.ep ? a[A_EP2][j] * 0.0 : 0.0);
            if (probe == probe)
                finite = FINITE_SIGNALS | (r.ep ? FINITE_POSITIONS : 0);
        }
    }
    if (finite < 0)
        finite = finite_flags(&r, &pos, n);
    for (long w = 0; w < n_windows; w++)  /* over the scratch: the windows are summed */
        if (hann[w])
            spectral_input(tau, ranges[2 * w], ranges[2 * w + 1] - ranges[2 * w] + 1, means + JOINTS * w, hann[w],
                           n_fft[w], spectral[w]);
    return finite;
}

/* Whether a[0..count-1], `stride` apart, holds an infinite or NaN value: their products with 0 sum to
 * NaN exactly then. In eight lanes, which the compiler vectorises where stride is 1. */
static int any_nonfinite(const double *a, long count, long stride)
{
    double probe[8] = {0};
    long k = 0;
    for (; k + 8 <= count; k += 8)
        for (int l = 0; l < 8; l++)
            probe[l] += a[stride * (k + l)] * 0.0;
    for (; k < count; k++)
        probe[0] += a[stride * k] * 0.0;
    double any = ((probe[0] + probe[1]) + (probe[2] + probe[3])) + ((probe[4] + probe[5]) + (probe[6] + probe[7]));
    return any != any;
}

/* Rows of a (n, width) array, rows `stride` values apart, that are all finite before the first that
 * is not: n if all are. Probed 32 rows at a time, column by column where the rows are not contiguous. */
long finite_rows(long n, long width, long stride, const double *a)
{
    const long block = 32;
    for (long i0 = 0; i0 < n; i0 += block) {
        long rows = i0 + block < n ? block : n - i0, bad = 0;
        if (stride == width)
            bad = any_nonfinite(a + stride * i0, rows * width, 1);
        else
            for (long k = 0; k < width; k++)
                bad |= any_nonfinite(a + stride * i0 + k, rows, stride);
        if (bad)
            for (long i = i0; i < i0 + rows; i++)
                for (long k = 0; k < width; k++)
                    if (!isfinite(a[stride * i + k]))
                        return i;
    }
    return n;
}

/* The last sample at which the total joint error sqrt(sum_j e_j^2) (rad) is outside band (a NaN is
 * outside), -1 if none: metric_windows.settling_time's norm, as np.sqrt(np.sum(np.square(e), axis=1)).
 * From the end backwards; the square root is taken only where the squared norm is within 1e-9 of
 * band^2 (relative), the only place where its rounding could decide. */
long settling_last(long n, const double *e, double band)
{
    const double square = band * band, below = square * (1 - 1e-9), above = square * (1 + 1e-9);
    const int filter = band > 1e-150 && band < 1e150;  /* band^2 a normal number, its rounding relative */
    for (long i = n - 1; i >= 0; i--) {
        double radicand = sum_of_squares3(e + JOINTS * i);
        int outside = filter && radicand > above ? 1 : filter && radicand < below ? 0 : !(sqrt(radicand) <= band);
        if (outside)
            return i;
    }
    return -1;
}

/* The power re^2 + im^2 of bin k of row j of the rfft output (re and im interleaved), and the running
 * sums of the high bins' power (from k0 on). */
typedef struct {
    const double *spec;
    long n_bins, k0;
    double *high;
} Spectrum;
#define POWER(k, j) (spec[2 * ((j) * n_bins + (k))] * spec[2 * ((j) * n_bins + (k))] +                   \
                     spec[2 * ((j) * n_bins + (k)) + 1] * spec[2 * ((j) * n_bins + (k)) + 1])

/* The pairwise sums of the three rows' powers, and into high their running sums from bin k0 on. */
static void power_leaf(const void *data, long i, long n, Sums sums)
{
    const Spectrum *s = data;
    const double *spec = s->spec;
    double *high = s->high;
    const long n_bins = s->n_bins;
    BLOCK(POWER, sums[0])
    for (long k = i > s->k0 ? i : s->k0; k < i + n; k++)  /* the three running sums advance together */
        for (int j = 0; j < JOINTS; j++)
            high[j] += POWER(k, j);
}

/* fraction[j] = power of bins k0.. over the power of all bins of row j of spec (the rfft output, 3 x
 * n_bins complex, re and im interleaved); 0 for a row without power. The reference sums all bins
 * pairwise (power.sum(axis=1)) but the high ones as running sums: power[:, high] is a boolean-indexed
 * copy, which NumPy lays out column-major. One traversal of the rows does both. */
void spectral_fraction(const double *spec, long n_bins, long k0, double *fraction)
{
    double high[JOINTS] = {0.0, 0.0, 0.0}, total[JOINTS];
    const Spectrum s = {spec, n_bins, k0, high};
    Sums sums;
    traverse(power_leaf, 1, &s, 0, n_bins, sums);
    finish((const double (*)[JOINTS])sums, 0, 0, total);
    for (int j = 0; j < JOINTS; j++)
        fraction[j] = total[j] > 0 ? high[j] / total[j] : 0.0;
}
