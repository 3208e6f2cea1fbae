/* CSV rows of float64 values for the results files (cosim/runfolder.py), and the same rows as
 * JSON messages for the MCAP files and the live viewers (cosim/viewers/channels.py).
 *
 * Each value is written as C's "%.17g": 17 significant digits, so every IEEE-754 double reads
 * back exactly and two runs compare bitwise as text. NaN is written "nan" whatever its sign
 * bit, infinities "inf" / "-inf": exactly what Python's "%.17g" % x writes, so this and the
 * pure-Python fallback produce the same bytes. The decimal point is always '.': the call
 * refuses (returns -2) when the C locale's decimal point is anything else.
 */
#ifndef COSIM_ROWFORMAT_H
#define COSIM_ROWFORMAT_H

/* cdef-begin */
/* the longest field: sign, 17 digits, '.', "e-308", then ',' or '\n' */
#define COSIM_ROWFORMAT_FIELD 25

/* Writes `rows` rows of `cols` values (row-major, contiguous) as CSV lines ("a,b,c\n") into
 * `out`, which holds `size` bytes; needs size >= rows * cols * COSIM_ROWFORMAT_FIELD + 1.
 * Returns the number of bytes written (no terminating NUL counted), or -1 for bad sizes,
 * -2 for a locale whose decimal point is not '.', -3 when `out` is too small. */
long cosim_format_rows(const double *data, long rows, long cols, char *out, long size);

/* JSON messages of the same rows (cosim/viewers/channels.py: one message per row and
 * component). `program` holds `steps` triplets (offset, length, column): each step copies
 * text[offset, offset + length) to the output, then writes the row's value in `column` as a
 * JSON number ("%.17g" as above; "-0.0" for a negative zero, "null" for NaN, "1e999" /
 * "-1e999" for the infinities), or, for column -1, a '\n' that ends a message; the last step
 * must end one. Each row runs the whole program. `out` holds `size` bytes: needs size >=
 * rows * sum(length + (column >= 0 ? COSIM_ROWFORMAT_FIELD : 1)) + 1. Returns the bytes
 * written, or -1 for a bad program or sizes, -2 for a locale whose decimal point is not '.',
 * -3 when `out` is too small. */
long cosim_format_json(const double *data, long rows, long cols, const long *program,
                       long steps, const char *text, long text_size, char *out, long size);
/* cdef-end */

#endif
