/*
 * rng — small deterministic random numbers (xoshiro256** seeded by splitmix64).
 *
 * Every random stream in vitrine is seeded from the identity of the work it
 * serves (a pixel, a capture), never from time or thread order, so results are
 * bit-identical for a seed whatever the scheduling. rng_hash() mixes ids into
 * a seed. Header-only: used per ray in the tracer.
 */
#ifndef VT_RNG_H
#define VT_RNG_H

#include <math.h>
#include <stdint.h>

struct rng {
	uint64_t s[4];
};

static inline uint64_t rng_splitmix(uint64_t *x)
{
	uint64_t z = (*x += 0x9e3779b97f4a7c15ull);
	z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
	z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
	return z ^ (z >> 31);
}

/* Mix a value into a running hash (order matters). */
static inline uint64_t rng_hash(uint64_t h, uint64_t v)
{
	uint64_t x = h ^ (v + 0x632be59bd9b4e019ull + (h << 6) + (h >> 2));
	return rng_splitmix(&x);
}

static inline void rng_seed(struct rng *r, uint64_t seed)
{
	for (int i = 0; i < 4; i++)
		r->s[i] = rng_splitmix(&seed);
}

static inline uint64_t rng_next(struct rng *r)
{
	uint64_t *s = r->s;
	uint64_t x = s[1] * 5, res = ((x << 7) | (x >> 57)) * 9, t = s[1] << 17;
	s[2] ^= s[0];
	s[3] ^= s[1];
	s[1] ^= s[2];
	s[0] ^= s[3];
	s[2] ^= t;
	s[3] = (s[3] << 45) | (s[3] >> 19);
	return res;
}

/* Uniform in [0, 1). */
static inline double rng_uniform(struct rng *r)
{
	return (double)(rng_next(r) >> 11) * (1.0 / 9007199254740992.0);
}

/* Standard normal (Box–Muller; one value per call). */
static inline double rng_normal(struct rng *r)
{
	double u = rng_uniform(r), v = rng_uniform(r);
	return sqrt(-2.0 * log(1.0 - u)) * cos(6.283185307179586 * v);
}

#endif
