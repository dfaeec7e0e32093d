/* The metrics of PHYSICS.md §7 over a record's windows, compiled (delta_cosim/metric_kernel.py): every
 * sum, extreme and count that the NumPy reference (delta_cosim/metrics.py, _Columns) reduces, in one
 * call per record, with the same arithmetic, so both give bit-identical numbers.
 *
 * Bit-identity rests on three rules.
 * 1. A sum is NumPy's: add.reduce of float64 starts from 0 and adds the pairwise sum of
 *    numpy/_core/src/umath/loops_utils.h.src (pairwise_sum below: the same blocks, accumulators and
 *    order, so the same roundings); a mean is that sum divided by the count.
 * 2. A summand is formed with the operations of NumPy's elementwise expression, in its order:
 *    e*e, (tau*tau)*dt, |tau[i+1] - tau[i]| and that over dt, with dt = t[i+1] - t[i]; the build
 *    passes -ffp-contract=off so that no fused multiply-add skips a rounding.
 * 3. Extremes and counts are exact in any order.
 * The spectrum stays scipy's (pocketfft), between spectral_input (its input, as NumPy formed it)
 * and spectral_fraction (the power sums of its output).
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

/* The columns of a record, summed all three at once. A record is (n, 3) row-major, so its value q =
 * 3 * sample + joint; eight samples of the three joints are 24 contiguous values, and NumPy's eight
 * accumulators of each joint's column become one block of 24 lanes (lane l = 3 k + j is accumulator
 * k of joint j), which the compiler vectorises. Each column's additions keep NumPy's order. */
#define LANES (8 * JOINTS)

/* What is summed: the summand of value q of a series. */
typedef enum { VALUE, SQUARE, STEP } Summand;
#define SUMMAND_VALUE(q) (x[q])
#define SUMMAND_SQUARE(q) (x[q] * x[q])
#define SUMMAND_STEP(q) fabs(x[(q) + JOINTS] - x[q])  /* |np.diff(tau)| */

typedef struct {
    Summand summand;
    const double *x;
} Series;

/* res[j] = pairwise_sum of joint j's summands over samples i..i+n-1, n <= 128 (one of NumPy's blocks). */
#define BLOCK(SUMMAND)                                                                                 \
    if (n < 8) {                                                                                       \
        for (int j = 0; j < JOINTS; j++) {                                                             \
            double r = 0.;                                                                             \
            for (long k = 0; k < n; k++)                                                               \
                r += SUMMAND(JOINTS * (i + k) + j);                                                    \
            res[j] = r;                                                                                \
        }                                                                                              \
    } else {                                                                                           \
        double r[LANES];                                                                               \
        long k;                                                                                        \
        for (int l = 0; l < LANES; l++)                                                                \
            r[l] = SUMMAND(JOINTS * i + l);                                                            \
        for (k = 8; k < n - (n % 8); k += 8)                                                           \
            for (int l = 0; l < LANES; l++)                                                            \
                r[l] += SUMMAND(JOINTS * (i + k) + l);                                                 \
        for (int j = 0; j < JOINTS; j++) {                                                             \
            const double *a = r + j;  /* joint j's accumulators a[0], a[3], ..., a[21] */              \
            double sum_j = ((a[0] + a[3]) + (a[6] + a[9])) + ((a[12] + a[15]) + (a[18] + a[21]));      \
            for (long kk = k; kk < n; kk++)                                                            \
                sum_j += SUMMAND(JOINTS * (i + kk) + j);                                               \
            res[j] = sum_j;                                                                            \
        }                                                                                              \
    }

static void block_sums(const Series *series, long i, long n, double *res)
{
    const double *x = series->x;
    switch (series->summand) {
    case VALUE: BLOCK(SUMMAND_VALUE) break;
    case SQUARE: BLOCK(SUMMAND_SQUARE) break;
    case STEP: BLOCK(SUMMAND_STEP) break;
    }
}

/* pairwise_sum of each joint's summands over samples i..i+n-1, the three columns at once. */
static void pairwise_columns(const Series *series, long i, long n, double *res)
{
    if (n <= 128) {
        block_sums(series, i, n, res);
        return;
    }
    long n2 = n / 2;
    n2 -= n2 % 8;
    double left[JOINTS], right[JOINTS];
    pairwise_columns(series, i, n2, left);
    pairwise_columns(series, i + n2, n - n2, right);
    for (int j = 0; j < JOINTS; j++)
        res[j] = left[j] + right[j];
}

/* np.sum of each joint's summands over samples i..i+n-1 (from 0, as sum()), divided by divisor when
 * divisor > 0 (np.mean divides the sum by the count). */
