/* BLDC motor with a propeller load and a digital ESC speed loop: the paper's eqs. (3)-(11).
 * Equations, integrator, units and the sources of the default numbers: bldc_motor.c. */
#ifndef COSIM_BLDC_MOTOR_H
#define COSIM_BLDC_MOTOR_H

#include "../common/cosim_model.h"

/* cdef-begin */
typedef struct {
    double R_e;        /* armature (phase-to-phase) resistance [Ohm] */
    double L_e;        /* armature inductance [H] */
    double K_b;        /* back-EMF constant [V s/rad] */
    double K_tau;      /* torque constant [N m/A] */
    double J_M;        /* rotor (bell + shaft) inertia [kg m2] */
    double J_R;        /* propeller inertia [kg m2] */
    double gamma_M;    /* viscous friction [N m s/rad] */
    double K_d;        /* propeller drag [N m s2] (load torque K_d w|w|) */
    double v_supply;   /* supply voltage [V]: the ESC saturates there */
    int mode;          /* 0 = the voltage input drives the motor, 1 = the ESC follows omega_ref */
    double esc_kp;     /* ESC proportional gain [V s/rad] */
    double esc_ki;     /* ESC integral gain [V/rad] */
    int esc_feedforward;   /* 1 = add the stationary voltage of omega_ref (eq. 8) */
    int esc_bidirectional; /* 1 = the ESC may apply negative voltage */
    double esc_rate;   /* ESC control-loop rate [Hz] */
    double omega0;     /* initial rotor speed [rad/s] (the initial current is stationary there) */
    double max_substep; /* longest internal integration sub-step [s] */
    /* faults (tunable: settable between steps; bldc_motor.c states their physics) */
    double efficiency; /* thrust/torque efficiency of the propeller, 0..1 (1 = intact) */
    int winding_open;  /* 1 = the armature circuit is open: no current, no torque */
    int rotor_stuck;   /* 1 = the rotor is mechanically locked: w = 0 */
    int esc_cutoff;    /* 1 = the ESC's bridge applies 0 V (windings shorted: braking) */
} bldc_params;

typedef struct {
    double voltage;    /* terminal voltage [V] (mode 0) */
    double omega_ref;  /* rotor speed reference of the ESC [rad/s] (mode 1) */
} bldc_inputs;

typedef struct {
    double omega;      /* rotor angular speed [rad/s] */
    double current;    /* armature current [A] */
    double torque;     /* load torque on the shaft, eq. (5) [N m] */
    double power;      /* electrical input power v i [W] */
    double energy;     /* electrical energy drawn since the start [J] */
    double voltage;    /* voltage applied to the motor (input or ESC output) [V] */
    double omega_dot;  /* rotor angular acceleration [rad/s2] */
    double thrust_efficiency; /* the propeller's efficiency (the body scales the rotor's thrust
                                 and drag torque by it) [1] */
} bldc_outputs;

typedef struct {
    bldc_params p;
    bldc_inputs u;
    bldc_outputs y;
    /* state */
    double time, omega, current, energy;
    double esc_integral; /* integral of the speed error [rad] */
    double esc_timer;    /* time to the next ESC tick [s]; 0 = tick now */
    double voltage;      /* applied voltage [V] */
    /* model exchange: the ESC's clock, ticks at esc_start + k esc_period (time events) */
    double esc_start;    /* time of the first tick [s] (the start time) */
    long esc_ticks;      /* ticks done */
    /* derived at init */
    double inv_L, inv_J, esc_period;
    char error[256];
} bldc_motor;

void bldc_params_default(bldc_params *p);
int bldc_params_check(const bldc_params *p, char *msg, size_t len);
int bldc_init(bldc_motor *m, const bldc_params *p);
void bldc_reset(bldc_motor *m);
int bldc_step(bldc_motor *m, double dt);
const cosim_variable *bldc_variables(size_t *n);

double bldc_stationary_current(const bldc_params *p, double omega);
double bldc_stationary_voltage(const bldc_params *p, double omega);
double bldc_stationary_omega(const bldc_params *p, double voltage);
/* out = {A, B, C, D, E} of eqs. (8)-(11) for the transient ending at omega_stat */
void bldc_transient_constants(const bldc_params *p, double omega_stat, double *out);
double bldc_settling_time(const bldc_params *p, double omega_stat);
void bldc_transient_omega(const bldc_params *p, double omega_stat, const double *t, size_t n,
                          double *out);
double bldc_mechanical_time_constant(const bldc_params *p, double omega);
/* h phi1(h A) f for the 2x2 matrix A: one exponential Rosenbrock-Euler increment, out[2] */
void bldc_exp_rosenbrock_2x2(double a11, double a12, double a21, double a22, double f1,
                             double f2, double h, double *out);
/* cdef-end */

/* the state jumps of the faults set since the last call (an open winding: i = 0, a stuck
 * rotor: w = 0) after checking the fault parameters: 1 if the state changed, 0 if not, -1
 * with the message in m->error (called at every step's start and at every model-exchange
 * event) */
int bldc_apply_faults(bldc_motor *m);

/* the right-hand side of eqs. (3)-(5) under the voltage v [V] at the current i [A] and speed
 * w [rad/s]: f[0] = di/dt [A/s], f[1] = dw/dt [rad/s2] (what every sub-step integrates) */
void bldc_rates(const bldc_motor *m, double v, double i, double w, double *f);

/* Model exchange (fmu.c): x = (current, omega, energy) [A, rad/s, J], dx = their derivatives
 * under the applied voltage (the input in mode 0, the ESC's held output in mode 1) */
void bldc_me_derivatives(const bldc_motor *m, double *dx);
/* the discrete update at time t: in mode 1 the ESC tick due at t (the update of a
 * co-simulation step's tick), *next_time = the next tick (INFINITY in mode 0): 0 or -1 */
int bldc_me_event(bldc_motor *m, double t, double *next_time);
/* the outputs for the state, the held ESC voltage (mode 1) or the voltage input (mode 0) */
void bldc_me_outputs(bldc_motor *m);

#endif
