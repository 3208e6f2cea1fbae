/* C test driver of the physics core: every model through its public API, the variable tables,
 * misuse (bad parameters, non-finite inputs, bad steps), one simulated second of the quad
 * closed loop (trajectory -> controller -> 4 BLDC motors with ESC -> rigid body) at 1 ms, the
 * C stepping loop (master/master_loop.c) over gains against its recurrences; the ground
 * contact, the sensors, the MAVLink codec and the PX4 bridge without a PX4; the summary
 * metrics' reductions (master/metrics.c) fed three ways.
 * Built and run by tests/test_c_core.py under valgrind memcheck (or ASan + UBSan). Prints one
 * line per failed check and "N passed, N failed" at the end; exit status 1 on any failure. */
#include "bldc_motor/bldc_motor.h"
#include "common/rotation.h"
#include "controller/controller.h"
#include "crane/crane.h"
#include "gain/gain.h"
#include "master/master_loop.h"
#include "master/metrics.h"
#include "multirotor_body/multirotor_body.h"
#include "px4_bridge/px4_bridge.h"
#include "sensors/sensors.h"
#include "trajectory/trajectory.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

static int passed, failed;

static void check(int ok, const char *what)
{
    if (ok) {
        passed++;
    } else {
        failed++;
        printf("FAILED: %s\n", what);
    }
}

static void check_table(const cosim_variable *v, size_t n, size_t size, const char *model)
{
    size_t i, j;
    int ok = 1;
    char what[128];
    for (i = 0; i < n; i++) {
        int numeric = v[i].type != COSIM_STRING && v[i].type != COSIM_CHOICE;
        size_t width = v[i].type == COSIM_REAL     ? sizeof(double)
                       : v[i].type == COSIM_STRING ? sizeof(const char *)
                                                   : sizeof(int);
        ok &= v[i].offset + width <= size && v[i].name[0] != '\0' &&
              (!numeric || v[i].unit[0] != '\0') && v[i].description[0] != '\0' &&
              (numeric || v[i].text != NULL);
        for (j = 0; j < i; j++) {
            ok &= strcmp(v[i].name, v[j].name) != 0;
        }
    }
    snprintf(what, sizeof what, "%s: variable table (offsets inside the struct, unique names)",
             model);
    check(ok, what);
}

static void test_bldc(void)
{
    bldc_params p;
    bldc_motor m;
    size_t n;
    int k;
    const cosim_variable *v = bldc_variables(&n);
    check_table(v, n, sizeof m, "bldc_motor");
    bldc_params_default(&p);
    check(p.R_e == 0.1 && p.mode == 1 && p.esc_rate == 8000.0, "bldc: defaults from the table");
    p.omega0 = 700.0;
    check(bldc_init(&m, &p) == 0, "bldc: init");
    for (k = 0; k < 500; k++) {
        m.u.omega_ref = 757.0;
        check(bldc_step(&m, 1e-3) == 0, "bldc: step");
    }
    check(fabs(m.y.omega - 757.0) < 1e-3, "bldc: the ESC follows the reference");
    check(fabs(m.y.voltage - bldc_stationary_voltage(&p, 757.0)) < 1e-3,
          "bldc: stationary voltage at the end");
    m.u.omega_ref = NAN;
    check(bldc_step(&m, 1e-3) != 0 && strstr(m.error, "omega_ref") != NULL,
          "bldc: a NaN input is refused by name");
    m.u.omega_ref = 757.0;
    check(bldc_step(&m, -1.0) != 0 && strstr(m.error, "dt") != NULL, "bldc: negative dt");
    p.L_e = -1e-5;
    check(bldc_init(&m, &p) != 0 &&
              strcmp(m.error, "L_e must be a finite number > 0, got -1e-05") == 0,
          "bldc: bad parameter message");
    bldc_params_default(&p);
    p.mode = 0;
    check(bldc_init(&m, &p) == 0, "bldc: voltage mode init");
    for (k = 0; k < 600; k++) {
        m.u.voltage = 12.0;
        bldc_step(&m, 1e-3);
    }
    check(fabs(m.y.omega - bldc_stationary_omega(&p, 12.0)) < 1e-4 * m.y.omega,
          "bldc: voltage steady state is the stationary solution");
}

