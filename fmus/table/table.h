/* A time table: a CSV text of a time column and up to TABLE_MAX_COLUMNS data columns, played
 * as signals by linear interpolation or zero-order hold. Format, equations and messages:
 * table.c; the FMU around it: fmu.c. */
#ifndef COSIM_TABLE_H
#define COSIM_TABLE_H

#include "../common/cosim_model.h"

/* cdef-begin */
enum { TABLE_MAX_COLUMNS = 16 };
/* how a table is played between its rows */
enum { TABLE_LINEAR = 0, TABLE_HOLD = 1 };

typedef struct {
    int n_rows;              /* data rows, >= 1 */
    int n_columns;           /* data columns after the time column, 1..TABLE_MAX_COLUMNS */
    double *time;            /* n_rows times [s], increasing (a time repeats at most once) */
    double *values;          /* n_rows x n_columns, row-major (in the block of `time`) */
    unsigned long long hash; /* 64-bit FNV-1a of the text parsed */
} table_data;

/* Parse a CSV text into t (one block from mem; t is overwritten, not freed); `name` names the
 * text in messages (the file). 0, or -1 with the one-line message "table: ..." in msg and t
 * empty. */
int table_parse(table_data *t, const char *text, const char *name, const cosim_alloc *mem,
                char *msg, size_t len);
/* The same from `source`: the CSV text itself when it holds a newline, else the path of a
 * file (relative to the working directory) whose contents are parsed. */
int table_load(table_data *t, const char *source, const cosim_alloc *mem, char *msg,
               size_t len);
/* release the block of t (none: nothing) and empty t */
void table_free(table_data *t, const cosim_alloc *mem);
/* the data columns at time `time` [s] into out[t->n_columns] (mode TABLE_LINEAR or
 * TABLE_HOLD) */
void table_eval(const table_data *t, int mode, double time, double *out);
/* cdef-end */

#endif
