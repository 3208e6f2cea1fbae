/* PX4's local <-> geodetic map (see geodetic.h): the azimuthal equidistant projection on a
 * sphere. With phi latitude, lambda longitude (radians), origin (phi0, lambda0), R the radius:
 *
 *   forward: cos c = sin phi0 sin phi + cos phi0 cos phi cos dl,  k = c / sin c (1 at c = 0)
 *            north = k R (cos phi0 sin phi - sin phi0 cos phi cos dl),  east = k R cos phi sin dl
 *   inverse: x = north / R, y = east / R, c = |(x, y)|
 *            phi = asin(cos c sin phi0 + x (sin c / c) cos phi0)
 *            lambda = lambda0 + atan2(y sin c, c cos phi0 cos c - x sin phi0 sin c)
 *
 * (PX4: src/lib/geo/geo.cpp MapProjection::project/reproject; flightstack.frames maps PX4's
 * ground truth with these.) Altitude: alt = alt0 - down. */
#include "geodetic.h"

#include <math.h>

#define DEG (3.141592653589793 / 180.0)

double cosim_geo_earth_radius(void)
{
    return COSIM_EARTH_RADIUS;
}

void cosim_geo_from_ned(double lat0, double lon0, double alt0, double north, double east,
                        double down, double *out)
{
    double p0 = lat0 * DEG, l0 = lon0 * DEG;
    double x = north / COSIM_EARTH_RADIUS, y = east / COSIM_EARTH_RADIUS;
    double c = sqrt(x * x + y * y), sin_c = sin(c), cos_c = cos(c);
    double ratio = c > 0.0 ? sin_c / c : 1.0;
    double lat = asin(cos_c * sin(p0) + x * ratio * cos(p0));
    double lon = l0 + atan2(y * sin_c, c * cos(p0) * cos_c - x * sin(p0) * sin_c);
    if (!(c > 0.0)) {
        lon = l0;
    }
    out[0] = lat / DEG;
    out[1] = lon / DEG;
    out[2] = alt0 - down;
}

void cosim_geo_to_ned(double lat0, double lon0, double alt0, double lat, double lon, double alt,
                      double *out)
{
    double p0 = lat0 * DEG, p = lat * DEG, dl = (lon - lon0) * DEG;
    double sin_p = sin(p), cos_p = cos(p), cos_dl = cos(dl);
    double arg = sin(p0) * sin_p + cos(p0) * cos_p * cos_dl, c, k;
    arg = arg > 1.0 ? 1.0 : arg < -1.0 ? -1.0 : arg;
    c = acos(arg);
    k = c > 0.0 ? c / sin(c) : 1.0;
    out[0] = k * (cos(p0) * sin_p - sin(p0) * cos_p * cos_dl) * COSIM_EARTH_RADIUS;
    out[1] = k * cos_p * sin(dl) * COSIM_EARTH_RADIUS;
    out[2] = alt0 - alt;
}

void cosim_geo_from_ned_many(double lat0, double lon0, double alt0, const double *north,
                             const double *east, const double *down, size_t count,
                             double *lat, double *lon, double *alt)
{
    size_t i;
    double o[3];
    for (i = 0; i < count; i++) {
        cosim_geo_from_ned(lat0, lon0, alt0, north[i], east[i], down[i], o);
        lat[i] = o[0], lon[i] = o[1], alt[i] = o[2];
    }
}

void cosim_geo_to_ned_many(double lat0, double lon0, double alt0, const double *lat,
                           const double *lon, const double *alt, size_t count, double *north,
                           double *east, double *down)
{
    size_t i;
    double o[3];
    for (i = 0; i < count; i++) {
        cosim_geo_to_ned(lat0, lon0, alt0, lat[i], lon[i], alt[i], o);
        north[i] = o[0], east[i] = o[1], down[i] = o[2];
    }
}
