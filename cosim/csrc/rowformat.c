/* CSV rows of float64 values, "%.17g" each, and JSON messages of the same digits (see
 * rowformat.h).
 *
 * "%.17g" of a finite x != 0: the 17 significant digits of |x|, correctly rounded (ties to
 * even, as glibc's printf and Python's dtoa do), D in [1e16, 1e17) with x = D 10^(E-16); then
 * fixed notation with 16 - E decimals when -4 <= E < 17, else d.ddd...e+XX (at least two
 * exponent digits); trailing zeros and a bare decimal point removed.
 *
 * The digits are exact integer arithmetic in 128 bits where that suffices: x = m 2^q with m an
 * integer below 2^53, and x 10^s = m 10^s 2^q for s = 16 - E. With s <= 22 (|x| >= 1e-6) the
 * product m 10^s stays below 2^127, and the shift by -q (q >= -127) gives D with its exact
 * remainder; |x| >= 1e17 is an integer below 2^127 (q <= 74) divided by 10^(E-16). Everything
 * else (|x| < 1e-6, |x| >= 2^127, a compiler without 128-bit integers) goes to snprintf. Each
 * fast-path result equals snprintf's: checked on random bit patterns, dyadic ties and plain
 * numbers in tests/test_runfolder.py. It is about six times faster than glibc's snprintf.
 */
#include "rowformat.h"

#include <locale.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

static long put(char *p, const char *text)
{
    size_t n = strlen(text);
    memcpy(p, text, n);
    return (long)n;
}

#ifdef __SIZEOF_INT128__
__extension__ typedef unsigned __int128 u128;

static const uint64_t P10_16 = 10000000000000000ULL; /* 1e16 */
static const uint64_t P10_17 = 100000000000000000ULL; /* 1e17 */

static const uint64_t P10[20] = {
    1ULL, 10ULL, 100ULL, 1000ULL, 10000ULL, 100000ULL, 1000000ULL, 10000000ULL,
    100000000ULL, 1000000000ULL, 10000000000ULL, 100000000000ULL, 1000000000000ULL,
    10000000000000ULL, 100000000000000ULL, 1000000000000000ULL, 10000000000000000ULL,
    100000000000000000ULL, 1000000000000000000ULL, 10000000000000000000ULL,
};

static u128 pow10_u128(int n) /* 10^n, 0 <= n <= 38 */
{
    int lo = n < 19 ? n : 19;
    return (u128)P10[lo] * P10[n - lo];
}

/* D (17 digits, rounded) and E of a finite a > 0; 0 when outside the exact range. */
static int digits17(double a, uint64_t *D, int *E)
{
    uint64_t bits, m;
    int biased, q, e10, tries;

    memcpy(&bits, &a, sizeof bits);
    biased = (int)((bits >> 52) & 0x7ff);
    if (biased == 0)
        return 0; /* subnormal: far below the fast range */
    m = (bits & ((1ULL << 52) - 1)) | (1ULL << 52); /* a = m 2^q, m in [2^52, 2^53) */
    q = biased - 1075;
    /* floor(log10 a) is floor((q + 52) log10 2) or one more: 78913 / 2^18 ~ log10 2 */
    e10 = (int)(((int64_t)(q + 52) * 78913) >> 18);

    for (tries = 0; tries < 3; tries++) {
        int s = 16 - e10;
        u128 d, rem = 0, half = 0;
        if (s > 22 || s < -22)
            return 0;
        if (s >= 0) {
            u128 num = (u128)m * pow10_u128(s);
            if (q >= 0) {
                if (q > 60)
                    return 0;
                d = num << q; /* a < 1e18 here: no overflow */
            } else {
                int k = -q;
                if (k > 126)
                    return 0;
                d = num >> k;
                rem = num - (d << k);
                half = (u128)1 << (k - 1);
            }
        } else {
            u128 den = pow10_u128(-s);
            u128 xi;
            if (q < 0 || q > 74)
                return 0;
            xi = (u128)m << q;
            d = xi / den;
            rem = xi - d * den;
            half = den / 2; /* den is even: 10^j, j >= 1 */
        }
        if (d < P10_16) {
            e10--;
            continue;
        }
        if (d >= P10_17) {
            e10++;
            continue;
        }
        if (rem > half || (rem == half && half != 0 && (d & 1)))
            d++;
        if (d == P10_17) {
            d = P10_16;
            e10++;
        }
        *D = (uint64_t)d;
        *E = e10;
        return 1;
    }
    return 0;
}

