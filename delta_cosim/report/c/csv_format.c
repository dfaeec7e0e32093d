/* CSV rows of doubles, each written as Python's repr() writes it: the shortest decimal that reads
 * back to the same double (0.06, not 0.059999999999999998), and of equal-length ones the nearest.
 *
 * The digits come from Ryu (Ulf Adams, 2018; vendored unmodified in ryu/, Boost Software License),
 * which finds that shortest, nearest decimal with 64/128-bit integer arithmetic; the layout around
 * them is Python's float_repr_style "short" (Python/pystrtod.c, format_float_short with 'r'):
 *   - exponent notation when the decimal point position decpt (value = 0.DIGITS x 10^decpt) is
 *     <= -4 or > 16: "1e-05", "1.5e+300", "5e-324" (at least two exponent digits);
 *   - otherwise positional, with ".0" added to whole numbers: "0.06", "100.0", "1234567890123456.0";
 *   - "0.0" and "-0.0", "inf" and "-inf", and "nan" for every NaN (its sign is not written).
 * delta_cosim/report/timeseries.py formats the same text in Python where no compiler exists; the
 * tests compare the two over random doubles of every kind.
 */
#include "ryu/d2s.c"

/* Longest text of one value: "-2.2250738585072014e-308" (24 characters). */
#define CSV_MAX_CHARS 24

long csv_max_chars(void) { return CSV_MAX_CHARS; }

/* Write the shortest round-trip text of x at out (no terminator); return its length. */
int csv_repr(double x, char *out) {
  const uint64_t bits = double_to_bits(x);
  const bool sign = (bits >> 63) != 0;
  const uint64_t mantissa = bits & ((1ull << DOUBLE_MANTISSA_BITS) - 1);
  const uint32_t exponent = (uint32_t) ((bits >> DOUBLE_MANTISSA_BITS) & ((1u << DOUBLE_EXPONENT_BITS) - 1));
  int k = 0;
  if (exponent == (1u << DOUBLE_EXPONENT_BITS) - 1 && mantissa != 0) {
    memcpy(out, "nan", 3);
    return 3;
  }
  if (sign) out[k++] = '-';
  if (exponent == (1u << DOUBLE_EXPONENT_BITS) - 1) {
    memcpy(out + k, "inf", 3);
    return k + 3;
  }
  if (exponent == 0 && mantissa == 0) {
    memcpy(out + k, "0.0", 3);
    return k + 3;
  }
  floating_decimal_64 v;
  if (d2d_small_int(mantissa, exponent, &v)) {  /* a whole number below 2^53: drop its trailing zeros */
    while (v.mantissa % 10 == 0) {
      v.mantissa /= 10;
      v.exponent++;
    }
  } else {
    v = d2d(mantissa, exponent);
  }
  char digits[17];
  const int n = (int) decimalLength17(v.mantissa);
  for (int i = n - 1; i >= 0; i--) {
    digits[i] = (char) ('0' + v.mantissa % 10);
    v.mantissa /= 10;
  }
  const int decpt = v.exponent + n;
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
 * rows * cols * (CSV_MAX_CHARS + 1) bytes; return the number of bytes written. */
long csv_rows(const double *values, long rows, long cols, char *out) {
  char *p = out;
  for (long r = 0; r < rows; r++) {
    for (long c = 0; c < cols; c++) {
      p += csv_repr(values[r * cols + c], p);
      *p++ = c + 1 < cols ? ',' : '\n';
    }
  }
  return (long) (p - out);
}