static void test_crane(void)
{
    crane_params p;
    crane_model c;
    double t[200], ax[200], ay[200], ar[200], out[CRANE_N_OUTPUTS * 200], e0;
    size_t n;
    int k;
    const cosim_variable *v = crane_variables(&n);
    check_table(v, n, sizeof c, "crane");
    crane_params_default(&p);
    p.alpha0 = 0.3;
    check(crane_init(&c, &p) == 0, "crane: init");
    e0 = c.y.energy;
    for (k = 0; k < 1000; k++) {
        crane_step(&c, 1e-2);
    }
    check(fabs(c.y.energy - e0) < 1e-6 * fabs(e0), "crane: free swing conserves energy");
    p.mode = 1;
    check(crane_init(&c, &p) == 0, "crane: force mode init");
    c.u.fx = 10.0;
    check(crane_step(&c, 1e-2) == 0 && c.y.vx_rail > 0.0, "crane: force drives the rail");
    p.length = 0.01;
    check(crane_init(&c, &p) != 0 && strstr(c.error, "length_min") != NULL,
          "crane: length below length_min refused");
    crane_params_default(&p);
    crane_init(&c, &p);
    for (k = 0; k < 200; k++) {
        t[k] = 0.01 * k, ax[k] = sin(t[k]), ay[k] = 0.5, ar[k] = 0.0;
    }
    check(crane_feedforward(&c, 200, t, ax, ay, ar, out) == 0, "crane: feed-forward run");
    check(fabs(out[2 * 200 + 199] - 0.5 * 0.5 * t[199] * t[199]) < 1e-6,
          "crane: cart position under constant acceleration");
}

static void test_trajectory(traj_profile *prof)
{
    double widths[4] = {1.0, 2.0, 4.0, 8.0}, v[7], t[1000], out[7 * 1000], cols[28];
    double offsets[4];
    traj_segment seg[3];
    traj_motion mo;
    char msg[256];
    int k, ok = 1;
    check(traj_profile_init(prof, 64.0, 1.0, 1.0, widths, 4, msg, sizeof msg) == 0,
          "trajectory: the paper's base case");
    traj_profile_eval(prof, prof->duration, v);
    check(v[0] == 64.0 && v[1] == 0.0, "trajectory: end position exact");
    traj_profile_eval(prof, 8.0, v);
    check(fabs(v[1] - 8.0) < 1e-12, "trajectory: peak velocity 8 m/s at mid-course");
    for (k = 0; k < 1000; k++) {
        t[k] = prof->duration * k / 999.0;
    }
    traj_profile_eval_many(prof, t, 1000, out, 1000);
    for (k = 0; k < 1000; k++) {
        int r;
        traj_profile_eval(prof, t[k], v);
        for (r = 0; r < 7; r++) {
            ok &= fabs(out[r * 1000 + k] - v[r]) <= 1e-12 * 64.0;
        }
    }
    check(ok, "trajectory: array path equals the one-time path");
    check(traj_profile_init(prof, 1.0, -1.0, 1.0, widths, 4, msg, sizeof msg) != 0 &&
              strstr(msg, "period") != NULL,
          "trajectory: bad period refused");
    traj_profile_init(prof, 64.0, 1.0, 1.0, widths, 4, msg, sizeof msg);
    memset(seg, 0, sizeof seg);
    seg[0].kind = TRAJ_LINE, seg[0].duration = prof->duration, seg[0].profile = prof;
    seg[0].start[0] = 0.0, seg[0].end[0] = 64.0, seg[0].direction[0] = 1.0;
    seg[1].kind = TRAJ_HOLD, seg[1].duration = 1.0, seg[1].start[0] = seg[1].end[0] = 64.0;
    seg[2] = seg[0];
    seg[2].start[0] = 64.0, seg[2].end[0] = 0.0, seg[2].direction[0] = -1.0;
    check(traj_motion_init(&mo, 4, 3, seg, offsets, msg, sizeof msg) == 0, "motion: init");
    traj_motion_columns(&mo, 16.5, cols);
    check(cols[0] == 64.0 && cols[1] == 0.0, "motion: the hold");
    traj_motion_columns(&mo, 40.0, cols);
    check(cols[0] == 0.0, "motion: at rest at the end");
    {
        static double mout[7 * 4 * 1000]; /* (order, axis, sample) */
        traj_motion_eval_many(&mo, t, 1000, mout);
        check(mout[999] == 64.0 && mout[1000] == 0.0, "motion: array path");
    }
}