/* "%.17g" of a finite x != 0 from its digits; 0 when the fast path does not apply. */
static int fast17(double x, char *out)
{
    char dig[17];
    uint64_t D;
    int E, nd, i;
    char *p = out;

    if (!digits17(fabs(x), &D, &E))
        return 0;
    for (i = 16; i >= 0; i--) {
        dig[i] = (char)('0' + D % 10);
        D /= 10;
    }
    for (nd = 17; nd > 1 && dig[nd - 1] == '0'; nd--)
        ;
    if (signbit(x))
        *p++ = '-';
    if (E < -4 || E >= 17) {
        int e = E < 0 ? -E : E;
        *p++ = dig[0];
        if (nd > 1) {
            *p++ = '.';
            memcpy(p, dig + 1, (size_t)(nd - 1));
            p += nd - 1;
        }
        *p++ = 'e';
        *p++ = E < 0 ? '-' : '+';
        if (e >= 100)
            *p++ = (char)('0' + e / 100);
        *p++ = (char)('0' + (e / 10) % 10);
        *p++ = (char)('0' + e % 10);
    } else if (E >= 0) {
        int ip = E + 1; /* integer digits */
        memcpy(p, dig, (size_t)ip);
        p += ip;
        if (nd > ip) {
            *p++ = '.';
            memcpy(p, dig + ip, (size_t)(nd - ip));
            p += nd - ip;
        }
    } else {
        *p++ = '0';
        *p++ = '.';
        for (i = 0; i < -E - 1; i++)
            *p++ = '0';
        memcpy(p, dig, (size_t)nd);
        p += nd;
    }
    return (int)(p - out);
}
#else
static int fast17(double x, char *out)
{
    (void)x;
    (void)out;
    return 0;
}
#endif

long cosim_format_rows(const double *data, long rows, long cols, char *out, long size)
{
    const struct lconv *lc = localeconv();
    long i, j, n = 0;

    if (rows < 0 || cols < 1 || size < 1)
        return -1;
    if (lc == NULL || lc->decimal_point == NULL || strcmp(lc->decimal_point, ".") != 0)
        return -2;
    if (rows > (size - 1) / ((long)COSIM_ROWFORMAT_FIELD * cols))
        return -3;
    for (i = 0; i < rows; i++) {
        const double *row = data + i * cols;
        for (j = 0; j < cols; j++) {
            double x = row[j];
            int w;
            if (isnan(x)) {
                n += put(out + n, "nan"); /* Python drops the sign of a NaN */
            } else if (isinf(x)) {
                n += put(out + n, x > 0 ? "inf" : "-inf");
            } else if (x == 0) {
                n += put(out + n, signbit(x) ? "-0" : "0");
            } else if ((w = fast17(x, out + n)) > 0) {
                n += w;
            } else {
                /* at most 24 characters + NUL: fits in the field reserved for it */
                w = snprintf(out + n, COSIM_ROWFORMAT_FIELD, "%.17g", x);
                if (w < 0 || w >= COSIM_ROWFORMAT_FIELD)
                    return -1;
                n += w;
            }
            out[n++] = (j + 1 < cols) ? ',' : '\n';
        }
    }
    out[n] = '\0';
    return n;
}

/* One JSON number: "%.17g" of a finite x (exact), "0" / "-0.0" for the zeros (a JSON reader
 * parses "-0" as the integer 0 and loses the sign), "null" for NaN, "1e999" / "-1e999" for
 * the infinities (which JSON readers parse back to +-inf). At most COSIM_ROWFORMAT_FIELD - 1
 * characters; -1 when snprintf fails. */
static int json_number(double x, char *out)
{
    int w;
    if (isnan(x))
        return (int)put(out, "null");
    if (isinf(x))
        return (int)put(out, x > 0 ? "1e999" : "-1e999");
    if (x == 0)
        return (int)put(out, signbit(x) ? "-0.0" : "0");
    if ((w = fast17(x, out)) > 0)
        return w;
    w = snprintf(out, COSIM_ROWFORMAT_FIELD, "%.17g", x);
    return (w < 0 || w >= COSIM_ROWFORMAT_FIELD) ? -1 : w;
}

long cosim_format_json(const double *data, long rows, long cols, const long *program,
                       long steps, const char *text, long text_size, char *out, long size)
{
    const struct lconv *lc = localeconv();
    long i, k, n = 0, per_row = 0;

    if (rows < 0 || cols < 1 || steps < 1 || text_size < 0 || size < 1)
        return -1;
    if (lc == NULL || lc->decimal_point == NULL || strcmp(lc->decimal_point, ".") != 0)
        return -2;
    for (k = 0; k < steps; k++) { /* the program's own checks, and the room one row needs */
        long off = program[3 * k], len = program[3 * k + 1], col = program[3 * k + 2];
        if (off < 0 || len < 0 || off > text_size - len || col < -1 || col >= cols)
            return -1;
        per_row += len + (col >= 0 ? COSIM_ROWFORMAT_FIELD : 1);
    }
    if (program[3 * (steps - 1) + 2] != -1)
        return -1; /* the last step ends a message */
    if (per_row > 0 && rows > (size - 1) / per_row)
        return -3;
    for (i = 0; i < rows; i++) {
        const double *row = data + i * cols;
        for (k = 0; k < steps; k++) {
            long len = program[3 * k + 1], col = program[3 * k + 2];
            memcpy(out + n, text + program[3 * k], (size_t)len);
            n += len;
            if (col >= 0) {
                int w = json_number(row[col], out + n);
                if (w < 0)
                    return -1;
                n += w;
            } else {
                out[n++] = '\n';
            }
        }
    }
    out[n] = '\0';
    return n;
}
