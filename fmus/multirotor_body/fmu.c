/* The multirotor_body FMU: multirotor_body.c behind the shared FMI 2.0 layer (fmus/fmi2/).
 *
 * The airframe parameters (layout quad_x or hexa_x, a String for the host) select the rotors
 * omega_1 .. omega_n that are read; the other inputs are ignored. The ground parameters
 * (ground = 1) add the landing gear's contact with a ground plane; the air's parameters
 * (rotor_drag, rolling_moment, rotor_height, drag_area[3], air_density) default to the x500's
 * (multirotor_body.c). The inputs wind_x, wind_y, wind_z (world, m/s) are the air's velocity
 * (the wind FMU's outputs) and thrust_efficiency_1 .. _6 (1 unless wired; a motor's
 * thrust_efficiency output) each rotor's propeller efficiency: in both interfaces the
 * right-hand side reads them as held inputs, the accelerations and the air's force feed them
 * through.
 *
 * Co-simulation: one communication step is one mr_body_step (RK4 sub-steps of at most
 * max_substep) with the rotor speeds held; each foot's contact is decided from the state at
 * every evaluation of the right-hand side.
 *
 * Model exchange: the 13 states of mr_body_step, x = (x, y, z [m], vx, vy, vz [m/s], qw, qx,
 * qy, qz [1], p, q, r [rad/s]) (the outputs of the same names), their derivatives from
 * mr_body_derivatives (the right-hand side the step integrates) with each foot's contact mode
 * a discrete state held between events: touching (depth d_i > 0 and normal force
 * k d_i - c u_i,z > 0) and sliding (b |u_i,xy| > mu N_i). The 12 event indicators are those
 * three functions per foot (mr_body_contact): a touchdown, a lift-off, a stick-slip
 * transition is a state event, at which the modes are decided again from the state. The
 * quaternion is not renormalised (the step does that after every RK4 sub-step; its
 * derivative keeps the norm, the host's integrator to its tolerance). The accelerations,
 * specific force and angular accelerations feed the rotor speeds through. */
#include "../fmi2/cosim_fmu.h"
#include "multirotor_body.h"

#include <math.h>

/* the model struct of this FMU: the body and its feet's contact modes (model exchange) */
typedef struct {
    mr_body b; /* first: the table's offsets are the body's */
    int modes[MR_N_FEET];
} body_fmu;

static int init(void *m, double start_time, const cosim_fmu_env *env)
{
    mr_body *b = (mr_body *)m;
    mr_airframe af = b->p;
    mr_ground g = b->g;
    mr_aero a = b->a;
    (void)start_time;
    (void)env;
    return mr_body_init_full(b, &af, &g, &a);
}

/* The contact modes of the state: those of the indicators' signs. An indicator exactly 0 (a
 * host's root finder may stop the state exactly on a switching surface) takes the sign it
 * has an instant LOOK_AHEAD later along the trajectory of the modes held so far (the one that
 * reached the surface): the side the state is crossing to, which the host's integrator sees
 * next (a root finder ignores a zero that moves away from 0, so a mode decided for the side
 * the state leaves would never be corrected). */
enum { N_IND = 3 * MR_N_FEET };
static const double LOOK_AHEAD = 1e-7; /* [s] */

static void decide_modes(body_fmu *f)
{
    double z[N_IND], z2[N_IND], ds[MR_N_STATE], s2[MR_N_STATE];
    int i, zero = 0;
    mr_body_contact(&f->b, f->b.s, z);
    for (i = 0; i < N_IND; i++) {
        zero |= z[i] == 0.0;
    }
    if (zero) {
        mr_body_derivatives(&f->b, f->b.s, f->modes, ds);
        for (i = 0; i < MR_N_STATE; i++) {
            s2[i] = f->b.s[i] + LOOK_AHEAD * ds[i];
        }
        mr_body_contact(&f->b, s2, z2);
        for (i = 0; i < N_IND; i++) {
            if (z[i] == 0.0) {
                z[i] = z2[i];
            }
        }
    }
    mr_body_contact_modes(&f->b, z, f->modes);
}

static void initialized(void *m)
{
    body_fmu *f = (body_fmu *)m;
    int i;
    for (i = 0; i < MR_N_FEET; i++) { /* (the look-ahead of an exact contact at the start
                                          follows the state's own decision) */
        f->modes[i] = 0;
    }
    decide_modes(f); /* the initial modes (model exchange) */
}

static int step(void *m, double t, double dt)
{
    (void)t;
    return mr_body_step((mr_body *)m, dt);
}