/* one simulated second of the quad: trajectory -> controller -> 4 motors -> body, 1 ms */
static void test_quad_loop(const traj_profile *prof)
{
    mr_airframe af;
    ctrl_params g;
    bldc_params bp;
    ctrl_controller ctl;
    mr_body body;
    bldc_motor motor[4];
    double s[7];
    size_t n;
    int k, i, ok = 1;
    const cosim_variable *vb = mr_body_variables(&n);
    check_table(vb, n, sizeof body, "multirotor_body");
    vb = ctrl_variables(&n);
    check_table(vb, n, sizeof ctl, "controller");
    mr_airframe_default(&af);
    ctrl_params_default(&g);
    bldc_params_default(&bp);
    bp.omega0 = mr_airframe_hover_omega(&af);
    check(ctrl_init(&ctl, &g, &af) == 0 && mr_body_init(&body, &af) == 0, "quad: init");
    for (i = 0; i < 4; i++) {
        check(bldc_init(&motor[i], &bp) == 0, "quad: motor init");
    }
    for (k = 0; k < 1000; k++) {
        double t = k * 1e-3;
        traj_profile_eval(prof, t, s);
        for (i = 0; i < 3; i++) { /* the cube diagonal: x = y = z */
            ctl.u[i] = s[0], ctl.u[4 + i] = s[1], ctl.u[7 + i] = s[2];
            ctl.u[10 + i] = s[3], ctl.u[13 + i] = s[4];
        }
        memcpy(&ctl.u[CTRL_N_REF], body.s, sizeof body.s);
        ok &= ctrl_step(&ctl, 1e-3) == 0;
        for (i = 0; i < 4; i++) {
            motor[i].u.omega_ref = ctl.y[i];
            ok &= bldc_step(&motor[i], 1e-3) == 0;
            body.u.omega[i] = motor[i].y.omega;
        }
        ok &= mr_body_step(&body, 1e-3) == 0;
    }
    traj_profile_eval(prof, 1.0, s);
    check(ok, "quad: every step succeeded");
    check(fabs(body.y.x - s[0]) < 1e-3 && fabs(body.y.z - s[0]) < 1e-3,
          "quad: tracks the reference within 1 mm after 1 s");
    af.layout = 7;
    check(mr_body_init(&body, &af) != 0 && strstr(body.error, "layout") != NULL,
          "body: unknown layout refused");
    mr_airframe_default(&af);
    af.rotor_angles_deg[0] = af.rotor_angles_deg[1] = af.rotor_angles_deg[2] = 10.0;
    af.rotor_angles_deg[3] = 10.0;
    check(mr_body_init(&body, &af) != 0 && strstr(body.error, "rank") != NULL,
          "body: rank-deficient allocation refused");
    g.max_tilt = 2.0;
    mr_airframe_default(&af);
    check(ctrl_init(&ctl, &g, &af) != 0 && strstr(ctl.error, "max_tilt") != NULL,
          "controller: tilt limit out of range refused");
}

/* fmi2SetReal, fmi2DoStep, fmi2GetReal over a gain_model (value reference = table row), as
 * the FMI layer serves them; do_step fails (fmi2Error = 3) once the time reaches fail_at */
static double fail_at = 1e300;

static int gain_set(void *c, const unsigned int *vr, size_t n, const double *value)
{
    size_t nv, i;
    const cosim_variable *v = gain_variables(&nv);
    for (i = 0; i < n; i++) {
        if (vr[i] >= nv || v[vr[i]].causality != COSIM_INPUT) {
            return 3;
        }
        *(double *)((char *)c + v[vr[i]].offset) = value[i];
    }
    return 0;
}

static int gain_get(void *c, const unsigned int *vr, size_t n, double *value)
{
    size_t nv, i;
    const cosim_variable *v = gain_variables(&nv);
    for (i = 0; i < n; i++) {
        if (vr[i] >= nv) {
            return 3;
        }
        value[i] = *(const double *)((const char *)c + v[vr[i]].offset);
    }
    return 0;
}

static int gain_do(void *c, double t, double h, int no_set_prior)
{
    (void)no_set_prior;
    if (t >= fail_at) {
        return 3;
    }
    return gain_step((gain_model *)c, h) == 0 ? 0 : 3;
}