static void column_sums(Series series, long i, long n, double divisor, double *res)
{
    double sums[JOINTS];
    pairwise_columns(&series, i, n, sums);
    for (int j = 0; j < JOINTS; j++) {
        double acc = 0.0;
        acc += sums[j];
        res[j] = divisor > 0 ? acc / divisor : acc;
    }
}

/* Per joint, the largest of v over samples i0..i1; exact in any order, so in 24 lanes from 0 (v >= 0). */
#define COLUMN_MAX(v)                                                                                  \
    double m[LANES] = {0};                                                                             \
    long i = i0;                                                                                       \
    for (; i + 8 <= i1 + 1; i += 8)                                                                    \
        for (int l = 0; l < LANES; l++) {                                                              \
            long q = JOINTS * i + l;                                                                   \
            m[l] = v > m[l] ? v : m[l];                                                                \
        }                                                                                              \
    for (; i <= i1; i++)                                                                               \
        for (int j = 0; j < JOINTS; j++) {                                                             \
            long q = JOINTS * i + j;                                                                   \
            m[j] = v > m[j] ? v : m[j];                                                                \
        }                                                                                              \
    for (int j = 0; j < JOINTS; j++) {                                                                 \
        double largest = m[j];                                                                         \
        for (int k = 1; k < 8; k++)                                                                    \
            largest = m[JOINTS * k + j] > largest ? m[JOINTS * k + j] : largest;                       \
        res[j] = largest;                                                                              \
    }

/* max |x| of each column over samples i0..i1 (the values are finite). */
static void column_max_abs(const double *x, long i0, long i1, double *res) { COLUMN_MAX(fabs(x[q])) }

/* Over the segment [b, c) of a record of n samples, per column of S: flips[j] = the neighbour pairs
 * (i, i + 1), b <= i < c, i + 1 < n, of opposite sign, and special[j] = the zeros and NaNs among
 * samples b..c-1. Counted in 24 lanes: a pair contributes 0.5 - 0.5 sign(a) sign(b) (exactly 0 or 1),
 * a zero or NaN !(|a| > 0). Where there is no zero or NaN these pairs are the sign changes. */
static void segment_signs(const double *S, long b, long c, long n, double *flips, double *special)
{
    double f[LANES] = {0}, z[LANES] = {0};
    long pairs_end = c < n - 1 ? c : n - 1, i = b;
    for (; i + 8 <= pairs_end; i += 8)
        for (int l = 0; l < LANES; l++) {
            double x = S[JOINTS * i + l], y = S[JOINTS * i + l + JOINTS];
            f[l] += 0.5 - 0.5 * (copysign(1.0, x) * copysign(1.0, y));
            z[l] += fabs(x) > 0 ? 0.0 : 1.0;
        }
    for (; i < c; i++)
        for (int j = 0; j < JOINTS; j++) {
            double x = S[JOINTS * i + j];
            if (i < pairs_end)
                f[j] += 0.5 - 0.5 * (copysign(1.0, x) * copysign(1.0, S[JOINTS * i + j + JOINTS]));
            z[j] += fabs(x) > 0 ? 0.0 : 1.0;
        }
    for (int j = 0; j < JOINTS; j++) {
        flips[j] = special[j] = 0;
        for (int k = 0; k < 8; k++) {
            flips[j] += f[JOINTS * k + j];
            special[j] += z[JOINTS * k + j];
        }
    }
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

/* Windows per call: the segments of their bounds fit on the stack. */
#define MAX_WINDOWS 64
long metric_max_windows(void) { return MAX_WINDOWS; }

/* What each segment keeps: max |e|, max |p_d - p|, max |tau|, S's opposite-sign neighbours, S's zeros. */
enum { SEG_E, SEG_EP = SEG_E + JOINTS, SEG_TAU = SEG_EP + JOINTS, SEG_FLIPS = SEG_TAU + JOINTS,
       SEG_SPECIAL = SEG_FLIPS + JOINTS, SEG_SIZE = SEG_SPECIAL + JOINTS };

/* Extremes and sign changes are exact in any grouping, so the samples are cut at every window's i0,
 * i1 and i1 + 1 (bounds, sorted, returned: their count), each segment between two bounds is reduced
 * once into seg (SEG_SIZE values each), and a window combines the segments it covers. */
static long segments(long n, const double *e, const double *ep, const double *tau, const double *S,
                     long n_windows, const long *ranges, long *bounds, double *seg)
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
        double *values = seg + s * SEG_SIZE;
        column_max_abs(e, b, c - 1, values + SEG_E);
        if (ep)
            column_max_abs(ep, b, c - 1, values + SEG_EP);
        column_max_abs(tau, b, c - 1, values + SEG_TAU);
        if (S)
            segment_signs(S, b, c, n, values + SEG_FLIPS, values + SEG_SPECIAL);
    }
    return count;
}

