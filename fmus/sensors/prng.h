/* A small seeded pseudo-random generator for the sensor noise: xoshiro256** (Blackman and
 * Vigna 2018), seeded by splitmix64, with standard normal deviates by Marsaglia's polar
 * method. Deterministic: the same seed and stream give the same sequence on every IEEE-754
 * platform whose libm log and sqrt are correctly rounded (glibc's are). */
#ifndef COSIM_PRNG_H
#define COSIM_PRNG_H

/* cdef-begin */
typedef struct {
    unsigned long long s[4]; /* xoshiro256** state */
    double spare;            /* the second deviate of the last polar pair */
    int has_spare;
} cosim_prng;

/* seed the generator of stream `stream` of `seed` (independent streams of one seed) */
void cosim_prng_seed(cosim_prng *g, unsigned long long seed, unsigned long long stream);
/* uniform on [0, 1) with 53 random bits */
double cosim_prng_uniform(cosim_prng *g);
/* standard normal N(0, 1) */
double cosim_prng_normal(cosim_prng *g);
/* cdef-end */

#endif