static void test_gain(void)
{
    gain_params p;
    gain_model g;
    size_t n;
    const cosim_variable *v = gain_variables(&n);
    check_table(v, n, sizeof g, "gain");
    gain_params_default(&p);
    check(p.k == 1.0 && p.offset == 0.0, "gain: defaults from the table");
    p.k = 2.5;
    p.offset = -0.5;
    check(gain_init(&g, &p) == 0, "gain: init");
    g.u.u = 3.0;
    check(gain_step(&g, 1e-3) == 0 && g.y.y == 2.5 * 3.0 - 0.5, "gain: y = k u + offset");
    g.u.u = NAN;
    check(gain_step(&g, 1e-3) != 0 && strstr(g.error, "u must be a finite") != NULL,
          "gain: a non-finite input refused");
    p.k = INFINITY;
    check(gain_init(&g, &p) != 0 && strstr(g.error, "k must be a finite number") != NULL,
          "gain: a non-finite k refused");
}

/* two gains in a loop, a -> b -> a, stepped by the C loop; rows exactly as wide as the
 * stride (valgrind sees any write outside) */
static void test_master_loop(void)
{
    enum { N = 40, STRIDE = 3 };
    gain_model g[2];
    gain_params p;
    const unsigned int in_vr = 2, out_vr = 3;
    size_t src_jacobi[2] = {1, 0}, src_gs[2] = {1, 2 + 0};
    double in_buf[2][1], prev[2], out[N * STRIDE], a = 1.0, b = 0.0, a1;
    cosim_loop_unit units[2];
    cosim_loop loop;
    int i, ok = 1;
    const double h = 0.01;
    memset(units, 0, sizeof units); /* in_lin NULL: no linear transformation */
    for (i = 0; i < 2; i++) {
        gain_params_default(&p);
        p.k = i == 0 ? 0.5 : -0.75;
        p.offset = i == 0 ? 1.0 : 0.25;
        gain_init(&g[i], &p);
        gain_outputs_update(&g[i]);
        units[i].component = &g[i];
        units[i].set_real = gain_set;
        units[i].do_step = gain_do;
        units[i].get_real = gain_get;
        units[i].n_in = units[i].n_out = 1;
        units[i].in_vr = &in_vr;
        units[i].out_vr = &out_vr;
        units[i].in_src = &src_jacobi[i];
        units[i].in_buf = in_buf[i];
        units[i].out_col = (size_t)i;
    }
    memset(&loop, 0, sizeof loop);
    loop.n_units = 2;
    loop.units = units;
    loop.n_cols = 2;
    loop.prev = prev;
    loop.current = -1;
    prev[0] = a = g[0].y.y; /* 1.0 */
    prev[1] = b = g[1].y.y; /* 0.25 */
    memset(out, 0, sizeof out);
    check(cosim_loop_advance(&loop, 0, N, h, out, STRIDE) == 0 && loop.completed == N &&
              loop.current == -1 && loop.calls == 6 * N,
          "loop: Jacobi run completes");
    for (i = 0; i < N; i++) { /* Jacobi: both from the outputs at t_k */
        a1 = 0.5 * b + 1.0;
        b = -0.75 * a + 0.25;
        a = a1;
        ok &= out[i * STRIDE] == a && out[i * STRIDE + 1] == b && out[i * STRIDE + 2] == 0.0;
    }
    check(ok && prev[0] == a && prev[1] == b, "loop: Jacobi rows are the recurrence, bit for bit");
    /* Gauss-Seidel, a then b: b reads a's output of the same step */
    units[1].in_src = &src_gs[1];
    ok = 1;
    check(cosim_loop_advance(&loop, N, N, h, out, STRIDE) == 0 && loop.completed == 2 * N,
          "loop: Gauss-Seidel run completes");
    for (i = 0; i < N; i++) {
        a = 0.5 * b + 1.0;
        b = -0.75 * a + 0.25;
        ok &= out[i * STRIDE] == a && out[i * STRIDE + 1] == b;
    }
    check(ok, "loop: Gauss-Seidel rows are the recurrence, bit for bit");
    /* a failing doStep: the call ends there, naming the unit, the call, the status, t_k */
    fail_at = (2 * N + 5) * h;
    check(cosim_loop_advance(&loop, 2 * N, N, h, out, STRIDE) == -1 &&
              loop.completed == 2 * N + 5 && loop.failed_unit == 0 &&
              loop.failed_call == COSIM_LOOP_DO_STEP && loop.failed_status == 3 &&
              loop.failed_time == (2 * N + 5) * h && loop.current == -1,
          "loop: a failed fmi2DoStep ends the call and says where");
    fail_at = 1e300;
    units[1].in_vr = &out_vr; /* an output as input: the host's fmi2SetReal refuses it */
    check(cosim_loop_advance(&loop, 2 * N + 5, 1, h, out, STRIDE) == -1 &&
              loop.failed_unit == 1 && loop.failed_call == COSIM_LOOP_SET_REAL &&
              loop.completed == 2 * N + 5,
          "loop: a failed fmi2SetReal ends the call and says where");
}

