/* A time table played as signals (what fmusim's --input-file and FMPy's input signals do).
 *
 * The CSV text: a header line (the column names, the time column first; names may be quoted,
 * "a ""b"", c" with the quote doubled), then one row of numbers per line, comma-separated, as
 * many fields as the header has. Blank lines are skipped; a leading UTF-8 byte-order mark and
 * CR-LF line ends are accepted; numbers are read in the C locale whatever the host's (a '.'
 * is the decimal point) and must be finite. The times t_0 .. t_{n-1} [s] must increase; a
 * time may repeat once (two rows at t_k: a step, an event), the later row winning from t_k on.
 * At most TABLE_MAX_COLUMNS data columns. Times are simulation times (not relative to the
 * start time).
 *
 * Played at time t, for each data column y (row i: t_i, y_i):
 *
 *   i(t)  = the last row whose time is reached at t: t >= t_i - eps(t_i), with the slack
 *           eps(t) = 1e-9 (1 + |t|) s that the FMI layer allows for the rounding of k steps
 *           of h (fmus/fmi2/fmi2_functions.c, time_slack), so that a communication point that
 *           accumulates to 0.9999999999999999 s meets the row at 1 s; of two rows at one
 *           time the later one (the step is taken)
 *   t before every row (no i):  y(t) = y_0                            (held back)
 *   i the last row:             y(t) = y_{n-1}                        (held on)
 *   hold:                       y(t) = y_i                            (zero-order hold)
 *   linear:                     y(t) = s (t - t_i) + y_i,
 *                               s = (y_{i+1} - y_i) / (t_{i+1} - t_i)
 *
 * The linear formula is numpy.interp's (the same operations in the same order), so away from
 * the slack of a row's time the values are numpy.interp's bit for bit; within it, the segment
 * that starts at the row is used (continuous: the values differ by rounding only). Units: those
 * of the file's columns, passed through (time in s).
 *
 * Messages, one line each, naming the file and line (from 1, the header's included) and the
 * field (column k, from 1: column 1 is the time):
 *   table: no file '<path>' (<reason>)
 *   table: <file>: no data rows (a header line, then rows of numbers)
 *   table: <file>:<line>: column <k>: not a number: '<text>'
 *   table: <file>:<line>: time <t> is not after the previous row's <t'> (times must increase;
 *          a time may repeat once, for a step)
 *   table: <file>:1: 17 data columns after the time column, more than the 16 outputs
 */
#include "table.h"

#include <errno.h>
#include <limits.h>
#include <locale.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

enum { FIELD_LEN = 256, SHOWN = 40, MAX_FILE = 1 << 28 };

typedef struct {
    const char *name; /* the file, in messages */
    int line;         /* the current line, from 1 */
    char *msg;
    size_t len;
} scan;

static int is_blank(char ch)
{
    return ch == ' ' || ch == '\t' || ch == '\r';
}

/* the field text for a message: at most SHOWN characters, "..." when cut */
static const char *shown(const char *field, char *buf, size_t len)
{
    size_t n = strlen(field);
    if (n <= SHOWN) {
        snprintf(buf, len, "%s", field);
    } else {
        snprintf(buf, len, "%.*s...", (int)SHOWN, field);
    }
    return buf;
}

/* One field of the line [*pp, end) into buf (unquoted: blanks around it removed; quoted: the
 * text between the quotes, "" read as "); *pp is left at the ',' after it or at end. 0, or -1
 * with the message (a quote left open, text after a closing quote, a field too long). */
