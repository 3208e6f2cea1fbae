/* The table FMU: a time table player (table.c) behind the shared FMI 2.0 layer, so that a
 * master can drive any FMU's inputs from a CSV file (what fmusim's --input-file and FMPy's
 * input signals do).
 *
 * Parameters:
 *   file           the CSV file (relative paths: to the process's working directory), or the
 *                  CSV text itself when it holds a newline; "" (the start value) plays no
 *                  table: every output 0, n_columns 0
 *   interpolation  "linear" (the start value) or "hold" (zero-order hold of the last row at
 *                  or before t)
 * Outputs, at the start time after the initialisation and at t + dt after each step from t:
 *   y1 .. y16      the table's data columns in order (after the time column), played at that
 *                  time (table.c: held before the first and after the last row, the later of
 *                  two rows at one time from that time on); outputs beyond the table's
 *                  columns are 0. No unit: the file's columns carry theirs.
 *   n_columns      the number of data columns of the table (1..16; 0 without a table)
 *
 * The table is read at fmi2ExitInitializationMode into memory from the host's allocator,
 * released with the instance; an FMU state restored reads it again and refuses a file that
 * changed since (its hash). No inputs, no state besides the outputs: a step only evaluates.
 */
#include "../fmi2/cosim_fmu.h"
#include "table.h"

#include <string.h>

typedef struct {
    const char *file;          /* STRING: the CSV file, or its text */
    const char *interpolation; /* STRING: linear or hold */
    double y[TABLE_MAX_COLUMNS];
    int n_columns;
    /* state */
    int mode;                  /* TABLE_LINEAR or TABLE_HOLD */
    table_data table;          /* empty (time NULL) without a file */
    char error[COSIM_MSG_LEN];
} table_fmu;

#define F_(f) offsetof(table_fmu, f)
#define OUT(k) \
    { "y" #k, "", "data column " #k " of the table (after the time column) at the time; 0 " \
      "when the table has fewer columns", COSIM_REAL, COSIM_OUTPUT, COSIM_CONTINUOUS, 0.0, \
      F_(y[k - 1]), NULL }

static const cosim_variable VARIABLES[] = {
    { "file", "", "CSV file (header line, time column first, then up to 16 data columns; "
      "relative paths: to the working directory), or the CSV text itself when it holds a "
      "newline; empty = no table (every output 0)",
      COSIM_STRING, COSIM_PARAMETER, COSIM_FIXED, 0.0, F_(file), "" },
    { "interpolation", "", "between rows: linear, or hold (zero-order hold of the last row at "
      "or before the time)", COSIM_STRING, COSIM_PARAMETER, COSIM_FIXED, 0.0,
      F_(interpolation), "linear" },
    OUT(1), OUT(2), OUT(3), OUT(4), OUT(5), OUT(6), OUT(7), OUT(8),
    OUT(9), OUT(10), OUT(11), OUT(12), OUT(13), OUT(14), OUT(15), OUT(16),
    { "n_columns", "1", "number of data columns of the table (0: no table)", COSIM_INTEGER,
      COSIM_OUTPUT, COSIM_DISCRETE, 0.0, F_(n_columns), NULL },
};

static const cosim_variable *variables(size_t *n)
{
    *n = sizeof VARIABLES / sizeof VARIABLES[0];
    return VARIABLES;
}

/* the outputs at time t */
static void outputs_at(table_fmu *f, double t)
{
    if (f->table.time != NULL) {
        table_eval(&f->table, f->mode, t, f->y);
    }
}

static int init(void *m, double start_time, const cosim_fmu_env *env)
{
    table_fmu *f = (table_fmu *)m;
    int c;
    f->error[0] = '\0';
    memset(&f->table, 0, sizeof f->table); /* the layer's copy: nothing of ours to free */
    for (c = 0; c < TABLE_MAX_COLUMNS; c++) {
        f->y[c] = 0.0;
    }
    f->n_columns = 0;
    if (strcmp(f->interpolation, "linear") == 0) {
        f->mode = TABLE_LINEAR;
    } else if (strcmp(f->interpolation, "hold") == 0) {
        f->mode = TABLE_HOLD;
    } else {
        return cosim_fail(f->error, sizeof f->error, "table: interpolation must be one of "
                          "linear, hold, got '%s'", f->interpolation);
    }
    if (f->file[0] == '\0') {
        return 0;
    }
    if (table_load(&f->table, f->file, env, f->error, sizeof f->error)) {
        return -1;
    }
    f->n_columns = f->table.n_columns;
    outputs_at(f, start_time);
    return 0;
}

static int step(void *m, double t, double dt)
{
    outputs_at((table_fmu *)m, t + dt);
    return 0;
}

static void release(void *m, const cosim_fmu_env *env)
{
    table_free(&((table_fmu *)m)->table, env);
}

/* after a copy from an FMU state: the table read again (the outputs as copied); a file that
 * changed since the state was taken is refused, the state would not step on as it did */
static int relink(void *m, const cosim_fmu_env *env)
{
    table_fmu *f = (table_fmu *)m;
    table_data was = f->table;
    memset(&f->table, 0, sizeof f->table); /* was.time is stale */
    if (was.time == NULL) {
        return 0;
    }
    if (table_load(&f->table, f->file, env, f->error, sizeof f->error)) {
        return -1;
    }
    if (f->table.hash != was.hash || f->table.n_rows != was.n_rows ||
        f->table.n_columns != was.n_columns) {
        table_free(&f->table, env);
        return cosim_fail(f->error, sizeof f->error, "table: file '%s' changed since the FMU "
                          "state was taken (restoring a state reads the table again)",
                          f->file);
    }
    return 0;
}

static const cosim_fmu_model MODEL = {
    "table",
    "Time table player: a CSV file's columns as outputs y1..y16, linear or held, C99",
    0.0, 1.0, 1e-2,
    sizeof(table_fmu), offsetof(table_fmu, error),
    variables, init, NULL, step, release, relink, NULL,
    NULL, /* co-simulation only */
};

const cosim_fmu_model *cosim_fmu_table(void)
{
    return &MODEL;
}
