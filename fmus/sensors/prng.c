/* xoshiro256** with splitmix64 seeding and Marsaglia's polar normal deviates (see prng.h).
 *
 * xoshiro256**: s = 4 x 64-bit words, output rotl(s1 * 5, 7) * 9, then the xorshift/rotate
 * update (D. Blackman, S. Vigna, "Scrambled linear pseudorandom number generators", ACM TOMS
 * 47(4), 2021; public-domain reference at prng.di.unimi.it). splitmix64 (Steele, Lea, Flood
 * 2014) expands (seed, stream) into the state, so streams of one seed are independent.
 * Polar method: (u, v) uniform in the unit disc, s = u^2 + v^2, then u sqrt(-2 ln s / s) and
 * v sqrt(-2 ln s / s) are two independent N(0, 1) deviates (Marsaglia and Bray 1964). */
#include "prng.h"

#include <math.h>
#include <string.h>

static unsigned long long rotl(unsigned long long x, int k)
{
    return (x << k) | (x >> (64 - k));
}

static unsigned long long splitmix64(unsigned long long *x)
{
    unsigned long long z = (*x += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}

void cosim_prng_seed(cosim_prng *g, unsigned long long seed, unsigned long long stream)
{
    unsigned long long x = seed ^ (stream * 0xD1B54A32D192ED03ULL);
    int i;
    memset(g, 0, sizeof *g);
    for (i = 0; i < 4; i++) {
        g->s[i] = splitmix64(&x);
    }
    if ((g->s[0] | g->s[1] | g->s[2] | g->s[3]) == 0) {
        g->s[0] = 1; /* the one state xoshiro cannot leave */
    }
}

static unsigned long long next(cosim_prng *g)
{
    unsigned long long *s = g->s;
    unsigned long long result = rotl(s[1] * 5, 7) * 9, t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = rotl(s[3], 45);
    return result;
}

double cosim_prng_uniform(cosim_prng *g)
{
    return (double)(next(g) >> 11) * (1.0 / 9007199254740992.0); /* 2^-53 */
}

double cosim_prng_normal(cosim_prng *g)
{
    double u, v, s, f;
    if (g->has_spare) {
        g->has_spare = 0;
        return g->spare;
    }
    do {
        u = 2.0 * cosim_prng_uniform(g) - 1.0;
        v = 2.0 * cosim_prng_uniform(g) - 1.0;
        s = u * u + v * v;
    } while (!(s > 0.0 && s < 1.0));
    f = sqrt(-2.0 * log(s) / s);
    g->spare = v * f;
    g->has_spare = 1;
    return u * f;
}