static int read_field(scan *s, const char **pp, const char *end, char *buf, int k)
{
    const char *p = *pp;
    size_t n = 0;
    while (p < end && is_blank(*p)) {
        p++;
    }
    if (p < end && *p == '"') {
        p++;
        for (;;) {
            if (p == end) {
                return cosim_fail(s->msg, s->len, "table: %s:%d: column %d: a quote is not "
                                  "closed on its line", s->name, s->line, k);
            }
            if (*p == '"') {
                if (p + 1 < end && p[1] == '"') {
                    p++;
                } else {
                    p++;
                    break;
                }
            }
            if (n + 1 >= FIELD_LEN) {
                return cosim_fail(s->msg, s->len, "table: %s:%d: column %d: longer than %d "
                                  "characters", s->name, s->line, k, FIELD_LEN - 1);
            }
            buf[n++] = *p++;
        }
        while (p < end && is_blank(*p)) {
            p++;
        }
        if (p < end && *p != ',') {
            return cosim_fail(s->msg, s->len, "table: %s:%d: column %d: text after the closing "
                              "quote", s->name, s->line, k);
        }
    } else {
        while (p < end && *p != ',') {
            if (n + 1 >= FIELD_LEN) {
                return cosim_fail(s->msg, s->len, "table: %s:%d: column %d: longer than %d "
                                  "characters", s->name, s->line, k, FIELD_LEN - 1);
            }
            buf[n++] = *p++;
        }
        while (n > 0 && is_blank(buf[n - 1])) {
            n--;
        }
    }
    buf[n] = '\0';
    *pp = p;
    return 0;
}

/* strtod in the C locale (the text's '.' becomes the locale's decimal point): 1 when the
 * whole field is a number (into *out), else 0 */
static int number(const char *field, double *out)
{
    char buf[2 * FIELD_LEN], *end;
    const char *point = localeconv()->decimal_point;
    int other = point != NULL && strcmp(point, ".") != 0;
    size_t i, j = 0;
    for (i = 0; field[i] != '\0' && j + 8 < sizeof buf; i++) {
        if (field[i] == '.' && other) {
            size_t k;
            for (k = 0; point[k] != '\0' && j + 1 < sizeof buf; k++) {
                buf[j++] = point[k];
            }
        } else {
            buf[j++] = field[i];
        }
    }
    buf[j] = '\0';
    if (buf[0] == '\0' || is_blank(buf[0]) || buf[0] == '\n') {
        return 0;
    }
    *out = strtod(buf, &end);
    return *end == '\0';
}

/* the end of the line starting at p (its '\n' or the text's end) */
static const char *line_end(const char *p)
{
    while (*p != '\0' && *p != '\n') {
        p++;
    }
    return p;
}

static int blank_line(const char *p, const char *end)
{
    while (p < end && is_blank(*p)) {
        p++;
    }
    return p == end;
}

/* The header: its number of fields into *n_fields (2 .. 1 + TABLE_MAX_COLUMNS); a header
 * of numbers only is refused (a table without its header line would lose its first row). */
static int read_header(scan *s, const char *p, const char *end, int *n_fields)
{
    char field[FIELD_LEN];
    int k = 0, numeric = 1;
    double x;
    for (;;) {
        if (read_field(s, &p, end, field, k + 1)) {
            return -1;
        }
        k++;
        numeric = numeric && number(field, &x);
        if (p == end) {
            break;
        }
        p++; /* the ',' */
    }
    if (numeric) {
        char b[SHOWN + 4];
        return cosim_fail(s->msg, s->len, "table: %s:%d: the first line must be the header "
                          "(the column names, time first), got numbers only: '%s'", s->name,
                          s->line, shown(field, b, sizeof b));
    }
    if (k < 2) {
        return cosim_fail(s->msg, s->len, "table: %s:%d: the header names no data column after "
                          "the time column (a comma-separated line: time, then 1 to %d names)",
                          s->name, s->line, TABLE_MAX_COLUMNS);
    }
    if (k - 1 > TABLE_MAX_COLUMNS) {
        return cosim_fail(s->msg, s->len, "table: %s:%d: %d data columns after the time "
                          "column, more than the %d outputs y1..y%d (at most %d data columns)",
                          s->name, s->line, k - 1, TABLE_MAX_COLUMNS, TABLE_MAX_COLUMNS,
                          TABLE_MAX_COLUMNS);
    }
    *n_fields = k;
    return 0;
}

