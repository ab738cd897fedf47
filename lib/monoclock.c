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
