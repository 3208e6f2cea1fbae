/* Local NED <-> geodetic coordinates the way PX4 maps them: the azimuthal equidistant
 * projection about an origin on a sphere of radius COSIM_EARTH_RADIUS (PX4's map projection,
 * src/lib/geo), altitude along the local vertical (down = origin altitude - altitude). */
#ifndef COSIM_GEODETIC_H
#define COSIM_GEODETIC_H

#include <stddef.h>

/* PX4's CONSTANTS_RADIUS_OF_EARTH [m] */
#define COSIM_EARTH_RADIUS 6371000.0

/* cdef-begin */
/* COSIM_EARTH_RADIUS [m] */
double cosim_geo_earth_radius(void);

/* latitude [deg], longitude [deg], altitude [m] of the point (north, east, down) [m] of the
 * local frame at (lat0, lon0, alt0); out[3] */
void cosim_geo_from_ned(double lat0, double lon0, double alt0, double north, double east,
                        double down, double *out);
/* (north, east, down) [m] of a geodetic point in the local frame at (lat0, lon0, alt0) */
void cosim_geo_to_ned(double lat0, double lon0, double alt0, double lat, double lon, double alt,
                      double *out);
/* the same column-wise over count points: in a, b, c; out x, y, z (arrays of count) */
void cosim_geo_from_ned_many(double lat0, double lon0, double alt0, const double *north,
                             const double *east, const double *down, size_t count,
                             double *lat, double *lon, double *alt);
void cosim_geo_to_ned_many(double lat0, double lon0, double alt0, const double *lat,
                           const double *lon, const double *alt, size_t count, double *north,
                           double *east, double *down);
/* cdef-end */

#endif