/* the summary's reductions (master/metrics.c) on rows whose metrics are known in closed form:
 * N rows at h = 0.5 s (binary fractions: every sum exact); the reference moves on rows
 * 1..MOVES, the flown path 0.5 m off it; rotor speeds 3 j and -2 j rad/s; currents +-2 A;
 * energy counters from 10 J and 4 J up 1 J and 2 J a row; powers 1.5 + 2.5 W; roll 0.3,
 * pitch 0.4 rad; swing 0.1 rad until the reference's rest, then 0.01 rad. Fed one row at a
 * time, all rows in one call, and through the C loop's row hook: the same bits each way. */
enum { MN = 9, MOVES = 4, MCOLS = 14 };

static void metrics_roles(cosim_metrics *m, double *state)
{
    static const size_t ref[2] = {0, 1}, flown[2] = {2, 3}, tilt[2] = {4, 5}, rotor[2] = {6, 7},
                        current[2] = {8, 9}, energy[2] = {10, 11}, power[2] = {12, 13},
                        swing[1] = {13};
    memset(m, 0, sizeof *m);
    m->n_pairs = m->n_ref = 2;
    m->reference = m->moving = ref;
    m->flown = flown;
    m->n_tilt = 2;
    m->tilt = tilt;
    m->n_rotor = 2;
    m->rotor = rotor;
    m->n_current = 2;
    m->current = current;
    m->n_energy = 2;
    m->energy = energy;
    m->n_power = 1; /* column 12 alone: 13 is the swing */
    m->power = power;
    m->n_swing = 1;
    m->swing = swing;
    m->state = state;
    cosim_metrics_reset(m);
}

static void metrics_row_values(int j, double *v)
{
    const double r = j <= MOVES ? (double)j : (double)MOVES;
    v[0] = r;
    v[1] = -r;
    v[2] = r + 0.5; /* 0.5 m off in x only */
    v[3] = -r;
    v[4] = 0.3;
    v[5] = 0.4;
    v[6] = 3.0 * j;
    v[7] = -2.0 * j;
    v[8] = j % 2 ? 2.0 : -2.0;
    v[9] = j % 2 ? -2.0 : 2.0;
    v[10] = 10.0 + j;
    v[11] = 4.0 + 2.0 * j;
    v[12] = 4.0;
    v[13] = j <= MOVES ? 0.1 : 0.01;
}

static int metrics_expected(const double *out, unsigned int mask)
{
    const double deg = 180.0 / 3.14159265358979323846, h = 0.5;
    const double tilt = acos(cos(0.3) * cos(0.4)) * deg;
    int ok = mask == (1u << COSIM_METRIC_COUNT) - 1;
    ok &= out[COSIM_METRIC_TRACKING_RMS] == 0.5 && out[COSIM_METRIC_TRACKING_MAX] == 0.5 &&
          out[COSIM_METRIC_FINAL_ERROR] == 0.5;
    ok &= fabs(out[COSIM_METRIC_MAX_TILT] - tilt) <= 1e-12 * tilt;
    ok &= out[COSIM_METRIC_ROTOR_SPEED] == 3.0 * (MN - 1) && out[COSIM_METRIC_ROTOR_ACC] == 3.0 / h;
    ok &= out[COSIM_METRIC_MAX_CURRENT] == 2.0 && out[COSIM_METRIC_RMS_CURRENT] == 2.0;
    ok &= out[COSIM_METRIC_ENERGY] == 3.0 * (MN - 1);
    ok &= out[COSIM_METRIC_PEAK_POWER] == 4.0 && out[COSIM_METRIC_MEAN_POWER] == 4.0;
    ok &= fabs(out[COSIM_METRIC_MAX_SWING] - 0.1 * deg) <= 1e-15 * deg;
    ok &= out[COSIM_METRIC_REFERENCE_END] == (MOVES + 1) * h;
    ok &= fabs(out[COSIM_METRIC_RESIDUAL_SWING] - 0.01 * deg) <= 1e-15 * deg;
    return ok;
}

/* a unit of the C loop whose outputs are row k + 1 of the table above */
static int metrics_step;

static int metrics_get(void *c, const unsigned int *vr, size_t nvr, double *value)
{
    double v[MCOLS];
    size_t i;
    (void)c;
    metrics_row_values(metrics_step, v);
    for (i = 0; i < nvr; i++) {
        value[i] = v[vr[i]];
    }
    return 0;
}