/* One data row: n_fields finite numbers into row[] (time first). */
static int read_row(scan *s, const char *p, const char *end, int n_fields, double *row)
{
    char field[FIELD_LEN], b[SHOWN + 4];
    int k = 0;
    for (;;) {
        double x;
        if (read_field(s, &p, end, field, k + 1)) {
            return -1;
        }
        k++;
        if (k <= n_fields) {
            if (!number(field, &x)) {
                return cosim_fail(s->msg, s->len, "table: %s:%d: column %d: not a number: '%s'",
                                  s->name, s->line, k, shown(field, b, sizeof b));
            }
            if (!isfinite(x)) {
                return cosim_fail(s->msg, s->len, "table: %s:%d: column %d: not a finite "
                                  "number: '%s'", s->name, s->line, k, shown(field, b, sizeof b));
            }
            row[k - 1] = x;
        }
        if (p == end) {
            break;
        }
        p++; /* the ',' */
    }
    if (k != n_fields) {
        return cosim_fail(s->msg, s->len, "table: %s:%d: %d fields, the header has %d (time and "
                          "%d data columns)", s->name, s->line, k, n_fields, n_fields - 1);
    }
    return 0;
}

/* Read every row of the text (after a byte-order mark) once: check it and count the rows;
 * with t->time != NULL store them. 0 or -1 with the message. */
static int scan_text(scan *s, const char *text, table_data *t, int *n_fields, int *n_rows)
{
    const char *p = text, *end;
    double row[1 + TABLE_MAX_COLUMNS], prev = 0.0, prev2 = 0.0;
    char b1[40], b2[40];
    int rows = 0, header = 0, c;
    s->line = 1;
    if ((unsigned char)p[0] == 0xEF && (unsigned char)p[1] == 0xBB &&
        (unsigned char)p[2] == 0xBF) {
        p += 3;
    }
    for (;; p = end + 1, s->line++) {
        end = line_end(p);
        if (!blank_line(p, end)) {
            if (!header) {
                if (read_header(s, p, end, n_fields)) {
                    return -1;
                }
                header = 1;
            } else {
                if (read_row(s, p, end, *n_fields, row)) {
                    return -1;
                }
                if (rows > 0 && !(row[0] > prev)) {
                    if (row[0] < prev || (rows > 1 && prev2 == prev)) {
                        return cosim_fail(s->msg, s->len, "table: %s:%d: time %s is not after "
                                          "the previous row's %s (times must increase; a time "
                                          "may repeat once, for a step)", s->name, s->line,
                                          cosim_repr(row[0], b1, sizeof b1),
                                          cosim_repr(prev, b2, sizeof b2));
                    }
                }
                if (rows == INT_MAX) {
                    return cosim_fail(s->msg, s->len, "table: %s:%d: more than %d rows",
                                      s->name, s->line, INT_MAX);
                }
                if (t->time != NULL) {
                    t->time[rows] = row[0];
                    for (c = 1; c < *n_fields; c++) {
                        t->values[(size_t)rows * (size_t)(*n_fields - 1) + (size_t)(c - 1)] =
                            row[c];
                    }
                }
                prev2 = prev;
                prev = row[0];
                rows++;
            }
        }
        if (*end == '\0') {
            break;
        }
    }
    if (rows == 0) {
        return cosim_fail(s->msg, s->len, "table: %s: no data rows (a header line, then rows "
                          "of numbers)%s", s->name, header ? "" : "; the text is empty");
    }
    *n_rows = rows;
    return 0;
}

/* 64-bit FNV-1a of a text */
static unsigned long long text_hash(const char *text)
{
    unsigned long long h = 14695981039346656037ULL;
    const unsigned char *p = (const unsigned char *)text;
    for (; *p != '\0'; p++) {
        h ^= *p;
        h *= 1099511628211ULL;
    }
    return h;
}

