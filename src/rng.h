// Deterministic random numbers for synthetic data and bootstraps (private):
// splitmix64, so that a seed gives the same campaign on every machine.
#ifndef TB_RNG_H
#define TB_RNG_H

#include <math.h>

// Uniform on the open interval (0, 1); advances *state.
static inline double tb_rng_uniform(unsigned long long *state)
{
    unsigned long long z = (*state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    z ^= z >> 31;
    return ((double)(z >> 11) + 0.5) * (1.0 / 9007199254740992.0);
}

// Standard normal (Box-Muller).
static inline double tb_rng_normal(unsigned long long *state)
{
    double u1 = tb_rng_uniform(state), u2 = tb_rng_uniform(state);
    return sqrt(-2 * log(u1)) * cos(2 * M_PI * u2);
}

#endif