static int metrics_set(void *c, const unsigned int *vr, size_t nvr, const double *value)
{
    (void)c;
    (void)vr;
    (void)value;
    return nvr == 0 ? 0 : 3; /* the unit has no inputs */
}

static int metrics_do(void *c, double t, double h, int no_set_prior)
{
    (void)c;
    (void)t;
    (void)h;
    (void)no_set_prior;
    metrics_step++;
    return 0;
}

static void test_metrics(void)
{
    cosim_metrics one, all, hooked, empty;
    double state[3][2 + 2 + 4], rows[MN * MCOLS], times[MN], out[3][COSIM_METRIC_COUNT];
    double e_out[COSIM_METRIC_COUNT], prev[MCOLS], rec[MN * MCOLS];
    unsigned int masks[3], vr[MCOLS];
    cosim_loop_unit unit;
    cosim_loop loop;
    int j, k, same = 1;
    metrics_roles(&one, state[0]);
    metrics_roles(&all, state[1]);
    metrics_roles(&hooked, state[2]);
    for (j = 0; j < MN; j++) {
        times[j] = 0.5 * j;
        metrics_row_values(j, rows + j * MCOLS);
        cosim_metrics_row(&one, times[j], rows + j * MCOLS, 1);
    }
    cosim_metrics_rows(&all, times, 1, rows, MCOLS, 1, MN);
    /* the loop's rows 1..MN-1 through its hook, row 0 (the start) fed as the backend does */
    for (k = 0; k < MCOLS; k++) {
        vr[k] = (unsigned int)k;
    }
    memset(&unit, 0, sizeof unit);
    unit.set_real = metrics_set;
    unit.get_real = metrics_get;
    unit.do_step = metrics_do;
    unit.n_out = MCOLS;
    unit.out_vr = vr;
    memset(&loop, 0, sizeof loop);
    loop.n_units = 1;
    loop.units = &unit;
    loop.n_cols = MCOLS;
    loop.prev = prev;
    loop.current = -1;
    loop.row_hook = cosim_metrics_on_row;
    loop.row_ctx = &hooked;
    hooked.times = times;
    metrics_step = 0;
    cosim_metrics_row(&hooked, times[0], rows, 1);
    check(cosim_loop_advance(&loop, 0, MN - 1, 0.5, rec, MCOLS) == 0 && hooked.rows == MN,
          "metrics: the loop's row hook feeds every step");
    masks[0] = cosim_metrics_finish(&one, out[0]);
    masks[1] = cosim_metrics_finish(&all, out[1]);
    masks[2] = cosim_metrics_finish(&hooked, out[2]);
    check(metrics_expected(out[0], masks[0]), "metrics: the closed-form values, row by row");
    for (k = 0; k < COSIM_METRIC_COUNT; k++) {
        same &= memcmp(&out[0][k], &out[1][k], sizeof(double)) == 0 &&
                memcmp(&out[0][k], &out[2][k], sizeof(double)) == 0;
    }
    check(same && masks[0] == masks[1] && masks[0] == masks[2],
          "metrics: the same bits row by row, in one call and through the loop's hook");
    /* a NaN in the second rotor of one row: the rotor maxima are NaN, the rest unchanged */
    metrics_roles(&one, state[0]);
    for (j = 0; j < MN; j++) {
        double v[MCOLS];
        memcpy(v, rows + j * MCOLS, sizeof v);
        if (j == 3) {
            v[7] = NAN;
        }
        cosim_metrics_row(&one, times[j], v, 1);
    }
    masks[0] = cosim_metrics_finish(&one, out[0]);
    check(isnan(out[0][COSIM_METRIC_ROTOR_SPEED]) && isnan(out[0][COSIM_METRIC_ROTOR_ACC]) &&
              out[0][COSIM_METRIC_MAX_CURRENT] == 2.0 && out[0][COSIM_METRIC_TRACKING_RMS] == 0.5,
          "metrics: a NaN of one signal makes its role's maxima NaN, no other");
    metrics_roles(&empty, state[0]);
    check(cosim_metrics_finish(&empty, e_out) == 0, "metrics: no rows define nothing");
}

