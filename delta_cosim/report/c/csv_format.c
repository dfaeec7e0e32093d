/* CSV rows of doubles, each written as Python's repr() writes it: the shortest decimal that reads
 * back to the same double (0.06, not 0.059999999999999998), and of equal-length ones the nearest.
 *
 * The digits are found exactly with 128-bit integers for 1e-13 <= |x| < 1e16, the range a run's
 * signals live in. A double there is x = m * 2^e; scaled by 10^p so that its integer part X has 17
 * digits, X * 2^(s+2) = 4 * m * 5^p * 2^(e+p+s) is an integer (s >= 0 chosen so), and so are the
 * bounds of the interval of reals that round to x, X +- half an ulp (a quarter below a power of
 * two, whose lower neighbour is closer). The decimals with most trailing zeros inside it are the
 * shortest; of them the nearest to X is taken, ties to even, as Python does. Values outside that
 * range (subnormals, |x| < 1e-13, |x| >= 1e16: three in a 10 s run's 310,031) come formatted by
 * the caller, in order (csv_native.py passes Python's own repr of them).
 *
 * The layout is Python's repr's: exponent notation when the decimal point position decpt (value =
 * 0.DIGITS x 10^decpt) is <= -4 or > 16 ("1e-05", "1.5e+300", at least two exponent digits), else
 * positional with ".0" after whole numbers ("0.06", "100.0"); "0.0", "-0.0", "inf", "-inf", "nan".
 */
#include <stdint.h>
#include <string.h>

typedef unsigned __int128 u128;

/* Longest text of one value: "-2.2250738585072014e-308" (24 characters). */
#define CSV_MAX_CHARS 24
/* The range whose digits this file finds itself (csv_native.py uses the same two bounds). */
#define EXACT_LOW 1e-13
#define EXACT_HIGH 1e16

static const uint64_t POW10[18] = {
  1ull, 10ull, 100ull, 1000ull, 10000ull, 100000ull, 1000000ull, 10000000ull, 100000000ull,
  1000000000ull, 10000000000ull, 100000000000ull, 1000000000000ull, 10000000000000ull,
  100000000000000ull, 1000000000000000ull, 10000000000000000ull, 100000000000000000ull};

long csv_max_chars(void) { return CSV_MAX_CHARS; }
double csv_exact_low(void) { return EXACT_LOW; }
double csv_exact_high(void) { return EXACT_HIGH; }

/* 5^p for p <= 31 (m * 5^31 * 4 < 2^127, so every product below fits), as (high, low) 64-bit halves. */
#define P5(hi, lo) (((u128) (hi) << 64) | (lo))
static const u128 POW5[32] = {
  P5(0ull, 1ull), P5(0ull, 5ull), P5(0ull, 25ull), P5(0ull, 125ull),
  P5(0ull, 625ull), P5(0ull, 3125ull), P5(0ull, 15625ull), P5(0ull, 78125ull),
  P5(0ull, 390625ull), P5(0ull, 1953125ull), P5(0ull, 9765625ull), P5(0ull, 48828125ull),
  P5(0ull, 244140625ull), P5(0ull, 1220703125ull), P5(0ull, 6103515625ull), P5(0ull, 30517578125ull),
  P5(0ull, 152587890625ull), P5(0ull, 762939453125ull), P5(0ull, 3814697265625ull), P5(0ull, 19073486328125ull),
  P5(0ull, 95367431640625ull), P5(0ull, 476837158203125ull), P5(0ull, 2384185791015625ull), P5(0ull, 11920928955078125ull),
  P5(0ull, 59604644775390625ull), P5(0ull, 298023223876953125ull), P5(0ull, 1490116119384765625ull), P5(0ull, 7450580596923828125ull),
  P5(2ull, 359414837200037393ull), P5(10ull, 1797074186000186965ull), P5(50ull, 8985370930000934825ull), P5(252ull, 8033366502585570893ull),
};
#undef P5

