/* Wind at a multirotor: a constant mean wind with a direction, the 1-cos discrete gust and
 * Dryden turbulence (MIL-F-8785C / MIL-HDBK-1797, low altitude). Equations, discretisation,
 * units and the sources of the numbers: wind.c. */
#ifndef COSIM_WIND_H
#define COSIM_WIND_H

#include "../common/cosim_model.h"
#include "../sensors/prng.h"

/* cdef-begin */
enum { WIND_NONE = 0, WIND_LIGHT = 1, WIND_MODERATE = 2, WIND_SEVERE = 3 };

typedef struct {
    /* mean wind (tunable) */
    double mean_speed;     /* speed of the mean wind [m/s] */
    double mean_heading;   /* direction the mean wind blows towards, from world +x to +y [deg] */
    /* the 1-cos discrete gust (tunable) */
    double gust_amplitude; /* peak gust speed [m/s] (0: no gust) */
    double gust_heading;   /* direction the gust blows towards, from world +x to +y [deg] */
    double gust_start;     /* time the gust begins [s] */
    double gust_length;    /* duration of the gust, its whole 1-cos wave [s] */
    /* Dryden turbulence (fixed) */
    int turbulence;        /* WIND_NONE, WIND_LIGHT, WIND_MODERATE or WIND_SEVERE */
    double altitude;       /* height above the ground the intensities and scales are for [m] */
    double sweep_speed;    /* speed the frozen turbulence field passes the vehicle [m/s]; 0 =
                              the mean wind speed */
    int seed;              /* seed of the turbulence (the same seed gives the same field) */
} wind_params;

typedef struct {
    double wind_x, wind_y, wind_z; /* the wind velocity (world, z up) [m/s]: the sum */
    double gust;                   /* the gust's speed along gust_heading [m/s] */
    double turb_u, turb_v, turb_w; /* the turbulence along the mean wind, across it
                                      (horizontal, to its left) and up [m/s] */
} wind_outputs;

typedef struct {
    wind_params p;
    wind_outputs y;
    double time;          /* [s] */
    double start_time;    /* [s] */
    /* Dryden: derived at init */
    double sigma[3];      /* intensities sigma_u, sigma_v, sigma_w [m/s] */
    double scale[3];      /* scale lengths L_u, L_v, L_w [m] */
    double speed;         /* the sweep speed V [m/s] */
    /* Dryden: state (dimensionless, unit variance scale: see wind.c) */
    double xu;            /* the u filter's state */
    double xv[2], xw[2];  /* the v and w filters' states */
    cosim_prng rng[3];
    char error[256];
} wind_model;

void wind_params_default(wind_params *p);
int wind_params_check(const wind_params *p, char *msg, size_t len);
int wind_init(wind_model *m, const wind_params *p, double start_time);
int wind_step(wind_model *m, double dt);
const cosim_variable *wind_variables(size_t *n);
/* the Dryden intensities [m/s] and scale lengths [m] (sigma_u, sigma_v, sigma_w, L_u, L_v,
 * L_w) of a turbulence level at an altitude [m] (MIL-F-8785C low altitude): 0 or -1 */
int wind_dryden_parameters(int level, double altitude, double *out);
/* the 1-cos gust's speed at time t [s] (0 outside [start, start + length]) */
double wind_gust(double amplitude, double start, double length, double t);
/* the Dryden one-sided power spectral densities [m2/s2 / (rad/s)] (integral over omega from
 * 0 to infinity = sigma^2) at angular frequencies omega [rad/s]: axis 0 = u, 1 = v, 2 = w */
double wind_dryden_psd(int axis, double sigma, double scale, double speed, double omega);
/* the exact discretisation of a Dryden v/w filter over a step h at a = V/L [1/s]: out =
 * {Phi11, Phi21, Phi22, L11, L21, L22} (Phi the transition matrix, L the Cholesky factor of
 * the step's noise covariance; Phi12 = L12 = 0) */
void wind_dryden2_discrete(double a, double h, double *out);
/* cdef-end */

#endif