static void test_helpers(void)
{
    double q[4], rpy[3], m[9], q2[4];
    char buf[40];
    cosim_euler_to_quat(0.1, -0.2, 0.3, q);
    cosim_quat_to_euler(q, rpy);
    check(fabs(rpy[0] - 0.1) < 1e-15 && fabs(rpy[1] + 0.2) < 1e-15 && fabs(rpy[2] - 0.3) < 1e-15,
          "rotation: Euler round trip");
    cosim_quat_to_matrix(q, m);
    check(cosim_matrix_to_quat(m, q2) == 0 && fabs(q2[0] - q[0]) < 1e-15, "rotation: matrix");
    check(cosim_hypot(3.0, 4.0) == 5.0 && isinf(cosim_hypot(INFINITY, NAN)), "hypot");
    check(strcmp(cosim_repr(2.0, buf, sizeof buf), "2.0") == 0 &&
              strcmp(cosim_repr(0.1, buf, sizeof buf), "0.1") == 0,
          "repr");
}

/* at rest on the ground: the feet carry the weight, nothing moves; a drop shows in the
 * accelerometer and ends at rest */
static void test_ground(void)
{
    mr_airframe af;
    mr_ground g;
    mr_body b;
    double z0, peak = 0.0;
    int k, ok = 1;
    mr_airframe_default(&af);
    mr_ground_default(&g);
    g.enabled = 1;
    check(mr_body_init_ground(&b, &af, &g) == 0, "ground: init");
    z0 = b.s[2];
    check(fabs(z0 - mr_body_rest_height(&b)) == 0.0 && fabs(b.y.sfz - af.gravity) < 1e-12 &&
              fabs(b.y.contact_force - af.mass * af.gravity) < 1e-9,
          "ground: starts at rest, the accelerometer reads g");
    for (k = 0; k < 10000; k++) {
        ok &= mr_body_step(&b, 1e-3) == 0;
    }
    check(ok && fabs(b.s[2] - z0) < 1e-12 && fabs(b.s[0]) < 1e-15 && fabs(b.s[1]) < 1e-15,
          "ground: 10 s at rest without drift");
    af.z0 = 0.5;
    mr_body_init_ground(&b, &af, &g);
    for (k = 0; k < 3000; k++) {
        ok &= mr_body_step(&b, 1e-3) == 0;
        peak = b.y.sfz > peak ? b.y.sfz : peak;
    }
    check(ok && peak > 3.0 * af.gravity && fabs(b.s[2] - z0) < 1e-6 && fabs(b.s[5]) < 1e-6,
          "ground: a drop shows in the accelerometer and comes to rest");
    g.stiffness = -1.0;
    check(mr_body_init_ground(&b, &af, &g) != 0 && strstr(b.error, "ground_stiffness") != NULL,
          "ground: a negative stiffness is refused");
}

static void test_sensors(void)
{
    sensors_params p;
    sensors_model m;
    size_t n;
    int k, ok = 1;
    const cosim_variable *v = sensors_variables(&n);
    check_table(v, n, sizeof m, "sensors");
    sensors_params_default(&p);
    p.perfect = 1;
    check(sensors_init(&m, &p) == 0, "sensors: init");
    m.u.sfz = 9.80665; /* level, at rest, facing east */
    for (k = 0; k < 1000; k++) {
        ok &= sensors_step(&m, 1e-3) == 0;
    }
    check(ok && m.y.imu_count == 250.0 && m.y.mag_count == 100.0 && m.y.baro_count == 50.0 &&
              m.y.gps_count == 8.0,
          "sensors: sample counts at the default rates");
    check(m.y.acc_z == -9.80665 && m.y.acc_x == 0.0 && fabs(m.y.true_qw - sqrt(0.5)) < 1e-15,
          "sensors: -g on FRD z at rest, heading east");
    check(fabs(m.y.pressure * 100.0 - sensors_isa_pressure(p.origin_alt)) <= p.baro_dither + 1e-9,
          "sensors: ISA pressure at the origin");
    m.u.x = -1.0;
    check(sensors_step(&m, 1e-3) == 0, "sensors: step");
    m.u.x = NAN;
    check(sensors_step(&m, 1e-3) != 0 && strstr(m.error, "x ") != NULL,
          "sensors: a non-finite input is refused");
    p.gps_rate = 0.0;
    check(sensors_init(&m, &p) != 0 && strstr(m.error, "gps_rate") != NULL,
          "sensors: a zero rate is refused");
}