/* ------------------------------------------------------------------ model exchange */

/* the rows of multirotor_body.c's table holding the states, in the order of b->s */
static const unsigned STATE_VR[MR_N_STATE] = {46, 47, 48, 49, 50, 51, 52, 53, 54, 55, 59, 60,
                                              61};
static const char *const DER_UNIT[MR_N_STATE] = {"m/s", "m/s", "m/s", "m/s2", "m/s2", "m/s2",
                                                 "1/s", "1/s", "1/s", "1/s", "rad/s2",
                                                 "rad/s2", "rad/s2"};
#define FOOT_NAMES(k) "foot" #k "_depth", "foot" #k "_normal", "foot" #k "_stick"
#define FOOT_DESCRIPTIONS(k, where)                                                          \
    "event indicator: depth of foot " #k " " where " below the ground plane (z_ground - "   \
    "its height; > 0: below)",                                                               \
        "event indicator: spring-damper force of foot " #k " (k d - c u_z; the foot touches " \
        "while it and the depth are > 0)",                                                   \
        "event indicator: friction margin of foot " #k " (mu N - b |u_xy|; < 0: sliding at " \
        "the Coulomb limit)"
static const char *const IND_NAME[3 * MR_N_FEET] = {FOOT_NAMES(1), FOOT_NAMES(2), FOOT_NAMES(3),
                                                    FOOT_NAMES(4)};
static const char *const IND_UNIT[3 * MR_N_FEET] = {"m", "N", "N", "m", "N", "N",
                                                    "m", "N", "N", "m", "N", "N"};
static const char *const IND_DESC[3 * MR_N_FEET] = {
    FOOT_DESCRIPTIONS(1, "(+gear_x, +gear_y)"), FOOT_DESCRIPTIONS(2, "(-gear_x, +gear_y)"),
    FOOT_DESCRIPTIONS(3, "(+gear_x, -gear_y)"), FOOT_DESCRIPTIONS(4, "(-gear_x, -gear_y)")};
/* ax, ay, az, sfx, sfy, sfz, p_dot, q_dot, r_dot: the thrust and torques of the inputs;
 * air_x, air_y, air_z: the rotor drag of the inputs' speeds */
static const unsigned DIRECT_VR[12] = {62, 63, 64, 65, 66, 67, 68, 69, 70, 79, 80, 81};

static void get_states(const void *m, double *x)
{
    const body_fmu *f = (const body_fmu *)m;
    int i;
    for (i = 0; i < MR_N_STATE; i++) {
        x[i] = f->b.s[i];
    }
}

static void set_states(void *m, const double *x)
{
    body_fmu *f = (body_fmu *)m;
    int i;
    for (i = 0; i < MR_N_STATE; i++) {
        f->b.s[i] = x[i];
    }
}

static void derivatives(const void *m, double t, double *dx)
{
    const body_fmu *f = (const body_fmu *)m;
    (void)t;
    mr_body_derivatives(&f->b, f->b.s, f->modes, dx);
}

static void indicators(const void *m, double t, double *z)
{
    const body_fmu *f = (const body_fmu *)m;
    (void)t;
    mr_body_contact(&f->b, f->b.s, z);
}

static int event(void *m, double t, int *values_changed, int *terminate, double *next_time)
{
    body_fmu *f = (body_fmu *)m;
    (void)t;
    *values_changed = 0, *terminate = 0, *next_time = INFINITY;
    decide_modes(f); /* touchdown, lift-off, stick-slip */
    return 0;
}

static void outputs(void *m, double t)
{
    body_fmu *f = (body_fmu *)m;
    (void)t;
    mr_body_outputs_update(&f->b, f->modes);
}

static const cosim_fmu_me ME = {
    MR_N_STATE, STATE_VR, DER_UNIT,
    3 * MR_N_FEET, IND_NAME, IND_UNIT, IND_DESC,
    12, DIRECT_VR,
    get_states, set_states, derivatives, indicators, event, outputs, NULL,
};

static const cosim_fmu_model MODEL = {
    "multirotor_body",
    "6-DOF multirotor rigid body, quad-X/hexa-X, PX4 x500 defaults, C99",
    0.0, 1.0, 1e-3,
    sizeof(body_fmu), offsetof(body_fmu, b.error),
    mr_body_variables, init, initialized, step, NULL, NULL, NULL, &ME,
};

const cosim_fmu_model *cosim_fmu_multirotor_body(void)
{
    return &MODEL;
}
