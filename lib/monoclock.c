#include "lib/monoclock.h"

#include <stdint.h>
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
	struct timespec r, m0, m1;
	int64_t off = 0, gap = INT64_MAX;

	if (!real_ns)
		return 0;
	/*
	 * The offset is read between two monotonic reads, and the tightest of a
	 * few tries is kept: a thread preempted between the two clocks (a loaded
	 * machine) read an offset off by the preemption, so two processes
	 * converting the same stamp disagreed by milliseconds.
	 */
	for (int i = 0; i < 4 && gap > 2000; i++) {
		clock_gettime(CLOCK_MONOTONIC, &m0);
		clock_gettime(CLOCK_REALTIME, &r);
		clock_gettime(CLOCK_MONOTONIC, &m1);
		int64_t a = (int64_t)m0.tv_sec * 1000000000 + m0.tv_nsec;
		int64_t b = (int64_t)m1.tv_sec * 1000000000 + m1.tv_nsec;
		if (b - a < gap) {
			gap = b - a;
			off = ((int64_t)r.tv_sec * 1000000000 + r.tv_nsec) - (a + (b - a) / 2);
		}
	}
	int64_t t = (int64_t)real_ns - off;
	return t > 0 ? (uint64_t)t : 0;
}