int table_parse(table_data *t, const char *text, const char *name, const cosim_alloc *mem,
                char *msg, size_t len)
{
    scan s;
    int n_fields = 0, n_rows = 0;
    size_t cells;
    memset(t, 0, sizeof *t);
    s.name = name;
    s.msg = msg;
    s.len = len;
    if (scan_text(&s, text, t, &n_fields, &n_rows)) { /* check and count */
        return -1;
    }
    cells = (size_t)n_rows * (size_t)n_fields;
    if (cells / (size_t)n_fields != (size_t)n_rows || cells > ((size_t)-1) / sizeof(double)) {
        return cosim_fail(msg, len, "table: %s: %d rows: too many", name, n_rows);
    }
    t->time = (double *)mem->alloc(mem->ctx, cells * sizeof(double));
    if (t->time == NULL) {
        return cosim_fail(msg, len, "table: %s: out of memory for %d rows of %d columns", name,
                          n_rows, n_fields);
    }
    t->values = t->time + n_rows;
    if (scan_text(&s, text, t, &n_fields, &n_rows)) { /* store (the same text: no error) */
        table_free(t, mem);
        return -1;
    }
    t->n_rows = n_rows;
    t->n_columns = n_fields - 1;
    t->hash = text_hash(text);
    return 0;
}

int table_load(table_data *t, const char *source, const cosim_alloc *mem, char *msg,
               size_t len)
{
    FILE *file;
    long size;
    char *text;
    int rc;
    memset(t, 0, sizeof *t);
    if (strchr(source, '\n') != NULL) {
        return table_parse(t, source, "<text>", mem, msg, len);
    }
    file = fopen(source, "rb");
    if (file == NULL) {
        return cosim_fail(msg, len, "table: no file '%s' (%s; a relative path is relative to "
                          "the working directory)", source, strerror(errno));
    }
    if (fseek(file, 0, SEEK_END) != 0 || (size = ftell(file)) < 0 || size > MAX_FILE ||
        fseek(file, 0, SEEK_SET) != 0) {
        fclose(file);
        return cosim_fail(msg, len, "table: file '%s' cannot be read or is larger than %d "
                          "bytes", source, MAX_FILE);
    }
    text = (char *)mem->alloc(mem->ctx, (size_t)size + 1);
    if (text == NULL) {
        fclose(file);
        return cosim_fail(msg, len, "table: file '%s': out of memory for %ld bytes", source,
                          size);
    }
    if (fread(text, 1, (size_t)size, file) != (size_t)size || ferror(file)) {
        fclose(file);
        mem->release(mem->ctx, text);
        return cosim_fail(msg, len, "table: file '%s' cannot be read", source);
    }
    fclose(file);
    text[size] = '\0';
    rc = table_parse(t, text, source, mem, msg, len);
    mem->release(mem->ctx, text);
    return rc;
}

void table_free(table_data *t, const cosim_alloc *mem)
{
    if (t->time != NULL) {
        mem->release(mem->ctx, t->time);
    }
    memset(t, 0, sizeof *t);
}

/* the time from which row time tk counts as reached: tk - 1e-9 (1 + |tk|) (increasing in
 * tk, so the rows stay in order) */
static double reached_from(double tk)
{
    return tk - 1e-9 * (1.0 + fabs(tk));
}

void table_eval(const table_data *t, int mode, double time, double *out)
{
    int lo = -1, hi = t->n_rows, c, n = t->n_columns;
    const double *y0;
    while (hi - lo > 1) { /* rows <= lo are reached at `time`, rows >= hi are not */
        int mid = lo + (hi - lo) / 2;
        if (reached_from(t->time[mid]) <= time) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    y0 = t->values + (size_t)(lo < 0 ? 0 : lo) * (size_t)n;
    if (lo < 0 || lo == t->n_rows - 1 || mode == TABLE_HOLD) {
        for (c = 0; c < n; c++) {
            out[c] = y0[c];
        }
        return;
    }
    { /* t_lo < t_{lo+1}: two rows at one time are both reached or neither */
        const double t0 = t->time[lo], t1 = t->time[lo + 1], *y1 = y0 + n;
        for (c = 0; c < n; c++) {
            const double slope = (y1[c] - y0[c]) / (t1 - t0);
            out[c] = time == t0 ? y0[c] : slope * (time - t0) + y0[c];
        }
    }
}