static void test_mavlink(void)
{
    mav_hil_sensor s, back;
    mav_hil_actuator_controls c, cb;
    mav_parser parser;
    mav_message msg;
    uint8_t payload[MAV_MAX_PAYLOAD], frame[MAV_MAX_FRAME], garbage[300];
    size_t len, i;
    memset(&s, 0, sizeof s);
    s.time_usec = 123456789ULL, s.zacc = -9.80665f, s.abs_pressure = 955.5f, s.id = 0;
    s.fields_updated = 0x1BFF;
    len = mav_frame(MAV_ID_HIL_SENSOR, payload, mav_pack_hil_sensor(&s, payload), 1, 200, 7,
                    frame);
    mav_parser_init(&parser);
    for (i = 0; i < sizeof garbage; i++) {
        garbage[i] = (uint8_t)(i * 37u + 0xFDu); /* STX bytes among garbage */
    }
    mav_parser_feed(&parser, garbage, sizeof garbage);
    mav_parser_feed(&parser, frame, len - 5); /* a truncated frame, then a whole one */
    mav_parser_feed(&parser, frame, len);
    check(mav_parser_next(&parser, &msg) == 1 && mav_unpack_hil_sensor(&msg, &back) == 0 &&
              back.time_usec == s.time_usec && back.zacc == s.zacc &&
              back.fields_updated == s.fields_updated && mav_parser_next(&parser, &msg) == 0,
          "mavlink: a frame after garbage and a truncated frame");
    memset(&c, 0, sizeof c);
    c.time_usec = 4000, c.controls[0] = 0.5f, c.controls[3] = 1.0f, c.mode = 129, c.flags = 1;
    len = mav_frame(MAV_ID_HIL_ACTUATOR_CONTROLS, payload,
                    mav_pack_hil_actuator_controls(&c, payload), 1, 1, 0, frame);
    frame[len - 1] ^= 0x01; /* a bad checksum is skipped */
    mav_parser_feed(&parser, frame, len);
    frame[len - 1] ^= 0x01;
    mav_parser_feed(&parser, frame, len);
    check(mav_parser_next(&parser, &msg) == 1 &&
              mav_unpack_hil_actuator_controls(&msg, &cb) == 0 && cb.controls[0] == 0.5f &&
              cb.controls[3] == 1.0f && cb.mode == 129 && cb.flags == 1 &&
              mav_parser_next(&parser, &msg) == 0,
          "mavlink: a frame with a bad checksum is skipped");
    check(mav_crc(frame, 0, 0xFFFF) == 0xFFFF && mav_crc_extra(999999) == -1,
          "mavlink: CRC seed, unknown message");
}

/* without a PX4: the u -> omega map, parameter checks, and the connect timeout */
static void test_bridge(void)
{
    bridge_params p;
    px4_bridge b;
    size_t n;
    int k, r = 0;
    const cosim_variable *v = bridge_variables(&n);
    check_table(v, n, sizeof b, "px4_bridge");
    bridge_params_default(&p);
    check(bridge_omega_ref(&p, 0.0, 1) == p.omega_min && bridge_omega_ref(&p, 1.0, 1) == p.omega_max &&
              bridge_omega_ref(&p, 0.7, 0) == 0.0 && bridge_omega_ref(&p, 2.0, 1) == p.omega_max,
          "bridge: u -> omega when armed, 0 disarmed, clamped");
    p.port = 0;
    p.connect_timeout = 0.02;
    check(bridge_init(&b, &p) == 0, "bridge: init");
    for (k = 0; k < 200 && r == 0; k++) {
        r = bridge_step(&b, 1e-3);
    }
    check(r != 0 && strstr(b.error, "PX4 did not connect") != NULL && b.y.port > 0.0,
          "bridge: no PX4 within connect_timeout is one clear failure");
    bridge_release(&b);
    p.exchange_period = 0.0041234567;
    check(bridge_init(&b, &p) != 0 && strstr(b.error, "exchange_period") != NULL,
          "bridge: a period of fractional microseconds is refused");
    bridge_params_default(&p);
    p.address = "localhost";
    bridge_init(&b, &p);
    check(bridge_step(&b, 1e-3) != 0 && strstr(b.error, "IPv4") != NULL,
          "bridge: a host name is not an address");
    bridge_release(&b);
}

int main(void)
{
    traj_profile prof;
    test_helpers();
    test_ground();
    test_sensors();
    test_mavlink();
    test_bridge();
    test_bldc();
    test_crane();
    test_trajectory(&prof);
    test_quad_loop(&prof);
    test_gain();
    test_master_loop();
    test_metrics();
    printf("%d passed, %d failed\n", passed, failed);
    return failed ? 1 : 0;
}
