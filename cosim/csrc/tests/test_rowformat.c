/* Test driver of rowformat.c: every field against snprintf("%.17g") (NaN as "nan"), and every
 * JSON number of cosim_format_json the same (NaN "null", infinities "+-1e999", zeros "0" and
 * "-0.0") with its program's misuse refused, on random
 * bit patterns, powers of ten and their neighbours, dyadic fractions (exact ties), round
 * decimals and magnitudes on both sides of the fast path; and the misuse answers. Prints
 * "<n> checked, <k> failed"; exit status 1 on any failure. Built and run under valgrind or
 * ASan + UBSan by tests/test_runfolder.py. */
#include "rowformat.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

enum { COLS = 8, ROWS = 2500, ROUNDS = 40 };

static double data[ROWS * COLS];
static char out[ROWS * COLS * COSIM_ROWFORMAT_FIELD + 1];
static uint64_t state = 88172645463325252ULL;

static uint64_t next(void) /* xorshift64 */
{
    state ^= state << 13;
    state ^= state >> 7;
    state ^= state << 17;
    return state;
}

static double value(long i)
{
    uint64_t r = next();
    double x;
    switch (i % 6) {
    case 0:
        memcpy(&x, &r, sizeof x); /* any bit pattern: NaNs, infinities, subnormals */
        return x;
    case 1: /* 10^k and its neighbours, k in [-12, 40] */
        x = pow(10.0, (double)((int)(r % 53) - 12));
        return (r >> 8) % 3 == 0 ? x : nextafter(x, (r >> 8) % 3 == 1 ? 0.0 : INFINITY);
    case 2: /* dyadic: exact decimal expansions, ties at the 17th digit */
        return ldexp((double)(r >> 11), -(int)((r >> 3) % 90));
    case 3: /* round decimals */
        return (double)(r % 1000000) * pow(10.0, (double)((int)((r >> 20) % 42) - 12));
    case 4: /* magnitudes from 1e-12 to 1e40, either sign */
        x = ldexp((double)(r >> 11), -53) * pow(10.0, (double)((int)((r >> 5) % 53) - 12));
        return (r & 1) ? -x : x;
    default:
        return (double)(int64_t)r / 1024.0;
    }
}

int main(void)
{
    long checked = 0, failed = 0, i, round;
    char ref[64];

    for (round = 0; round < ROUNDS; round++) {
        long n;
        const char *p;
        for (i = 0; i < ROWS * COLS; i++)
            data[i] = value(i + round);
        n = cosim_format_rows(data, ROWS, COLS, out, (long)sizeof out);
        if (n < 0) {
            printf("cosim_format_rows returned %ld\n", n);
            return 1;
        }
        p = out;
        for (i = 0; i < ROWS * COLS; i++) {
            const char *end = p + strcspn(p, ",\n");
            double x = data[i];
            if (isnan(x))
                strcpy(ref, "nan");
            else
                snprintf(ref, sizeof ref, "%.17g", x);
            if ((size_t)(end - p) != strlen(ref) || memcmp(p, ref, strlen(ref)) != 0) {
                if (failed < 10)
                    printf("field %ld: got '%.*s', expected '%s'\n", i, (int)(end - p), p, ref);
                failed++;
            }
            if (*end != ((i + 1) % COLS ? ',' : '\n')) {
                printf("field %ld: bad separator\n", i);
                return 1;
            }
            checked++;
            p = end + 1;
        }
        if (p != out + n) {
            printf("length mismatch\n");
            return 1;
        }
    }
    {
        /* JSON: two messages a row, every value as
         * the CSV field (but "null", "1e999", "-1e999", "0", "-0.0"), '\n' after each; the
         * two messages {"t":c0,"a":c1} and {"b":c2,...,"g":c7} */
        static const char text[] = "{\"t\":,\"a\":}{\"b\":,\"c\":,\"d\":,\"e\":,\"f\":,"
                                   "\"g\":}";
        long prog[3 * 11], k = 0, off = 0, j, n, rows = ROWS / 2;
        const char *p = out;
        for (j = 0; j < COLS; j++) { /* each key piece is 5 bytes: {"t": or ,"a": */
            prog[3 * k] = off, prog[3 * k + 1] = 5, prog[3 * k + 2] = j, k++;
            off += 5;
            if (j == 1 || j == COLS - 1) {
                prog[3 * k] = off, prog[3 * k + 1] = 1, prog[3 * k + 2] = -1, k++;
                off += 1;
            }
        }
        if ((size_t)off != strlen(text)) {
            printf("the JSON program's text is %ld bytes, not %zu\n", off, strlen(text));
            return 1;
        }
        n = cosim_format_json(data, rows, COLS, prog, k, text, off, out, (long)sizeof out);
        if (n < 0) {
            printf("cosim_format_json returned %ld\n", n);
            return 1;
        }
        for (i = 0; i < rows * COLS; i++) {
            double x = data[i];
            const char *end;
            p += 5; /* the key */
            end = p + strcspn(p, ",}");
            if (isnan(x))
                strcpy(ref, "null");
            else if (isinf(x))
                strcpy(ref, x > 0 ? "1e999" : "-1e999");
            else if (x == 0)
                strcpy(ref, signbit(x) ? "-0.0" : "0");
            else
                snprintf(ref, sizeof ref, "%.17g", x);
            if ((size_t)(end - p) != strlen(ref) || memcmp(p, ref, strlen(ref)) != 0) {
                if (failed < 10)
                    printf("json %ld: got '%.*s', expected '%s'\n", i, (int)(end - p), p, ref);
                failed++;
            }
            checked++;
            p = end;
            if (*p == '}') {
                if (p[1] != '\n') {
                    printf("json %ld: no newline after a message\n", i);
                    return 1;
                }
                p += 2;
            }
        }
        if (p != out + n) {
            printf("json length mismatch\n");
            return 1;
        }
        prog[3 * (k - 1) + 2] = 0; /* the last step does not end a message */
        if (cosim_format_json(data, 1, COLS, prog, k, text, off, out, (long)sizeof out) != -1)
            failed++, printf("a program without its end is not refused\n");
        prog[3 * (k - 1) + 2] = -1;
        prog[2] = COLS; /* a column beyond the row */
        if (cosim_format_json(data, 1, COLS, prog, k, text, off, out, (long)sizeof out) != -1)
            failed++, printf("a column beyond the row is not refused\n");
        prog[2] = 0;
        prog[0] = off; /* text beyond the text */
        if (cosim_format_json(data, 1, COLS, prog, k, text, off, out, (long)sizeof out) != -1)
            failed++, printf("a piece beyond the text is not refused\n");
        prog[0] = 0;
        if (cosim_format_json(data, 2, COLS, prog, k, text, off, out, 100) != -3)
            failed++, printf("a short buffer is not refused\n");
    }
    /* misuse */
    if (cosim_format_rows(data, 1, COLS, out, COLS * COSIM_ROWFORMAT_FIELD) != -3)
        failed++, printf("a buffer one byte short is not refused\n");
    if (cosim_format_rows(data, 1, 0, out, (long)sizeof out) != -1)
        failed++, printf("zero columns are not refused\n");
    if (cosim_format_rows(data, 0, COLS, out, 1) != 0 || out[0] != '\0')
        failed++, printf("zero rows are not an empty string\n");
    printf("%ld checked, %ld failed\n", checked, failed);
    return failed != 0;
}
