#include "lib/monoclock.h"

#include <time.h>

uint64_t mono_ns(void)
{
	struct timespec ts;

	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (uint64_t)ts.tv_sec * 1000000000u + (uint64_t)ts.tv_nsec;
}

long long mono_us(void) { return (long long)(mono_ns() / 1000u); }

long long mono_ms(void) { return (long long)(mono_ns() / 1000000u); }

double mono_s(void) { return (double)mono_ns() / 1e9; }

uint64_t mono_from_realtime_ns(uint64_t real_ns)
{
	struct timespec r, m;

	if (!real_ns)
		return 0;
	clock_gettime(CLOCK_REALTIME, &r);
	clock_gettime(CLOCK_MONOTONIC, &m);
	int64_t off = ((int64_t)r.tv_sec - (int64_t)m.tv_sec) * 1000000000 +
		      ((int64_t)r.tv_nsec - (int64_t)m.tv_nsec);
	int64_t t = (int64_t)real_ns - off;
	return t > 0 ? (uint64_t)t : 0;
}