/* The shortest, nearest decimal DIGITS x 10^EXP10 of v, EXACT_LOW <= v < EXACT_HIGH. */
static void shortest(double v, uint64_t *digits, int *exp10) {
  uint64_t bits;
  memcpy(&bits, &v, sizeof bits);
  const uint64_t fraction = bits & ((1ull << 52) - 1);
  const int biased = (int) (bits >> 52);               /* v > 0 and normal here */
  const uint64_t m = fraction | (1ull << 52);
  const int e = biased - 1075;
  const int lower_closer = fraction == 0 && biased > 1;
  /* floor(log10 v) estimated from the binary exponent (exact or one too small), then corrected */
  int p = 16 - (int) ((e + 52) * 0.30102999566398120) + (e + 52 < 0);
  u128 center, half;
  int shift;
  for (;;) {
    const u128 scaled = (u128) m * POW5[p], unit = POW5[p];
    const int t = e + p;
    if (t >= 0) {
      center = (scaled << t) << 2, half = (unit << t) << 1, shift = 2;
    } else {
      center = scaled << 2, half = unit << 1, shift = 2 - t;
    }
    const u128 X = center >> shift;
    if (X < POW10[16]) p++;
    else if (X >= POW10[17]) p--;
    else break;
  }
  const u128 mask = ((u128) 1 << shift) - 1;
  const u128 lo = center - (lower_closer ? half >> 1 : half), hi = center + half;
  const int inclusive = (m & 1) == 0;                  /* a tie rounds to the even mantissa: to v */
  /* [L, H]: the integers whose value lies in the rounding interval */
  uint64_t L = (uint64_t) (lo >> shift) + ((lo & mask) != 0 || !inclusive);
  uint64_t H = (uint64_t) (hi >> shift) - ((hi & mask) == 0 && !inclusive);
  /* Climb while a multiple of 10^(j+1) lies inside: one of 10^(j+2) is one of 10^(j+1), so the
     first miss ends it. */
  int j = 0;
  for (;;) {
    const uint64_t L1 = L / 10 + (L % 10 != 0), H1 = H / 10;
    if (L1 > H1) break;
    L = L1, H = H1, j++;
  }
  uint64_t best = L;
  if (H > L) {  /* several as short: the nearest to X, ties to even */
    const uint64_t X = (uint64_t) (center >> shift), P = POW10[j], below = X / P;
    const u128 twice_rest = (((u128) (X % P)) << (shift + 1)) + ((center & mask) << 1), unit_p = ((u128) P) << shift;
    const uint64_t near = twice_rest < unit_p ? below : twice_rest > unit_p ? below + 1 : below + (below & 1);
    best = near < L ? L : near > H ? H : near;
  }
  int exponent = j - p;
  while (best % 10 == 0) best /= 10, exponent++;
  *digits = best, *exp10 = exponent;
}

/* Write x at out (no terminator) and return its length, or -1 when x is outside the exact range
   (the caller then supplies its text). */
static int csv_repr(double x, char *out) {
  if (x != x) {
    memcpy(out, "nan", 3);
    return 3;
  }
  int k = 0;
  if (x < 0 || (x == 0 && 1 / x < 0)) out[k++] = '-', x = -x;
  if (x == 0) {
    memcpy(out + k, "0.0", 3);
    return k + 3;
  }
  if (x > 1.7976931348623157e308) {
    memcpy(out + k, "inf", 3);
    return k + 3;
  }
  if (!(x >= EXACT_LOW && x < EXACT_HIGH)) return -1;
  uint64_t d;
  int exponent;
  shortest(x, &d, &exponent);
  char digits[17];
  int n = 0;
  for (uint64_t r = d; r; r /= 10) n++;
  for (int i = n - 1; i >= 0; i--, d /= 10) digits[i] = (char) ('0' + d % 10);
  const int decpt = exponent + n;
  if (decpt <= -4 || decpt > 16) {
    out[k++] = digits[0];
    if (n > 1) {
      out[k++] = '.';
      memcpy(out + k, digits + 1, n - 1);
      k += n - 1;
    }
    int e = decpt - 1;
    out[k++] = 'e';
    out[k++] = e < 0 ? '-' : '+';
    e = e < 0 ? -e : e;
    if (e >= 100) out[k++] = (char) ('0' + e / 100);
    out[k++] = (char) ('0' + e / 10 % 10);
    out[k++] = (char) ('0' + e % 10);
  } else if (decpt <= 0) {
    out[k++] = '0';
    out[k++] = '.';
    memset(out + k, '0', -decpt);
    k += -decpt;
    memcpy(out + k, digits, n);
    k += n;
  } else if (decpt >= n) {
    memcpy(out + k, digits, n);
    k += n;
    memset(out + k, '0', decpt - n);
    k += decpt - n;
    out[k++] = '.';
    out[k++] = '0';
  } else {
    memcpy(out + k, digits, decpt);
    k += decpt;
    out[k++] = '.';
    memcpy(out + k, digits + decpt, n - decpt);
    k += n - decpt;
  }
  return k;
}

/* Write rows x cols values (row-major) as CSV lines at out, which holds at least
 * rows * cols * (CSV_MAX_CHARS + 1) bytes; return the number of bytes written. spare holds the
 * texts of the values outside the exact range, NUL-terminated, in the order they occur. */
long csv_rows(const double *values, long rows, long cols, const char *spare, char *out) {
  char *p = out;
  for (long r = 0; r < rows; r++) {
    for (long c = 0; c < cols; c++) {
      int n = csv_repr(values[r * cols + c], p);
      if (n < 0) {
        n = (int) strlen(spare);
        memcpy(p, spare, n);
        spare += n + 1;
      }
      p += n;
      *p++ = c + 1 < cols ? ',' : '\n';
    }
  }
  return (long) (p - out);
}