/* Every metric but the spectral fraction of windows w = 0..n_windows-1 (at most MAX_WINDOWS), samples
 * ranges[2w]..ranges[2w+1] (inclusive, 0 <= i0 < i1 < n), into out + w stride (N_SLOTS values, NaN
 * where not measured), and each window's mean torque per joint into means + w stride (3 values), for
 * the spectral fraction.
 *
 * t has n samples (s); e, tau and S are (n, 3) row-major: joint error (rad), torque (N m) and sliding
 * surface (NULL without one: its slots stay NaN); p and p_d, the measured and desired platform
 * positions (m, NULL without positions: the Cartesian slots stay NaN), have rows p_stride and
 * p_d_stride values apart (the plant's outputs are a strided view of the recorder's table). scratch
 * holds 9 n doubles. Returns FINITE_SIGNALS when every value of e and tau is finite, plus
 * FINITE_POSITIONS when every value of p and p_d is (the caller may then measure all n samples at once).
 */
int metric_windows(long n, const double *t, const double *e, const double *p, long p_stride, const double *p_d,
                   long p_d_stride, const double *tau, const double *S, long n_windows, const long *ranges,
                   double *scratch, double *out, double *means, long stride)
{
    /* Per held interval, once for all windows: tau^2 dt (held_integral_of_square) and |dtau/dt|
     * (mean_abs_rate), the summands that need the interval's length dt = t[i+1] - t[i]; and the
     * Cartesian error p_d - p, contiguous. On the way, whether e, tau and p_d - p are finite: their
     * products with 0 sum to NaN exactly when one is not (p_d - p is finite only where both are). */
    double *held = scratch, *rate = scratch + JOINTS * n, *ep = p ? scratch + 2 * JOINTS * n : 0;
    double probe[JOINTS] = {0}, probe_ep[JOINTS] = {0};
    for (long i = 0; i + 1 < n; i++) {
        double dt = t[i + 1] - t[i];
        for (int j = 0; j < JOINTS; j++) {
            long q = JOINTS * i + j;
            held[q] = (tau[q] * tau[q]) * dt;
            rate[q] = fabs(tau[q + JOINTS] - tau[q]) / dt;
            probe[j] += e[q] * 0.0 + tau[q] * 0.0;
        }
    }
    for (int j = 0; j < JOINTS && n > 0; j++)
        probe[j] += e[JOINTS * (n - 1) + j] * 0.0 + tau[JOINTS * (n - 1) + j] * 0.0;
    if (ep)
        for (long i = 0; i < n; i++)
            for (int j = 0; j < JOINTS; j++) {
                double d = p_d[p_d_stride * i + j] - p[p_stride * i + j];
                ep[JOINTS * i + j] = d;
                probe_ep[j] += d * 0.0;
            }
    double all = (probe[0] + probe[1]) + probe[2], all_ep = (probe_ep[0] + probe_ep[1]) + probe_ep[2];
    long bounds[3 * MAX_WINDOWS];
    double seg[3 * MAX_WINDOWS * SEG_SIZE];
    long n_bounds = segments(n, e, ep, tau, S, n_windows, ranges, bounds, seg);
    for (long w = 0; w < n_windows; w++) {
        long i0 = ranges[2 * w], i1 = ranges[2 * w + 1], m = i1 - i0 + 1;
        double *row = out + w * stride;
        for (long k = 0; k < N_SLOTS; k++)
            row[k] = NAN;
        double covered[SEG_SIZE] = {0};  /* the window's segments combined: maxima (of values >= 0), counts */
        for (long s = 0; s + 1 < n_bounds; s++) {
            const double *values = seg + s * SEG_SIZE;
            if (bounds[s] < i0 || bounds[s + 1] > i1 + 1)
                continue;
            for (int k = SEG_E; k < SEG_FLIPS; k++)
                covered[k] = values[k] > covered[k] ? values[k] : covered[k];
            for (int j = 0; j < JOINTS; j++) {
                covered[SEG_SPECIAL + j] += values[SEG_SPECIAL + j];
                if (bounds[s + 1] <= i1)  /* the pairs (i, i + 1) with i < i1 */
                    covered[SEG_FLIPS + j] += values[SEG_FLIPS + j];
            }
        }
        double rmse[JOINTS];
        column_sums((Series){.summand = SQUARE, .x = e}, i0, m, (double)m, rmse);
        for (int j = 0; j < JOINTS; j++)
            row[JOINT_RMSE + j] = sqrt(rmse[j]);
        for (int j = 0; j < JOINTS; j++)
            row[JOINT_MAX + j] = covered[SEG_E + j];
        if (p) {
            column_sums((Series){.summand = SQUARE, .x = ep}, i0, m, (double)m, rmse);
            for (int j = 0; j < JOINTS; j++)
                row[CART_RMSE + j] = sqrt(rmse[j]);
            for (int j = 0; j < JOINTS; j++)
                row[CART_MAX + j] = covered[SEG_EP + j];
        }
        for (int j = 0; j < JOINTS; j++)
            row[TAU_MAX + j] = covered[SEG_TAU + j];
        column_sums((Series){.summand = SQUARE, .x = tau}, i0, m, (double)m, rmse);
        for (int j = 0; j < JOINTS; j++)
            row[TAU_RMS + j] = sqrt(rmse[j]);
        column_sums((Series){.summand = VALUE, .x = held}, i0, m - 1, 0, row + EFFORT);
        column_sums((Series){.summand = STEP, .x = tau}, i0, m - 1, 0, row + TV);
        column_sums((Series){.summand = VALUE, .x = rate}, i0, m - 1, (double)(m - 1), row + RATE);
        column_sums((Series){.summand = VALUE, .x = tau}, i0, m, (double)m, means + w * stride);
        if (S) {
            double duration = t[i1] - t[i0];
            for (int j = 0; j < JOINTS; j++) {
                long changes = covered[SEG_SPECIAL + j] > 0 ? sign_changes(S, j, i0, i1) : (long)covered[SEG_FLIPS + j];
                row[FLIPS + j] = duration > 0 ? (double)changes / duration : 0.0;
            }
        }
        /* the totals, from the per-joint values as NumPy has them */
        row[JOINT_RMSE_TOTAL] = sqrt(sum_of_squares3(row + JOINT_RMSE));
        row[JOINT_MAX_TOTAL] = max3(row + JOINT_MAX);
        if (p) {
            row[CART_RMSE_TOTAL] = sqrt(sum_of_squares3(row + CART_RMSE));
            row[CART_MAX_TOTAL] = max3(row + CART_MAX);
        }
        row[TAU_MAX_TOTAL] = max3(row + TAU_MAX);
        row[EFFORT_TOTAL] = sum(row + EFFORT, JOINTS);
        row[TV_TOTAL] = sum(row + TV, JOINTS);
    }
    return (all == all ? FINITE_SIGNALS : 0) | (ep && all_ep == all_ep ? FINITE_POSITIONS : 0);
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

/* Row j of buf (3 x n_fft, zero beyond m) = (tau[i0 + k, j] - mean[j]) * hann[k], k < m: one window's
 * torque with its mean removed and a Hann window applied, as NumPy forms it, zero-padded for the FFT. */
void spectral_input(const double *tau, long i0, long m, const double *mean, const double *hann, long n_fft,
                    double *buf)
{
    double *row0 = buf, *row1 = buf + n_fft, *row2 = buf + 2 * n_fft;
    const double *x = tau + JOINTS * i0;
    for (long k = 0; k < m; k++) {  /* one pass over the record's rows */
        row0[k] = (x[JOINTS * k] - mean[0]) * hann[k];
        row1[k] = (x[JOINTS * k + 1] - mean[1]) * hann[k];
        row2[k] = (x[JOINTS * k + 2] - mean[2]) * hann[k];
    }
    for (int j = 0; j < JOINTS; j++)
        for (long k = m; k < n_fft; k++)
            buf[j * n_fft + k] = 0.0;
}

/* fraction[j] = power of bins k0.. over the power of all bins of row j of spec (the rfft output, 3 x
 * n_bins complex, re and im interleaved), power = re^2 + im^2; 0 for a row without power. scratch
 * holds 3 n_bins doubles. The reference sums all bins pairwise (power.sum(axis=1)) but the high ones
 * as running sums: power[:, high] is a boolean-indexed copy, which NumPy lays out column-major. The
 * three running sums advance together, so that their additions overlap. */
void spectral_fraction(const double *spec, long n_bins, long k0, double *scratch, double *fraction)
{
    for (long k = 0; k < JOINTS * n_bins; k++)
        scratch[k] = spec[2 * k] * spec[2 * k] + spec[2 * k + 1] * spec[2 * k + 1];
    double high[JOINTS] = {0.0, 0.0, 0.0};
    for (long k = k0; k < n_bins; k++)
        for (int j = 0; j < JOINTS; j++)
            high[j] += scratch[j * n_bins + k];
    for (int j = 0; j < JOINTS; j++) {
        double total = sum(scratch + j * n_bins, n_bins);
        fraction[j] = total > 0 ? high[j] / total : 0.0;
    }
}
