/*
 * monoclock — the monotonic clock (CLOCK_MONOTONIC) in the units callers
 * want: for timeouts, deadlines and timings, never for wall time. One copy
 * for the tree (there were 22 private ones). Never fails.
 */
#ifndef VT_MONOCLOCK_H
#define VT_MONOCLOCK_H

#include <stdint.h>

uint64_t mono_ns(void);
long long mono_us(void);
long long mono_ms(void);
double mono_s(void);
/*
 * A CLOCK_REALTIME time (ns since the epoch) on the monotonic clock: the
 * offset between the two read now (a device that stamps its frames with the
 * host's wall clock, as Aravis's fake cameras do). 0 stays 0.
 */
uint64_t mono_from_realtime_ns(uint64_t real_ns);

#endif
